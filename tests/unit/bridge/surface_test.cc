// The bridge's deformed surface against rt/contact's own evaluation: the same forces (a ContactSample made from the
// solver's state by make_contact_sample) give the same u_k = sum C_kn f_n at every stored node, for float64 and
// float32 banks; and the patch tracker sends a patch when it moves, not when it stays, and once back to rest.
#include "tensorhap/bridge/surface.h"

#include <gtest/gtest.h>

#include <memory>

#include "../contact/contact_fixture.h"
#include "tensorhap/bridge/patches.h"

namespace tensorhap::bridge {
namespace {

using rt::testing::Block;
using V3 = Eigen::Vector3d;

rt::ToolSpec sphere(double r) {
  rt::ToolSpec t;
  t.shape = rt::ToolShape::kSphere;
  t.radius_m = r;
  return t;
}

// Two tools pressing the block's top (6 mm ball, 3 mm ball), frictionless with tip points: several points with
// interpolation weights, nodes shared between points.
struct Press {
  rt::ContactSolver solver;
  std::unique_ptr<rt::ContactState> s;
  Press(const Block& b, double depth_m)
      : solver(*b.contact, rt::ContactConfig{}, std::vector<rt::ToolSpec>{sphere(0.006), sphere(0.003)}),
        s(std::make_unique<rt::ContactState>(*b.contact)) {
    const rt::ToolPose poses[] = {{V3(0.0312, 0.0291, rt::testing::kLz + 0.006 - depth_m), true},
                                  {V3(0.012, 0.047, rt::testing::kLz + 0.003 - 0.5 * depth_m), true}};
    for (int i = 0; i < 40; ++i) solver.step(poses, s.get());  // past the entry layer (entry_ticks, 16)
  }
};

void expect_same_displacements(const Block& b, double tol_rel) {
  const Press press(b, 0.002);
  ASSERT_GE(press.s->num_points, 2);
  rt::ContactSample cs;
  rt::make_contact_sample(*press.s, &cs);
  ASSERT_GT(cs.num_nodes, 3);
  // The sample's forces add up to the points' forces.
  V3 total_points = V3::Zero(), total_sample = V3::Zero();
  for (int p = 0; p < press.s->num_points; ++p) total_points += press.s->points[static_cast<std::size_t>(p)].force_N;
  for (int j = 0; j < cs.num_nodes; ++j) total_sample += V3(cs.force_N[j][0], cs.force_N[j][1], cs.force_N[j][2]);
  EXPECT_LT((total_points - total_sample).norm(), 1e-12 * total_points.norm());

  Deformer d(*b.bank);
  d.compute(cs);
  double umax = 0;
  for (std::uint32_t k = 0; k < b.contact->num_stored(); ++k)
    umax = std::max(umax, press.solver.displacement(*press.s, k).norm());
  ASSERT_GT(umax, 1e-3);
  std::vector<bool> moved(b.contact->num_stored(), false);
  for (std::uint32_t k : d.moved()) moved[k] = true;
  for (std::uint32_t k = 0; k < b.contact->num_stored(); ++k) {
    const V3 want = press.solver.displacement(*press.s, k);
    const V3 have(d.u(k)[0], d.u(k)[1], d.u(k)[2]);
    EXPECT_LE((want - have).norm(), tol_rel * umax) << "stored node " << k;
    if (!moved[k]) {
      EXPECT_EQ(have.norm(), 0.0) << "a node no block reaches stays at rest";
    }
  }
  // A second compute with nothing clears the last one.
  d.compute(rt::ContactSample{});
  EXPECT_TRUE(d.moved().empty());
  for (std::uint32_t k = 0; k < b.contact->num_stored(); ++k) EXPECT_EQ(d.u(k)[0], 0.0);
}

TEST(Deformer, MatchesContactSolverFloat64) {
  const Block b("bridge-surface64", 1e-3, "float64");
  expect_same_displacements(b, 1e-12);
}

TEST(Deformer, MatchesContactSolverFloat32) {
  // Both sides read the same float32 blocks as double: the sums differ only in order.
  const Block b("bridge-surface32", 1e-3, "float32");
  expect_same_displacements(b, 1e-9);
}

TEST(PatchTracker, SendsMovedPatchesOnceAndBackToRest) {
  const Block b("bridge-tracker", 1e-2, "float64");
  PatchLimits limits;
  limits.max_triangles = 32;
  const std::vector<Patch> patches = make_patches(b.bank->nodes(), b.bank->triangles(), limits);
  ASSERT_GT(patches.size(), 4u);
  // This soft thin block moves everywhere by more than 10 µm under a 2 mm press: 0.1 mm leaves far patches out.
  PatchTracker tracker(patches, b.bank->nodes().size(), 1e-4);
  Deformer d(*b.bank);

  d.compute(rt::ContactSample{});
  EXPECT_TRUE(tracker.update(d).empty()) << "nothing moves at rest";

  const Press press(b, 0.002);
  rt::ContactSample cs;
  rt::make_contact_sample(*press.s, &cs);
  d.compute(cs);
  const auto first = tracker.update(d);
  ASSERT_FALSE(first.empty());
  EXPECT_LT(first.size(), patches.size()) << "only patches near the tools";
  for (const auto& u : first) {
    EXPECT_GT(u.max_displacement_m, 1e-4f);
    ASSERT_EQ(u.displacement.size(), 3 * patches[u.patch].node.size());
    for (std::size_t v = 0; v < patches[u.patch].node.size(); ++v)
      EXPECT_FLOAT_EQ(u.displacement[3 * v + 2], static_cast<float>(d.u(patches[u.patch].node[v])[2]));
  }
  EXPECT_TRUE(tracker.update(d).empty()) << "unchanged: nothing resent";

  const Press deeper(b, 0.003);
  rt::make_contact_sample(*deeper.s, &cs);
  d.compute(cs);
  EXPECT_FALSE(tracker.update(d).empty()) << "pressed deeper: resent";

  d.compute(rt::ContactSample{});
  const auto rest = tracker.update(d);
  ASSERT_FALSE(rest.empty()) << "released: back to rest";
  for (const auto& u : rest) {
    EXPECT_EQ(u.max_displacement_m, 0.0f);
    for (float x : u.displacement) EXPECT_EQ(x, 0.0f);
  }
  EXPECT_TRUE(tracker.update(d).empty()) << "back to rest is sent once";
}

}  // namespace
}  // namespace tensorhap::bridge
