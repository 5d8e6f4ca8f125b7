// check_mesh, fix_orientation and signed_volume on meshes built in code: each fault alone, named as the
// builder will print it.
#include "tensorhap/mesh/check.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "tensorhap/mesh/io.h"
#include "tensorhap/util/error.h"

namespace tensorhap::mesh {
namespace {

using Tet = std::array<std::uint32_t, 4>;
using V3 = Eigen::Vector3d;

double vol(const std::vector<V3>& p, const Tet& t) {
  return (p[t[1]] - p[t[0]]).dot((p[t[2]] - p[t[0]]).cross(p[t[3]] - p[t[0]])) / 6.0;
}

// Ids are position + 1, as in a 1-based file, so that "element 5 (id 6)" tells position from id.
// orient: swap v2,v3 of negative tets so the mesh starts out positive.
Mesh make_mesh(std::vector<V3> nodes, std::vector<Tet> tets, bool orient = true) {
  Mesh m;
  m.nodes = std::move(nodes);
  for (std::size_t i = 0; i < m.nodes.size(); ++i) m.node_ids.push_back(static_cast<std::int64_t>(i + 1));
  for (Tet& t : tets)
    if (orient && std::all_of(t.begin(), t.end(), [&](std::uint32_t v) { return v < m.nodes.size(); }) &&
        vol(m.nodes, t) < 0)
      std::swap(t[2], t[3]);
  m.tets = std::move(tets);
  for (std::size_t e = 0; e < m.tets.size(); ++e) {
    m.tet_ids.push_back(static_cast<std::int64_t>(e + 1));
    m.tet_tags.push_back(static_cast<std::int32_t>(e % 3));
  }
  m.source = "test";
  return m;
}

// Structured box of nx*ny*nz cells, each split into the 6 Kuhn tets around its main diagonal (conforming).
Mesh grid(int nx, int ny, int nz, V3 size = V3(1, 1, 1), V3 origin = V3::Zero()) {
  std::vector<V3> p;
  auto id = [&](int i, int j, int k) { return static_cast<std::uint32_t>(i + (nx + 1) * (j + (ny + 1) * k)); };
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) p.push_back(origin + V3(size.x() * i / nx, size.y() * j / ny, size.z() * k / nz));
  std::vector<Tet> t;
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        for (const auto& pm : perms) {
          int c[3] = {i, j, k};
          Tet tet;
          tet[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[pm[s]];
            tet[s + 1] = id(c[0], c[1], c[2]);
          }
          t.push_back(tet);
        }
  return make_mesh(std::move(p), std::move(t));
}

std::vector<V3> cube_corners() {
  std::vector<V3> p;
  for (int c = 0; c < 8; ++c) p.emplace_back(c & 1, (c >> 1) & 1, (c >> 2) & 1);
  return p;
}

// Unit cube as 4 corner tets around the central tet of the odd-parity corners.
Mesh cube5() {
  return make_mesh(cube_corners(), {{0, 1, 2, 4}, {3, 1, 2, 7}, {5, 1, 4, 7}, {6, 2, 4, 7}, {1, 2, 4, 7}});
}

Mesh corner_tet() { return make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1)}, {{0, 1, 2, 3}}); }

bool has_line(const std::vector<std::string>& lines, const std::string& part) {
  return std::any_of(lines.begin(), lines.end(),
                     [&](const std::string& l) { return l.find(part) != std::string::npos; });
}

std::string dump(const CheckReport& r) {
  std::string s;
  for (const auto& e : r.errors) s += "error: " + e + "\n";
  for (const auto& w : r.warnings) s += "warning: " + w + "\n";
  return s;
}

void flip(Mesh& m, std::size_t e) { std::swap(m.tets[e][2], m.tets[e][3]); }

constexpr double kDeg = 180.0 / std::numbers::pi;

TEST(CheckMesh, SingleCornerTetIsCleanWithExactQuality) {
  const Mesh m = corner_tet();
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_TRUE(r.warnings.empty()) << dump(r);
  EXPECT_EQ(r.positive, 1u);
  EXPECT_EQ(r.boundary_faces, 4u);
  EXPECT_EQ(r.boundary_components, 1u);
  EXPECT_EQ(r.bodies, 1u);
  const QualityStats& q = r.quality;
  EXPECT_NEAR(q.total_volume, 1.0 / 6, 1e-15);
  EXPECT_NEAR(q.min_volume, 1.0 / 6, 1e-15);
  EXPECT_NEAR(q.max_volume, 1.0 / 6, 1e-15);
  EXPECT_NEAR(q.min_edge, 1.0, 1e-15);
  EXPECT_NEAR(q.max_edge, std::sqrt(2.0), 1e-15);
  // Three right angles at the corner's edges, acos(1/sqrt 3) at the slanted face's edges.
  EXPECT_NEAR(q.min_dihedral_deg, std::acos(1 / std::sqrt(3.0)) * kDeg, 1e-10);
  EXPECT_NEAR(q.max_dihedral_deg, 90.0, 1e-10);
  // inradius 1/(3+sqrt 3): sqrt2 (3+sqrt3) / (2 sqrt6) = (1+sqrt3)/2.
  EXPECT_NEAR(q.max_aspect_ratio, (1 + std::sqrt(3.0)) / 2, 1e-12);
  EXPECT_NEAR(q.mean_aspect_ratio, (1 + std::sqrt(3.0)) / 2, 1e-12);
  EXPECT_EQ(q.max_aspect_element, 0u);
  EXPECT_EQ(q.slivers, 0u);
  ASSERT_EQ(r.orphan.size(), 4u);
  EXPECT_EQ(std::count(r.orphan.begin(), r.orphan.end(), true), 0);
}

TEST(CheckMesh, RegularTetHasAspectRatioOne) {
  const Mesh m = make_mesh({V3(1, 1, 1), V3(1, -1, -1), V3(-1, 1, -1), V3(-1, -1, 1)}, {{0, 1, 2, 3}});
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_NEAR(r.quality.max_aspect_ratio, 1.0, 1e-12);
  EXPECT_NEAR(r.quality.min_dihedral_deg, std::acos(1.0 / 3) * kDeg, 1e-10);
  EXPECT_NEAR(r.quality.max_dihedral_deg, std::acos(1.0 / 3) * kDeg, 1e-10);
  EXPECT_NEAR(r.quality.total_volume, 8.0 / 3, 1e-14);  // edge 2 sqrt2: a^3 / (6 sqrt2)
}

TEST(CheckMesh, CubeSplitsAreClosedWithUnitVolume) {
  for (const Mesh& m : {cube5(), grid(1, 1, 1)}) {
    const CheckReport r = check_mesh(m);
    EXPECT_TRUE(r.ok()) << dump(r);
    EXPECT_TRUE(r.warnings.empty()) << dump(r);
    EXPECT_EQ(r.boundary_faces, 12u);
    EXPECT_EQ(r.positive, m.num_tets());
    EXPECT_NEAR(r.quality.total_volume, 1.0, 1e-14);
  }
  EXPECT_NEAR(check_mesh(grid(1, 1, 1)).quality.max_edge, std::sqrt(3.0), 1e-14) << "Kuhn tets share the diagonal";
  EXPECT_NEAR(check_mesh(cube5()).quality.max_edge, std::sqrt(2.0), 1e-14) << "only face diagonals";
  EXPECT_NEAR(check_mesh(cube5()).quality.max_volume, 1.0 / 3, 1e-14);  // the central tet
}

TEST(CheckMesh, BoxGridLikeBeam3IsClosedOneBody) {
  const Mesh m = grid(3, 10, 2, V3(0.12, 1, 0.04));
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_TRUE(r.warnings.empty()) << dump(r);
  EXPECT_EQ(r.boundary_faces, 2u * 2 * (3 * 10 + 10 * 2 + 3 * 2));
  EXPECT_EQ(r.bodies, 1u);
  EXPECT_EQ(r.boundary_components, 1u);
  EXPECT_NEAR(r.quality.total_volume, 0.12 * 1 * 0.04, 1e-15);
  EXPECT_EQ(r.quality.slivers, 0u);
}

TEST(CheckMesh, InvertedTetIsAnErrorNamingElementAndVolume) {
  Mesh m = grid(2, 2, 2);
  flip(m, 5);
  const CheckReport r = check_mesh(m);
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.inverted, 1u);
  EXPECT_EQ(r.positive, m.num_tets() - 1);
  EXPECT_TRUE(r.mixed_orientation());
  // 1/8 cells: volume 1/48 each.
  EXPECT_TRUE(has_line(r.errors, "element 5 (id 6) is inverted (signed volume -0.0208333)")) << dump(r);
  EXPECT_TRUE(has_line(r.errors, "1 of 48 elements are inverted (mixed orientation: 47 are positive)")) << dump(r);
  EXPECT_NEAR(signed_volume(m, 5), -1.0 / 48, 1e-15);
  EXPECT_NEAR(signed_volume(m, 4), 1.0 / 48, 1e-15);
  EXPECT_NEAR(r.quality.min_volume, -1.0 / 48, 1e-15);
  // Orientation does not change shape: the angles are those of the positive mesh.
  const CheckReport clean = check_mesh(grid(2, 2, 2));
  EXPECT_NEAR(r.quality.min_dihedral_deg, clean.quality.min_dihedral_deg, 1e-12);
  EXPECT_NEAR(r.quality.max_aspect_ratio, clean.quality.max_aspect_ratio, 1e-12);
}

TEST(CheckMesh, AllInvertedIsTheOtherConventionAndFixRestoresTheMesh) {
  const Mesh good = grid(2, 3, 2);
  Mesh m = good;
  for (std::size_t e = 0; e < m.num_tets(); ++e) flip(m, e);
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.inverted, m.num_tets());
  EXPECT_EQ(r.positive, 0u);
  EXPECT_FALSE(r.mixed_orientation());
  EXPECT_TRUE(has_line(r.errors, "72 of 72 elements are inverted (all of them")) << dump(r);
  EXPECT_EQ(r.errors.front().rfind("72 of 72 elements are inverted", 0), 0u) << "the summary comes first";
  EXPECT_NEAR(r.quality.total_volume, -1.0, 1e-14);

  const OrientationFix f = fix_orientation_detailed(m);
  EXPECT_EQ(f.flipped, m.num_tets());
  EXPECT_EQ(f.positive, 0u);
  EXPECT_EQ(f.untouched, 0u);
  EXPECT_EQ(f.total, m.num_tets());
  EXPECT_FALSE(f.mixed());
  EXPECT_EQ(f.warning(), "");
  EXPECT_EQ(m.tets, good.tets);
  EXPECT_EQ(m.tet_ids, good.tet_ids);
  EXPECT_EQ(m.tet_tags, good.tet_tags);
  EXPECT_TRUE(check_mesh(m).ok()) << dump(check_mesh(m));
  EXPECT_EQ(fix_orientation(m), 0u) << "a positive mesh is left as it is";
}

TEST(CheckMesh, MixedOrientationIsFixedPerTetAndSaysSo) {
  const Mesh good = grid(2, 2, 2);
  Mesh m = good;
  for (std::size_t e : {0u, 7u, 40u}) flip(m, e);
  const OrientationFix f = fix_orientation_detailed(m);
  EXPECT_EQ(f.flipped, 3u);
  EXPECT_EQ(f.positive, 45u);
  EXPECT_TRUE(f.mixed());
  EXPECT_EQ(f.warning(), "mixed orientation: 3 of 48 elements flipped");
  EXPECT_EQ(m.tets, good.tets);
  EXPECT_EQ(m.tet_tags, good.tet_tags);
}

TEST(CheckMesh, ListingIsCappedAtMaxListed) {
  Mesh m = grid(2, 2, 2);
  for (std::size_t e = 0; e < m.num_tets(); ++e) flip(m, e);
  CheckOptions opt;
  opt.max_listed = 3;
  const CheckReport r = check_mesh(m, opt);
  EXPECT_EQ(r.inverted, 48u);
  EXPECT_EQ(
      std::count_if(r.errors.begin(), r.errors.end(), [](const std::string& l) { return l.rfind("element ", 0) == 0; }),
      3);
  EXPECT_TRUE(has_line(r.errors, "element 0 (id 1) is inverted")) << dump(r);
  EXPECT_TRUE(has_line(r.errors, "element 2 (id 3) is inverted")) << dump(r);
  EXPECT_FALSE(has_line(r.errors, "element 3 (id 4)")) << dump(r);
  EXPECT_TRUE(has_line(r.errors, "... and 45 more inverted elements")) << dump(r);
}

TEST(CheckMesh, ZeroVolumeTetIsAnErrorAndLeftAloneByFix) {
  Mesh m = grid(1, 1, 1);
  // A separate flat tet: four points in the plane z = 5.
  for (const V3& p : {V3(0, 0, 5), V3(1, 0, 5), V3(0, 1, 5), V3(1, 1, 5)}) {
    m.nodes.push_back(p);
    m.node_ids.push_back(static_cast<std::int64_t>(m.nodes.size()));
  }
  m.tets.push_back({8, 9, 10, 11});
  m.tet_ids.push_back(100);
  m.tet_tags.push_back(0);
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.zero_volume, 1u);
  EXPECT_EQ(r.inverted, 0u);
  EXPECT_TRUE(has_line(r.errors, "element 6 (id 100) has zero volume (signed volume 0)")) << dump(r);
  EXPECT_EQ(r.quality.min_volume, 0.0);
  const Tet before = m.tets[6];
  const OrientationFix f = fix_orientation_detailed(m);
  EXPECT_EQ(f.untouched, 1u);
  EXPECT_EQ(f.flipped, 0u);
  EXPECT_EQ(m.tets[6], before);
}

TEST(CheckMesh, ZeroVolumeThresholdIsRelativeToEachTet) {
  // A tiny but well-shaped tet (unit 1e-6) is not zero; a flat one of unit size is.
  Mesh tiny = corner_tet();
  for (V3& p : tiny.nodes) p *= 1e-6;
  EXPECT_TRUE(check_mesh(tiny).ok()) << dump(check_mesh(tiny));
  Mesh flat = corner_tet();
  flat.nodes[3] = V3(0.3, 0.3, 1e-13);
  const CheckReport r = check_mesh(flat);
  EXPECT_EQ(r.zero_volume, 1u) << dump(r);
  CheckOptions loose;
  loose.zero_volume_rel = 1e-16;
  EXPECT_EQ(check_mesh(flat, loose).zero_volume, 0u);
}

TEST(CheckMesh, RepeatedNodeIsADuplicateErrorWithoutCascade) {
  Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(5, 5, 5)}, {{0, 1, 2, 3}, {0, 4, 4, 2}});
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.duplicate_tets, 1u);
  EXPECT_EQ(r.zero_volume, 0u) << "reported once, as a repeated node";
  EXPECT_EQ(r.errors.size(), 1u) << dump(r);
  EXPECT_TRUE(has_line(r.errors, "element 1 (id 2) uses node 4 (id 5) more than once")) << dump(r);
  EXPECT_EQ(r.boundary_faces, 4u);
  EXPECT_EQ(fix_orientation(m), 0u);
}

TEST(CheckMesh, DuplicateTetIsAnErrorWithoutCascade) {
  Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1)}, {{0, 1, 2, 3}, {3, 1, 0, 2}});
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.duplicate_tets, 1u);
  EXPECT_EQ(r.nonmanifold_faces, 0u);
  EXPECT_EQ(r.errors.size(), 1u) << dump(r);
  EXPECT_TRUE(has_line(r.errors, "element 1 (id 2) has the same nodes as element 0 (id 1)")) << dump(r);
  EXPECT_EQ(r.boundary_faces, 4u);
}

TEST(CheckMesh, ManyCopiesOfOneTetNameTheFirst) {
  Mesh m = corner_tet();
  m.tets.assign(5, m.tets[0]);
  m.tet_ids = {1, 2, 3, 4, 5};
  m.tet_tags.assign(5, 0);
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.duplicate_tets, 4u);
  for (int e = 1; e < 5; ++e)
    EXPECT_TRUE(has_line(r.errors, m.tet_name(e) + " has the same nodes as element 0 (id 1)")) << dump(r);
}

TEST(CheckMesh, OutOfRangeNodeIsAnErrorNeverUB) {
  Mesh m = corner_tet();
  m.tets.push_back({0, 1, 99, 2});
  m.tet_ids.clear();  // no ids: the element is named by position alone
  m.tet_tags.clear();
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.out_of_range, 1u);
  EXPECT_TRUE(has_line(r.errors, "element 1 references node 99, out of range (the mesh has 4 nodes)")) << dump(r);
  EXPECT_TRUE(std::isnan(signed_volume(m, 1)));
  EXPECT_TRUE(std::isnan(signed_volume(m, 7)));
  EXPECT_EQ(r.boundary_faces, 4u);
  const OrientationFix f = fix_orientation_detailed(m);
  EXPECT_EQ(f.untouched, 1u);
  EXPECT_EQ(m.tets[1], (Tet{0, 1, 99, 2}));
}

TEST(CheckMesh, OrphanNodesAreAWarning) {
  Mesh m = grid(1, 1, 1);
  m.nodes.push_back(V3(9, 9, 9));
  m.node_ids.push_back(42);
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.orphan_nodes, 1u);
  ASSERT_EQ(r.orphan.size(), 9u);
  EXPECT_TRUE(r.orphan[8]);
  EXPECT_EQ(std::count(r.orphan.begin(), r.orphan.end(), true), 1);
  EXPECT_TRUE(has_line(r.warnings, "1 orphan node (used by no element; left out of the model): node 8 (id 42)"))
      << dump(r);
}

TEST(CheckMesh, TwoTetsSharingAFaceAreOneClosedBody) {
  const Mesh m =
      make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(0, 0, -1)}, {{0, 1, 2, 3}, {0, 1, 2, 4}});
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_TRUE(r.warnings.empty()) << dump(r);
  EXPECT_EQ(r.boundary_faces, 6u);
  EXPECT_EQ(r.bodies, 1u);
}

TEST(CheckMesh, ThreeTetsOnOneFaceIsANonManifoldFace) {
  const Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(0, 0, -1), V3(0.2, 0.2, 2)},
                           {{0, 1, 2, 3}, {0, 1, 2, 4}, {0, 1, 2, 5}});
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.nonmanifold_faces, 1u);
  EXPECT_TRUE(has_line(r.errors,
                       "non-manifold face (node 0 (id 1), node 1 (id 2), node 2 (id 3)) is shared by 3 elements: "
                       "element 0 (id 1), element 1 (id 2), element 2 (id 3)"))
      << dump(r);
}

TEST(CheckMesh, TwoTetsSharingOnlyAnEdgeIsANonManifoldBoundaryEdge) {
  const Mesh m = make_mesh({V3(0, 0, 0), V3(0, 0, 1), V3(1, 0, 0), V3(0, 1, 0), V3(-1, 0, 0), V3(0, -1, 0)},
                           {{0, 1, 2, 3}, {0, 1, 4, 5}});
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.nonmanifold_edges, 1u);
  EXPECT_TRUE(has_line(r.errors, "non-manifold boundary edge (node 0 (id 1), node 1 (id 2)): in 4 boundary faces"))
      << dump(r);
  EXPECT_EQ(r.bodies, 2u);
  EXPECT_EQ(r.boundary_components, 1u);
}

TEST(CheckMesh, OpenBoundaryIsNamed) {
  // Three tets on face (0,1,2), then a fourth that closes two of the three fans at edge (0,1): one boundary face
  // is left on that edge. Only non-manifold faces can leave a boundary edge odd, so both errors appear.
  const Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(0.1, 0.3, -1), V3(0.2, 0.2, 2)},
                           {{0, 1, 2, 3}, {0, 1, 2, 4}, {0, 1, 2, 5}, {0, 1, 3, 4}});
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.nonmanifold_faces, 1u);
  EXPECT_EQ(r.zero_volume, 0u) << dump(r);
  EXPECT_EQ(r.inverted, 0u) << dump(r);
  EXPECT_TRUE(has_line(r.errors, "open boundary: edge (node 0 (id 1), node 1 (id 2)) is in only one boundary face"))
      << dump(r);
}

TEST(CheckMesh, SeveralBodiesAreAWarning) {
  Mesh a = grid(1, 1, 1);
  const Mesh b = grid(1, 1, 1, V3(1, 1, 1), V3(3, 0, 0));
  const auto off = static_cast<std::uint32_t>(a.nodes.size());
  for (std::size_t i = 0; i < b.nodes.size(); ++i) {
    a.nodes.push_back(b.nodes[i]);
    a.node_ids.push_back(static_cast<std::int64_t>(a.nodes.size()));
  }
  for (Tet t : b.tets) {
    for (auto& v : t) v += off;
    a.tets.push_back(t);
    a.tet_ids.push_back(static_cast<std::int64_t>(a.tets.size()));
    a.tet_tags.push_back(0);
  }
  const CheckReport r = check_mesh(a);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.bodies, 2u);
  EXPECT_EQ(r.boundary_components, 2u);
  EXPECT_TRUE(has_line(r.warnings, "boundary has 2 connected components (2 separate bodies)")) << dump(r);
}

TEST(CheckMesh, CavityIsASecondBoundaryComponentOfOneBody) {
  Mesh m = grid(3, 3, 3);
  // Remove the 6 tets of the central cell (cells are numbered x fastest, 6 tets each).
  const std::size_t centre = 6 * (1 + 3 * (1 + 3 * 1));
  m.tets.erase(m.tets.begin() + static_cast<std::ptrdiff_t>(centre),
               m.tets.begin() + static_cast<std::ptrdiff_t>(centre + 6));
  m.tet_ids.resize(m.tets.size());
  m.tet_tags.resize(m.tets.size());
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.bodies, 1u);
  EXPECT_EQ(r.boundary_components, 2u);
  EXPECT_EQ(r.boundary_faces, 12u * 9 + 12u);
  EXPECT_TRUE(has_line(r.warnings, "boundary has 2 connected components (1 body; 1 cavity or inner shell)")) << dump(r);
  EXPECT_NEAR(r.quality.total_volume, 26.0 / 27, 1e-14);
}

TEST(CheckMesh, TetsTouchingAtANodeArePinched) {
  const Mesh m =
      make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(-1, 0, 0), V3(0, -1, 0), V3(0, 0, -1)},
                {{0, 1, 2, 3}, {0, 4, 5, 6}});
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.pinched_nodes, 1u);
  EXPECT_TRUE(has_line(r.warnings,
                       "boundary is pinched at 1 node (separate parts of the surface touch only there): "
                       "node 0 (id 1)"))
      << dump(r);
}

TEST(CheckMesh, SliverIsAWarningWithTheWorstElement) {
  Mesh m = grid(1, 1, 1);
  // Four nearly coplanar points, well apart from each other: the classic sliver.
  for (const V3& p : {V3(4, 0, 0), V3(6, 0, 0), V3(5, 1, 0.01), V3(5, -1, 0.01)}) {
    m.nodes.push_back(p);
    m.node_ids.push_back(static_cast<std::int64_t>(m.nodes.size()));
  }
  Tet t{8, 9, 10, 11};
  if (vol(m.nodes, t) < 0) std::swap(t[2], t[3]);
  m.tets.push_back(t);
  m.tet_ids.push_back(77);
  m.tet_tags.push_back(0);
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.quality.slivers, 1u);
  EXPECT_EQ(r.quality.min_dihedral_element, 6u);
  EXPECT_LT(r.quality.min_dihedral_deg, 5.0);
  EXPECT_GT(r.quality.min_dihedral_deg, 0.0);
  EXPECT_GT(r.quality.max_dihedral_deg, 175.0);
  EXPECT_GT(r.quality.max_aspect_ratio, 10.0);
  EXPECT_EQ(r.quality.max_aspect_element, 6u);
  EXPECT_TRUE(has_line(r.warnings, "1 sliver element (min dihedral angle below 5 deg); worst element 6 (id 77) with"))
      << dump(r);
}

TEST(CheckMesh, SliverThresholdIsAnOption) {
  // Kuhn tets have dihedral angles of 45, 60 and 90 degrees.
  const Mesh m = grid(2, 2, 2);
  EXPECT_NEAR(check_mesh(m).quality.min_dihedral_deg, 45.0, 1e-10);
  EXPECT_NEAR(check_mesh(m).quality.max_dihedral_deg, 90.0, 1e-10);
  CheckOptions opt;
  opt.sliver_dihedral_deg = 50;
  EXPECT_EQ(check_mesh(m, opt).quality.slivers, m.num_tets());
}

TEST(CheckMesh, NonFiniteCoordinateIsAnError) {
  Mesh m = grid(1, 1, 1);
  m.nodes[3].y() = std::nan("");
  const CheckReport r = check_mesh(m);
  EXPECT_EQ(r.nonfinite_nodes, 1u);
  EXPECT_TRUE(has_line(r.errors, "node 3 (id 4) has a non-finite coordinate")) << dump(r);
  EXPECT_TRUE(std::isfinite(r.quality.total_volume));
  EXPECT_EQ(fix_orientation_detailed(m).untouched,
            static_cast<std::size_t>(std::count_if(m.tets.begin(), m.tets.end(), [](const Tet& t) {
              return std::find(t.begin(), t.end(), 3u) != t.end();
            })));
}

TEST(CheckMesh, EmptyAndInconsistentMeshesAreErrors) {
  const CheckReport empty = check_mesh(Mesh{});
  EXPECT_TRUE(has_line(empty.errors, "the mesh has no elements")) << dump(empty);
  EXPECT_EQ(empty.quality.total_volume, 0.0);
  Mesh m = grid(1, 1, 1);
  m.tet_tags.pop_back();
  EXPECT_TRUE(has_line(check_mesh(m).errors, "tet_tags has 5 entries for 6 elements"));
}

TEST(CheckMesh, LargeGridIsCheckedQuickly) {
  const Mesh m = grid(40, 40, 40);  // 384000 tets
  const auto t0 = std::chrono::steady_clock::now();
  const CheckReport r = check_mesh(m);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.boundary_faces, 12u * 40 * 40);
  EXPECT_NEAR(r.quality.total_volume, 1.0, 1e-12);
  // Loose bound: the machine is shared; a quadratic pass would take minutes.
  EXPECT_LT(s, 30.0);
  RecordProperty("check_seconds", std::to_string(s));
}

// ---- Real meshes (tests/data/meshes, see SOURCES.md) ----

// Reads tests/data/meshes/<name>; false (with the reason) only while that format's reader is still a stub, so the
// test skips instead of failing. Any other read error fails the test.
bool load(const std::string& name, Mesh& out, std::string& why) {
  try {
    out = read_mesh(std::string(TENSORHAP_TEST_DATA) + "/meshes/" + name);
    return true;
  } catch (const InputError& e) {
    why = e.what();
    if (why.find("not implemented") == std::string::npos) throw;
    return false;
  }
}

TEST(CheckRealMesh, LiverIsCleanAndClosed) {
  Mesh m;
  std::string why;
  if (!load("liver.msh", m, why)) GTEST_SKIP() << why;
  ASSERT_EQ(m.num_nodes(), 181u);
  ASSERT_EQ(m.num_tets(), 596u);
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_TRUE(r.warnings.empty()) << dump(r);
  EXPECT_EQ(r.positive, 596u);
  EXPECT_EQ(r.inverted, 0u);
  EXPECT_EQ(r.boundary_faces, 276u);
  EXPECT_EQ(r.boundary_components, 1u);
  EXPECT_EQ(r.bodies, 1u);
  EXPECT_EQ(r.orphan_nodes, 0u);
  EXPECT_NEAR(r.quality.total_volume, 36.56, 0.005);
  EXPECT_GT(r.quality.min_volume, 0);
  EXPECT_GT(r.quality.min_dihedral_deg, 5.0);
  EXPECT_LT(r.quality.max_dihedral_deg, 180.0);
  EXPECT_GE(r.quality.mean_aspect_ratio, 1.0);
  EXPECT_GE(r.quality.max_aspect_ratio, r.quality.mean_aspect_ratio);
}

TEST(CheckRealMesh, Liver2IsCleanAndItsFileTrianglesAreTheBoundary) {
  Mesh m;
  std::string why;
  if (!load("liver2.msh", m, why)) GTEST_SKIP() << why;
  ASSERT_EQ(m.num_nodes(), 507u);
  ASSERT_EQ(m.num_tets(), 1493u);
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.inverted, 0u);
  EXPECT_EQ(r.boundary_faces, m.triangles.size());
  EXPECT_EQ(r.boundary_components, 1u);
  EXPECT_NEAR(r.quality.total_volume, 1.125, 0.001);
}

TEST(CheckRealMesh, Beam3IsTheBox) {
  Mesh m;
  std::string why;
  if (!load("beam3_tet.veg", m, why)) GTEST_SKIP() << why;
  ASSERT_EQ(m.num_nodes(), 208u);
  ASSERT_EQ(m.num_tets(), 450u);
  const CheckReport r = check_mesh(m);
  EXPECT_TRUE(r.ok()) << dump(r);
  EXPECT_EQ(r.boundary_components, 1u);
  EXPECT_NEAR(r.quality.total_volume, 0.12 * 1 * 0.04, 1e-9 * 0.0048);
}

TEST(CheckRealMesh, InvertedCopiesOfAllRealMeshesAreFixedBack) {
  for (const char* name : {"liver.msh", "liver2.msh", "beam3_tet.veg"}) {
    SCOPED_TRACE(name);
    Mesh m;
    std::string why;
    if (!load(name, m, why)) continue;  // that reader is not there yet; the per-mesh test reports the skip
    const Mesh good = m;
    for (std::size_t e = 0; e < m.num_tets(); ++e) flip(m, e);
    const CheckReport bad = check_mesh(m);
    EXPECT_EQ(bad.inverted, m.num_tets());
    EXPECT_FALSE(bad.mixed_orientation());
    const OrientationFix f = fix_orientation_detailed(m);
    EXPECT_EQ(f.flipped, m.num_tets());
    EXPECT_FALSE(f.mixed());
    EXPECT_EQ(m.tets, good.tets);
    EXPECT_TRUE(check_mesh(m).ok()) << dump(check_mesh(m));
  }
}

}  // namespace
}  // namespace tensorhap::mesh
