// extract_surface on meshes built in code: which faces, their winding, tags, node numbering and normals.
#include "tensorhap/mesh/surface.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "tensorhap/mesh/check.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/util/error.h"

namespace tensorhap::mesh {
namespace {

using Tet = std::array<std::uint32_t, 4>;
using Tri = std::array<std::uint32_t, 3>;
using V3 = Eigen::Vector3d;

double vol(const std::vector<V3>& p, const Tet& t) {
  return (p[t[1]] - p[t[0]]).dot((p[t[2]] - p[t[0]]).cross(p[t[3]] - p[t[0]])) / 6.0;
}

Mesh make_mesh(std::vector<V3> nodes, std::vector<Tet> tets) {
  Mesh m;
  m.nodes = std::move(nodes);
  for (std::size_t i = 0; i < m.nodes.size(); ++i) m.node_ids.push_back(static_cast<std::int64_t>(i + 1));
  for (Tet& t : tets)
    if (vol(m.nodes, t) < 0) std::swap(t[2], t[3]);
  m.tets = std::move(tets);
  m.tet_ids.resize(m.tets.size());
  for (std::size_t e = 0; e < m.tets.size(); ++e) m.tet_ids[e] = static_cast<std::int64_t>(e + 1);
  m.tet_tags.assign(m.tets.size(), 0);
  return m;
}

// nx*ny*nz cells of 6 Kuhn tets each (conforming), as in check_test.cc.
Mesh grid(int nx, int ny, int nz, V3 size = V3(1, 1, 1)) {
  std::vector<V3> p;
  auto id = [&](int i, int j, int k) { return static_cast<std::uint32_t>(i + (nx + 1) * (j + (ny + 1) * k)); };
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) p.emplace_back(size.x() * i / nx, size.y() * j / ny, size.z() * k / nz);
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

V3 area_vector(const Mesh& m, const Tri& t) {
  return 0.5 * (m.nodes[t[1]] - m.nodes[t[0]]).cross(m.nodes[t[2]] - m.nodes[t[0]]);
}
V3 centroid(const Mesh& m, const Tri& t) { return (m.nodes[t[0]] + m.nodes[t[1]] + m.nodes[t[2]]) / 3.0; }

// Divergence theorem with F = x/3: V = (1/3) sum (centroid . n) area, exact for flat triangles.
double enclosed_volume(const Mesh& m, const Surface& s) {
  double v = 0;
  for (const Tri& t : s.triangles) v += centroid(m, t).dot(area_vector(m, t)) / 3.0;
  return v;
}

V3 total_area_vector(const Mesh& m, const Surface& s) {
  V3 a = V3::Zero();
  for (const Tri& t : s.triangles) a += area_vector(m, t);
  return a;
}

Tri sorted(Tri t) {
  std::sort(t.begin(), t.end());
  return t;
}

// Structural invariants every surface must satisfy.
void expect_consistent(const Mesh& m, const Surface& s) {
  const std::size_t nb = s.triangles.size();
  ASSERT_EQ(s.triangle_tags.size(), nb);
  ASSERT_EQ(s.triangle_tet.size(), nb);
  ASSERT_EQ(s.triangle_face.size(), nb);
  ASSERT_EQ(s.normals.size(), s.nodes.size());
  ASSERT_EQ(s.node_of.size(), m.num_nodes());
  EXPECT_TRUE(std::is_sorted(s.nodes.begin(), s.nodes.end()));
  EXPECT_EQ(std::adjacent_find(s.nodes.begin(), s.nodes.end()), s.nodes.end());
  for (std::size_t i = 0; i < s.nodes.size(); ++i) EXPECT_EQ(s.node_of[s.nodes[i]], static_cast<std::int32_t>(i));
  EXPECT_EQ(static_cast<std::size_t>(std::count_if(s.node_of.begin(), s.node_of.end(), [](auto v) { return v >= 0; })),
            s.nodes.size());
  for (std::size_t f = 0; f < nb; ++f) {
    // The triangle is local face triangle_face of tet triangle_tet, with the kTetFaces winding.
    const Tet& t = m.tets[s.triangle_tet[f]];
    const auto& lf = kTetFaces[s.triangle_face[f]];
    EXPECT_EQ(s.triangles[f], (Tri{t[lf[0]], t[lf[1]], t[lf[2]]}));
    if (f > 0) {
      EXPECT_LT(std::pair(s.triangle_tet[f - 1], s.triangle_face[f - 1]),
                std::pair(s.triangle_tet[f], s.triangle_face[f]));
    }
    for (std::uint32_t v : s.triangles[f]) EXPECT_GE(s.node_of[v], 0);
  }
  for (const V3& n : s.normals) EXPECT_NEAR(n.norm(), 1.0, 1e-12);
}

TEST(ExtractSurface, SingleTetIsItsFourFacesWoundOutward) {
  const Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1)}, {{0, 1, 2, 3}});
  const Surface s = extract_surface(m);
  expect_consistent(m, s);
  ASSERT_EQ(s.triangles.size(), 4u);
  EXPECT_EQ(s.nodes, (std::vector<std::uint32_t>{0, 1, 2, 3}));
  const V3 c(0.25, 0.25, 0.25);
  for (const Tri& t : s.triangles) EXPECT_GT(area_vector(m, t).dot(centroid(m, t) - c), 0);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_GT(s.normals[i].dot(m.nodes[i] - c), 0);
  // The corner at the origin sees three unit-axis faces of equal area: the normal is -(1,1,1)/sqrt3.
  EXPECT_NEAR((s.normals[0] + V3(1, 1, 1).normalized()).norm(), 0, 1e-15);
  EXPECT_NEAR(enclosed_volume(m, s), 1.0 / 6, 1e-15);
  EXPECT_NEAR(total_area_vector(m, s).norm(), 0, 1e-15);
}

TEST(ExtractSurface, SharedFaceIsNotBoundary) {
  const Mesh m =
      make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(0, 0, -1)}, {{0, 1, 2, 3}, {0, 1, 2, 4}});
  const Surface s = extract_surface(m);
  expect_consistent(m, s);
  ASSERT_EQ(s.triangles.size(), 6u);
  for (const Tri& t : s.triangles) EXPECT_NE(sorted(t), (Tri{0, 1, 2}));
  EXPECT_EQ(s.nodes.size(), 5u);
  EXPECT_NEAR(enclosed_volume(m, s), 2.0 / 6, 1e-15);
}

TEST(ExtractSurface, BoxGridIsClosedAndOutward) {
  const int nx = 3, ny = 10, nz = 2;
  const V3 size(0.12, 1, 0.04);
  const Mesh m = grid(nx, ny, nz, size);
  const Surface s = extract_surface(m);
  expect_consistent(m, s);
  EXPECT_EQ(s.triangles.size(), 2u * 2 * (nx * ny + ny * nz + nx * nz));
  EXPECT_EQ(s.nodes.size(), static_cast<std::size_t>((nx + 1) * (ny + 1) * (nz + 1) - (nx - 1) * (ny - 1) * (nz - 1)));
  EXPECT_NEAR(total_area_vector(m, s).norm(), 0, 1e-15);
  EXPECT_NEAR(enclosed_volume(m, s), 0.12 * 0.04, 1e-16);
  EXPECT_NEAR(enclosed_volume(m, s), check_mesh(m).quality.total_volume, 1e-9 * 0.12 * 0.04);
  // Every boundary face points along the box face it lies on.
  const V3 c = size / 2;
  for (const Tri& t : s.triangles) {
    const V3 n = area_vector(m, t).normalized();
    const V3 off = centroid(m, t) - c;
    int axis = 0;
    n.cwiseAbs().maxCoeff(&axis);
    EXPECT_NEAR(std::abs(n[axis]), 1.0, 1e-12);
    EXPECT_GT(n[axis] * off[axis], 0);
    EXPECT_NEAR(std::abs(off[axis]), size[axis] / 2, 1e-12);
  }
  for (std::size_t i = 0; i < m.num_nodes(); ++i) {
    const V3 off = m.nodes[i] - c;
    const V3 rel = off.cwiseQuotient(size / 2).cwiseAbs();
    const int on_faces = (rel.array() > 1 - 1e-12).count();
    if (on_faces == 0) {
      EXPECT_EQ(s.node_of[i], -1) << "interior node " << i;
      continue;
    }
    ASSERT_GE(s.node_of[i], 0) << "boundary node " << i;
    const V3& n = s.normals[static_cast<std::size_t>(s.node_of[i])];
    if (on_faces == 1) {
      // Inside a flat face the area-weighted normal is the face normal exactly.
      int axis = 0;
      rel.maxCoeff(&axis);
      EXPECT_NEAR(n[axis], off[axis] > 0 ? 1 : -1, 1e-12) << "node " << i;
    } else {
      // On edges and corners it leans outward along every face the node is on.
      for (int a = 0; a < 3; ++a) {
        if (rel[a] > 1 - 1e-12) {
          EXPECT_GT(n[a] * off[a], 0) << "node " << i;
        }
      }
    }
  }
}

TEST(ExtractSurface, OutputIsDeterministicAndTetOrdered) {
  const Mesh m = grid(3, 2, 2);
  const Surface a = extract_surface(m), b = extract_surface(m);
  expect_consistent(m, a);
  EXPECT_EQ(a.triangles, b.triangles);
  EXPECT_EQ(a.triangle_tet, b.triangle_tet);
  EXPECT_EQ(a.nodes, b.nodes);
  // Tet 0 sits in the corner cell and has a face on the box: by the documented order it comes first.
  EXPECT_EQ(a.triangle_tet.front(), 0u);
}

TEST(ExtractSurface, TagsComeFromFileTrianglesInAnyNodeOrder) {
  Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1)}, {{0, 1, 2, 3}});
  m.triangles = {
      {{3, 2, 1}, 7},   // face opposite node 0, reversed
      {{1, 0, 3}, 8},   // face opposite node 2, rotated and reversed
      {{0, 3, 1}, 99},  // the same face again: the first in file order wins
      {{0, 1, 9}, 5},   // references no face of the surface (and a node out of range): ignored
  };
  const Surface s = extract_surface(m);
  expect_consistent(m, s);
  ASSERT_EQ(s.triangles.size(), 4u);
  for (std::size_t f = 0; f < 4; ++f) {
    const Tri k = sorted(s.triangles[f]);
    const std::int32_t want = k == Tri{1, 2, 3} ? 7 : k == Tri{0, 1, 3} ? 8 : 0;
    EXPECT_EQ(s.triangle_tags[f], want) << "triangle " << f;
  }
}

TEST(ExtractSurface, InvertedTetsWindInwardUntilFixed) {
  Mesh m = grid(2, 2, 2);
  for (Tet& t : m.tets) std::swap(t[2], t[3]);
  const Surface in = extract_surface(m);
  EXPECT_NEAR(enclosed_volume(m, in), -1.0, 1e-14);
  EXPECT_EQ(fix_orientation(m), m.num_tets());
  const Surface out = extract_surface(m);
  expect_consistent(m, out);
  EXPECT_NEAR(enclosed_volume(m, out), 1.0, 1e-14);
  EXPECT_EQ(in.nodes, out.nodes);
}

TEST(ExtractSurface, BadTetsAreSkippedAndOrphansAreNotSurface) {
  Mesh m = make_mesh({V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1), V3(7, 7, 7)}, {{0, 1, 2, 3}});
  m.tets.push_back({0, 1, 2, 1000});  // out of range
  m.tets.push_back({0, 1, 1, 2});     // repeated node
  const Surface s = extract_surface(m);
  ASSERT_EQ(s.triangles.size(), 4u);
  for (std::uint32_t e : s.triangle_tet) EXPECT_EQ(e, 0u);
  EXPECT_EQ(s.node_of[4], -1);
  EXPECT_EQ(s.nodes.size(), 4u);
  const Surface empty = extract_surface(Mesh{});
  EXPECT_TRUE(empty.triangles.empty());
  EXPECT_TRUE(empty.nodes.empty());
}

TEST(ExtractSurface, CavityWallsPointIntoTheCavity) {
  Mesh m = grid(3, 3, 3);
  const std::size_t centre = 6 * (1 + 3 * (1 + 3 * 1));
  m.tets.erase(m.tets.begin() + static_cast<std::ptrdiff_t>(centre),
               m.tets.begin() + static_cast<std::ptrdiff_t>(centre + 6));
  const Surface s = extract_surface(m);
  expect_consistent(m, s);
  EXPECT_EQ(s.triangles.size(), 12u * 9 + 12u);
  EXPECT_NEAR(enclosed_volume(m, s), 26.0 / 27, 1e-14);
  // Outward from the body means towards the cavity's centre on its walls.
  const V3 c(0.5, 0.5, 0.5);
  for (const Tri& t : s.triangles) {
    const V3 off = centroid(m, t) - c;
    if (off.lpNorm<Eigen::Infinity>() < 0.2) {
      EXPECT_LT(area_vector(m, t).dot(off), 0);
    }
  }
}

// ---- Real meshes (tests/data/meshes, see SOURCES.md) ----

// As in check_test.cc: skips only while the format's reader is still a stub.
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

// Barycentric coordinates of x in tet e.
Eigen::Vector4d barycentric(const Mesh& m, std::uint32_t e, const V3& x) {
  const Tet& t = m.tets[e];
  Eigen::Matrix3d a;
  a << m.nodes[t[1]] - m.nodes[t[0]], m.nodes[t[2]] - m.nodes[t[0]], m.nodes[t[3]] - m.nodes[t[0]];
  const V3 l = a.lu().solve(x - m.nodes[t[0]]);
  return Eigen::Vector4d(1 - l.sum(), l[0], l[1], l[2]);
}

// What every real mesh's surface must satisfy: closed (sum of n dA = 0), outward (divergence theorem gives the
// tets' volume; a step along each triangle's normal leaves its tet, a step against it enters), and a genus-0
// closed 2-manifold (Euler characteristic 2, each edge in exactly two triangles).
void expect_closed_outward(const Mesh& m, const Surface& s) {
  expect_consistent(m, s);
  const CheckReport r = check_mesh(m);
  double area = 0;
  for (const Tri& t : s.triangles) area += area_vector(m, t).norm();
  EXPECT_LT(total_area_vector(m, s).norm(), 1e-12 * area);
  EXPECT_NEAR(enclosed_volume(m, s), r.quality.total_volume, 1e-9 * r.quality.total_volume);
  for (std::size_t f = 0; f < s.triangles.size(); ++f) {
    const Tri& t = s.triangles[f];
    const V3 a = area_vector(m, t);
    const V3 step = 1e-3 * std::sqrt(a.norm()) * a.normalized();
    const Eigen::Vector4d in = barycentric(m, s.triangle_tet[f], centroid(m, t) - step);
    const Eigen::Vector4d out = barycentric(m, s.triangle_tet[f], centroid(m, t) + step);
    EXPECT_GT(in.minCoeff(), 0) << "triangle " << f;
    EXPECT_LT(out.minCoeff(), 0) << "triangle " << f;
  }
  std::vector<std::pair<std::uint32_t, std::uint32_t>> edges;
  for (const Tri& t : s.triangles)
    for (int i = 0; i < 3; ++i) edges.emplace_back(std::minmax(t[i], t[(i + 1) % 3]));
  std::sort(edges.begin(), edges.end());
  for (std::size_t i = 0; i < edges.size(); i += 2) {
    ASSERT_LT(i + 1, edges.size());
    EXPECT_EQ(edges[i], edges[i + 1]);
    if (i + 2 < edges.size()) {
      EXPECT_NE(edges[i], edges[i + 2]);
    }
  }
  const auto euler =
      static_cast<long>(s.nodes.size()) - static_cast<long>(edges.size() / 2) + static_cast<long>(s.triangles.size());
  EXPECT_EQ(euler, 2);
}

TEST(ExtractSurfaceRealMesh, LiverHas276OutwardTriangles) {
  Mesh m;
  std::string why;
  if (!load("liver.msh", m, why)) GTEST_SKIP() << why;
  const Surface s = extract_surface(m);
  EXPECT_EQ(s.triangles.size(), 276u);
  EXPECT_EQ(s.nodes.size(), 140u);  // Euler: 276 / 2 + 2
  expect_closed_outward(m, s);
  for (std::int32_t tag : s.triangle_tags) EXPECT_EQ(tag, 0) << "the file has no triangles";
}

TEST(ExtractSurfaceRealMesh, Liver2MatchesItsFileTriangles) {
  Mesh m;
  std::string why;
  if (!load("liver2.msh", m, why)) GTEST_SKIP() << why;
  ASSERT_FALSE(m.triangles.empty());
  const Surface s = extract_surface(m);
  EXPECT_EQ(s.triangles.size(), m.triangles.size());
  expect_closed_outward(m, s);
  // Every surface triangle is one of the file's, so every one gets the file's tag.
  for (std::size_t f = 0; f < s.triangles.size(); ++f) EXPECT_EQ(s.triangle_tags[f], m.triangles.front().tag);
}

TEST(ExtractSurfaceRealMesh, Beam3SurfaceSpansTheBox) {
  Mesh m;
  std::string why;
  if (!load("beam3_tet.veg", m, why)) GTEST_SKIP() << why;
  const Surface s = extract_surface(m);
  expect_closed_outward(m, s);
  V3 lo = V3::Constant(1e300), hi = V3::Constant(-1e300);
  for (std::uint32_t v : s.nodes) {
    lo = lo.cwiseMin(m.nodes[v]);
    hi = hi.cwiseMax(m.nodes[v]);
  }
  EXPECT_NEAR((hi - lo - V3(0.12, 1, 0.04)).norm(), 0, 1e-9);
}

}  // namespace
}  // namespace tensorhap::mesh
