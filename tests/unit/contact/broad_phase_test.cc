// The broad phase (broad_phase.h) against brute force over every triangle of the Block fixture: its lists cover
// every triangle with a touchable vertex within reach of the core (exact segment-triangle distance) and every
// touchable vertex of the triangles listed, each once; the Verlet skin reuses a query while the core stays inside
// it and queries again when it leaves; drop() forgets.
#include "broad_phase.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <set>
#include <vector>

#include "contact_fixture.h"

namespace tensorhap::rt::detail {
namespace {

using testing::Block;
using testing::kLx;
using testing::kLy;
using testing::kLz;

Block& block() {
  static Block b("contact_broad_phase");
  return b;
}

double tri_distance(const ContactModel& m, std::uint32_t t, const Core& c) {
  const bank::Triangle& tr = m.triangle(t);
  const V3 v[3] = {m.rest(tr.v[0]), m.rest(tr.v[1]), m.rest(tr.v[2])};
  V3 q;
  double bary[3];
  return std::sqrt(closest_segment_triangle(c.a, c.b, v, &q, bary));
}

bool has_touchable(const ContactModel& m, std::uint32_t t) {
  for (std::uint32_t v : m.triangle(t).v)
    if (m.candidate(v) >= 0) return true;
  return false;
}

// Checks tool t's lists against brute force for core c and reach; returns how many triangles must be listed.
int check_cover(const ContactModel& m, const BroadPhase& bp, int t, const Core& c, double reach, const char* what) {
  const int nt = bp.num_triangles(t), nn = bp.num_nodes(t);
  const std::set<std::uint32_t> tris(bp.triangles(t), bp.triangles(t) + nt);
  const std::set<std::uint32_t> nodes(bp.nodes(t), bp.nodes(t) + nn);
  EXPECT_EQ(tris.size(), static_cast<std::size_t>(nt)) << what << ": a triangle listed twice";
  EXPECT_EQ(nodes.size(), static_cast<std::size_t>(nn)) << what << ": a node listed twice";
  // Listed triangles: real, with a touchable vertex, and local (within the query radius plus a BVH leaf's slack).
  const double skin = std::min(0.5 * c.r, 1e-3);
  double max_size = 0;
  for (std::uint32_t i = 0; i < m.num_triangles(); ++i) max_size = std::max(max_size, m.triangle_size(i));
  std::set<std::uint32_t> want_nodes;
  for (std::uint32_t tr : tris) {
    EXPECT_LT(tr, m.num_triangles()) << what;
    if (tr >= m.num_triangles()) continue;
    EXPECT_TRUE(has_touchable(m, tr)) << what << ": triangle " << tr << " has no touchable vertex";
    EXPECT_LE(tri_distance(m, tr, c), reach + skin + 4 * max_size) << what << ": triangle " << tr << " is far";
    for (std::uint32_t v : m.triangle(tr).v)
      if (m.candidate(v) >= 0) want_nodes.insert(v);
  }
  EXPECT_TRUE(nodes == want_nodes) << what << ": the nodes are not the touchable vertices of the triangles ("
                                   << nodes.size() << " listed, " << want_nodes.size() << " expected)";
  // Coverage.
  int needed = 0;
  for (std::uint32_t i = 0; i < m.num_triangles(); ++i) {
    if (!has_touchable(m, i) || tri_distance(m, i, c) > reach) continue;
    ++needed;
    EXPECT_TRUE(tris.count(i)) << what << ": triangle " << i << " at " << tri_distance(m, i, c) << " m (reach " << reach
                               << ") is missing";
  }
  return needed;
}

Core sphere(const V3& p, double r) { return make_core(p, r, 0, V3::UnitZ()); }

TEST(BroadPhase, SphereListsCoverEverythingWithinReach) {
  const ContactModel& m = *block().contact;
  auto bp = std::make_unique<BroadPhase>(m);
  const double r = 0.003, reach = r + 0.001;
  const V3 centres[] = {
      {0.5 * kLx, 0.5 * kLy, kLz + 0.002},  // above the middle, not touching
      {0.0312, 0.0291, kLz + r - 0.001},    // pressing 1 mm, between nodes
      {0.0312, 0.0291, kLz - 0.002},        // centre below the surface
      {0.001, 0.5 * kLy, kLz + 0.001},      // over an edge
      {-0.0005, -0.0005, kLz + 0.0005},     // over a corner
      {-0.003, 0.5 * kLy, kLz - 0.001},     // beside the block, against the side near the top
      {0.5 * kLx, 0.5 * kLy, 0.5 * kLz},    // deep inside: no triangle within reach
  };
  int total = 0;
  for (const V3& p : centres) {
    const Core c = sphere(p, r);
    bool truncated = false;
    bp->drop(0);
    EXPECT_TRUE(bp->update(0, c, reach, &truncated));
    EXPECT_FALSE(truncated);
    const int needed = check_cover(m, *bp, 0, c, reach, "sphere");
    total += needed;
    std::printf("sphere at (%.4f, %.4f, %.4f): %d triangles needed, %d listed, %d nodes\n", p.x(), p.y(), p.z(), needed,
                bp->num_triangles(0), bp->num_nodes(0));
  }
  EXPECT_GT(total, 30) << "the placements must actually reach the surface";
}

TEST(BroadPhase, FarFromTheSurfaceListsNothing) {
  const ContactModel& m = *block().contact;
  auto bp = std::make_unique<BroadPhase>(m);
  bool truncated = false;
  for (const V3& p : {V3(0.03, 0.03, kLz + 0.02), V3(0.03, 0.03, 0.5 * kLz), V3(0.2, 0.2, 0.2)}) {
    EXPECT_TRUE(bp->update(0, sphere(p, 0.002), 0.003, &truncated));
    EXPECT_EQ(bp->num_triangles(0), 0) << p.transpose();
    EXPECT_EQ(bp->num_nodes(0), 0) << p.transpose();
    bp->drop(0);
  }
  // Only the bottom (fixed, untouchable) is near: its triangles are filtered out.
  EXPECT_TRUE(bp->update(0, sphere(V3(0.03, 0.03, -0.001), 0.002), 0.003, &truncated));
  EXPECT_EQ(bp->num_triangles(0), 0) << "triangles with no touchable vertex are dropped";
  EXPECT_FALSE(truncated);
}

TEST(BroadPhase, CapsuleListsCoverEverythingWithinReach) {
  const ContactModel& m = *block().contact;
  auto bp = std::make_unique<BroadPhase>(m);
  const double r = 0.002, reach = r + 0.0005;
  struct Pose {
    V3 tip, axis;
    double len;
  };
  const Pose poses[] = {
      {{0.01, 0.03, kLz + 0.001}, V3::UnitX(), 0.04},                   // lying over the top
      {{0.03, 0.03, kLz - 0.001}, V3(1, 1, 2).normalized(), 0.03},      // tilted, tip pressing in
      {{0.005, 0.005, kLz + 0.0015}, V3(1, 1, 0).normalized(), 0.07},   // along the diagonal
      {{-0.002, 0.01, kLz - 0.004}, V3(0, 1, 0.3).normalized(), 0.05},  // along a side
  };
  int total = 0;
  for (const Pose& p : poses) {
    const Core c = make_core(p.tip, r, p.len, p.axis);
    bool truncated = false;
    bp->drop(1);
    EXPECT_TRUE(bp->update(1, c, reach, &truncated));
    EXPECT_FALSE(truncated);
    total += check_cover(m, *bp, 1, c, reach, "capsule");
  }
  EXPECT_GT(total, 40);
}

TEST(BroadPhase, SkinReusesTheQueryUntilTheCoreLeavesIt) {
  const ContactModel& m = *block().contact;
  auto bp = std::make_unique<BroadPhase>(m);
  const double r = 0.003, reach = r + 0.0005;  // skin: min(r / 2, 1 mm) = 1 mm
  const V3 p0(0.0312, 0.0291, kLz + 0.001);
  bool truncated = false;
  ASSERT_TRUE(bp->update(0, sphere(p0, r), reach, &truncated));
  EXPECT_EQ(bp->queries, 1);
  // Moves within the skin: the lists are reused, and still cover the moved core.
  for (const V3& d : {V3(0.0004, 0, 0), V3(0, -0.0007, 0), V3(0.0005, 0.0005, -0.0005), V3(0, 0, -0.00099)}) {
    const Core c = sphere(p0 + d, r);
    EXPECT_FALSE(bp->update(0, c, reach, &truncated)) << "moved " << d.norm() << " m";
    check_cover(m, *bp, 0, c, reach, "within the skin");
  }
  EXPECT_EQ(bp->queries, 1);
  // A larger reach at the same place is not covered by the old query.
  EXPECT_TRUE(bp->update(0, sphere(p0, r), reach + 0.0015, &truncated));
  check_cover(m, *bp, 0, sphere(p0, r), reach + 0.0015, "larger reach");
  EXPECT_EQ(bp->queries, 2);
  // Back to the smaller reach: still covered by that query (its radius is the larger reach plus the skin).
  EXPECT_FALSE(bp->update(0, sphere(p0, r), reach, &truncated));
  // Beyond what that query covers (2.5 mm of room now): a new query, covering the new place.
  V3 p = p0 - V3(0.0026, 0.0015, 0);
  ASSERT_TRUE(bp->update(0, sphere(p, r), reach, &truncated));
  check_cover(m, *bp, 0, sphere(p, r), reach, "beyond");
  EXPECT_EQ(bp->queries, 3);
  for (int i = 0; i < 30; ++i) {  // a slide across a quarter of the top, 0.7 mm per step
    p += V3(0.0005, 0.0005, 0);
    const Core c = sphere(p, r);
    const double before = bp->queries;
    const bool queried = bp->update(0, c, reach, &truncated);
    EXPECT_EQ(bp->queries, before + (queried ? 1 : 0));
    check_cover(m, *bp, 0, c, reach, "sliding");
  }
  EXPECT_GE(bp->queries, 3 + 15) << "a 0.7 mm step leaves a 1 mm skin every other step";
  EXPECT_LE(bp->queries, 3 + 16);
  EXPECT_FALSE(truncated);
}

TEST(BroadPhase, CapsuleSkinWatchesBothEnds) {
  // The shaft's far end moving (a rotation about the tip) leaves the skin as much as the tip moving.
  const ContactModel& m = *block().contact;
  auto bp = std::make_unique<BroadPhase>(m);
  const double r = 0.002, reach = r + 0.0005;  // skin 1 mm
  const V3 tip(0.02, 0.03, kLz + 0.001);
  bool truncated = false;
  ASSERT_TRUE(bp->update(0, make_core(tip, r, 0.02, V3::UnitX()), reach, &truncated));
  const Core small = make_core(tip, r, 0.02, V3(1, 0, -0.04).normalized());  // far end 0.8 mm down
  EXPECT_FALSE(bp->update(0, small, reach, &truncated));
  check_cover(m, *bp, 0, small, reach, "small rotation");
  const Core big = make_core(tip, r, 0.02, V3(1, 0, -0.1).normalized());  // far end 2 mm down
  EXPECT_TRUE(bp->update(0, big, reach, &truncated));
  check_cover(m, *bp, 0, big, reach, "large rotation");
}

TEST(BroadPhase, DropForgetsAndToolsAreIndependent) {
  const ContactModel& m = *block().contact;
  auto bp = std::make_unique<BroadPhase>(m);
  const double r = 0.003, reach = r + 0.0005;
  const Core c0 = sphere(V3(0.015, 0.015, kLz + 0.001), r), c1 = sphere(V3(0.045, 0.045, kLz + 0.001), r);
  bool truncated = false;
  ASSERT_TRUE(bp->update(0, c0, reach, &truncated));
  ASSERT_TRUE(bp->update(1, c1, reach, &truncated));
  check_cover(m, *bp, 0, c0, reach, "tool 0");
  check_cover(m, *bp, 1, c1, reach, "tool 1");
  // The two lists are apart (the spheres are 4 cm apart).
  const std::set<std::uint32_t> n0(bp->nodes(0), bp->nodes(0) + bp->num_nodes(0));
  for (int i = 0; i < bp->num_nodes(1); ++i) EXPECT_EQ(n0.count(bp->nodes(1)[i]), 0u);
  ASSERT_GT(bp->num_triangles(0), 0);
  bp->drop(0);
  EXPECT_EQ(bp->num_triangles(0), 0);
  EXPECT_EQ(bp->num_nodes(0), 0);
  check_cover(m, *bp, 1, c1, reach, "tool 1 after dropping tool 0");
  // After a drop the same core queries again.
  EXPECT_TRUE(bp->update(0, c0, reach, &truncated));
  check_cover(m, *bp, 0, c0, reach, "tool 0 again");
  bp->clear();
  for (int t = 0; t < kMaxTools; ++t) {
    EXPECT_EQ(bp->num_triangles(t), 0);
    EXPECT_EQ(bp->num_nodes(t), 0);
  }
  EXPECT_TRUE(bp->update(1, c1, reach, &truncated)) << "clear() forgets every tool's query";
  EXPECT_FALSE(truncated);
}

}  // namespace
}  // namespace tensorhap::rt::detail
