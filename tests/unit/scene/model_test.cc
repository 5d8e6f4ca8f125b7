// Model resolution over box meshes: exactly which nodes are candidates and stored, region errors, mesh units,
// per-tag and image materials.
#include "tensorhap/scene/model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include "../common/test_meshes.h"
#include "tensorhap/fem/elasticity.h"
#include "tensorhap/util/error.h"

namespace tensorhap::scene {
namespace {

using fixtures::box_mesh;
using fixtures::box_node;
namespace fs = std::filesystem;

// The box of every test: 4 x 2 x 2 unit cells, 4 m x 2 m x 2 m, so grid point (i, j, k) sits at (i, j, k) m.
constexpr int kNx = 4, kNy = 2, kNz = 2;
constexpr std::size_t kNodes = (kNx + 1) * (kNy + 1) * (kNz + 1);  // 45

bool on_box_surface(int i, int j, int k) { return i == 0 || i == kNx || j == 0 || j == kNy || k == 0 || k == kNz; }

// The header of a scene on `mesh_file` (unit m unless given), with the face x = 0 fixed.
std::string header(const std::string& mesh_file, const std::string& unit = "m", const std::string& extra_mesh = "") {
  return "[mesh]\n"
         "file = \"" +
         mesh_file + "\"\nunit = \"" + unit + "\"\n" + extra_mesh +
         "[material]\n"
         "youngs_pa = 3000.0\n"
         "poisson = 0.3\n"
         "[[fixed]]\n"
         "box = { min = [-0.1, -0.1, -0.1], max = [0.1, 2.1, 2.1] }\n";
}
constexpr int kHeaderLines = 8;  // lines in header() without extra_mesh

class ModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fixtures::temp_dir(std::string("model-") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fixtures::write_medit(dir_ / "box.mesh", box_mesh(kNx, kNy, kNz, 4, 2, 2));
  }
  void TearDown() override { fs::remove_all(dir_); }

  Model build(const std::string& scene_text, const std::string& name = "scene.toml") {
    fixtures::write_text(dir_ / name, scene_text);
    return build_model(load_scene(dir_ / name));
  }
  // The InputError message of building the scene ("" when it builds).
  std::string error_of(const std::string& scene_text) {
    try {
      build(scene_text);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  std::string at(int line) const { return (dir_ / "scene.toml").string() + ":" + std::to_string(line) + ": "; }

  fs::path dir_;
};

std::vector<std::uint32_t> expected_nodes(const std::function<bool(int, int, int)>& pred) {
  std::vector<std::uint32_t> out;
  for (int k = 0; k <= kNz; ++k)
    for (int j = 0; j <= kNy; ++j)
      for (int i = 0; i <= kNx; ++i)
        if (pred(i, j, k)) out.push_back(box_node(kNx, kNy, i, j, k));
  std::sort(out.begin(), out.end());
  return out;
}

TEST_F(ModelTest, CandidatesAreExactlyTheFreeSurfaceNodesInsideTouchable) {
  // Touchable x >= 1.5: grid columns i = 2, 3, 4 minus the interior nodes (i, 1, 1).
  const Model m =
      build(header("box.mesh") + "[contact]\ntouchable = { box = { min = [1.5, -1, -1], max = [9, 9, 9] } }\n");
  ASSERT_EQ(m.mesh.num_nodes(), kNodes);
  EXPECT_EQ(m.candidates, expected_nodes([](int i, int j, int k) { return i >= 2 && on_box_surface(i, j, k); }));
  EXPECT_EQ(m.candidates.size(), 25u);
  // The 9 nodes of the face x = 0 are fixed and have no DOFs.
  EXPECT_EQ(std::count(m.fixed.begin(), m.fixed.end(), 1), 9);
  EXPECT_EQ(m.num_dofs, 3 * 36);
  for (auto n : expected_nodes([](int i, int, int) { return i == 0; })) {
    EXPECT_EQ(m.fixed[n], 1) << n;
    EXPECT_EQ(m.dof_of[n], -1) << n;
  }

  // Touchable x <= 1.5 contains the fixed face and an interior node: neither is a candidate.
  const Model m2 =
      build(header("box.mesh") + "[contact]\ntouchable = { box = { min = [-1, -1, -1], max = [1.5, 9, 9] } }\n");
  EXPECT_EQ(m2.candidates, expected_nodes([](int i, int j, int k) { return i == 1 && on_box_surface(i, j, k); }));
  EXPECT_EQ(m2.candidates.size(), 8u);

  // Default: the whole free surface.
  const Model m3 = build(header("box.mesh"));
  EXPECT_EQ(m3.candidates, expected_nodes([](int i, int j, int k) { return i > 0 && on_box_surface(i, j, k); }));
  EXPECT_EQ(m3.candidates.size(), 42u - 9u);
}

TEST_F(ModelTest, TouchableWithNoFreeSurfaceNodeIsAnError) {
  // Only the interior node (2, 1, 1) and nothing else lies in this sphere.
  const std::string msg =
      error_of(header("box.mesh") + "[contact]\ntouchable = { sphere = { center = [2, 1, 1], radius = 0.5 } }\n");
  EXPECT_EQ(msg.rfind(at(kHeaderLines + 2), 0), 0u) << msg;
  EXPECT_NE(msg.find("selects no free surface node"), std::string::npos) << msg;
}

TEST_F(ModelTest, StoredNodesSurfaceAllAndExtra) {
  const auto surface = expected_nodes(on_box_surface);
  const Model m = build(header("box.mesh"));
  EXPECT_EQ(m.stored, surface);  // the fixed surface nodes are stored too (they are part of the rendered surface)
  EXPECT_EQ(m.stored.size(), 42u);

  const Model all = build(header("box.mesh") + "[storage]\nnodes = \"all\"\n");
  EXPECT_EQ(all.stored.size(), kNodes);

  const std::uint32_t interior = box_node(kNx, kNy, 3, 1, 1);
  const Model extra = build(header("box.mesh") + "[storage]\nextra = { nodes = [" + std::to_string(interior) + "] }\n");
  auto want = surface;
  want.push_back(interior);
  std::sort(want.begin(), want.end());
  EXPECT_EQ(extra.stored, want);
  EXPECT_EQ(std::count(extra.candidates.begin(), extra.candidates.end(), interior), 0);
}

TEST_F(ModelTest, NodePositionOutOfRange) {
  const std::string msg =
      error_of(header("box.mesh") + "[[spring]]\nnodes = [0, 45]\nk_n_per_m = 1\ndirection = [1, 0, 0]\n");
  EXPECT_EQ(msg.rfind(at(kHeaderLines + 1), 0), 0u) << msg;
  EXPECT_NE(msg.find("node 45 is not in"), std::string::npos) << msg;
  EXPECT_NE(msg.find("(45 nodes, positions 0..44)"), std::string::npos) << msg;
}

TEST_F(ModelTest, RegionSelectingNoNode) {
  std::string msg = error_of(header("box.mesh") + "[[fixed]]\nsphere = { center = [10, 10, 10], radius = 1 }\n");
  EXPECT_EQ(msg.rfind(at(kHeaderLines + 1), 0), 0u) << msg;
  EXPECT_NE(msg.find("[[fixed]] region selects no node"), std::string::npos) << msg;
  msg = error_of(header("box.mesh") + "\n[[spring]]\nbox = { min = [5, 0, 0], max = [6, 1, 1] }\nk_n_per_m = 1\n" +
                 "direction = [1, 0, 0]\n");
  EXPECT_EQ(msg.rfind(at(kHeaderLines + 2), 0), 0u) << msg;
  EXPECT_NE(msg.find("[[spring]] region selects no node"), std::string::npos) << msg;
}

TEST_F(ModelTest, SpringsResolveToTheirNodes) {
  const Model m = build(header("box.mesh") +
                        "[[spring]]\nbox = { min = [3.9, -1, -1], max = [4.1, 9, 9] }\nk_n_per_m = 7.5\n"
                        "direction = [0, 0, -2]\n");
  const auto tip = expected_nodes([](int i, int, int) { return i == kNx; });
  ASSERT_EQ(m.springs.size(), tip.size());
  for (std::size_t s = 0; s < tip.size(); ++s) {
    EXPECT_EQ(m.springs[s].node, tip[s]);
    EXPECT_EQ(m.springs[s].k_n_per_m, 7.5);
    EXPECT_EQ(m.springs[s].direction, Eigen::Vector3d(0, 0, -1));
  }
}

TEST_F(ModelTest, MeshUnitsGiveTheSameModel) {
  fixtures::write_medit(dir_ / "box_mm.mesh", box_mesh(kNx, kNy, kNz, 4000, 2000, 2000));
  fixtures::write_medit(dir_ / "box_dm.mesh", box_mesh(kNx, kNy, kNz, 40, 20, 20));
  const std::string tail = "[[spring]]\nnodes = [44]\nk_n_per_m = 3\ndirection = [0, 1, 0]\n";
  const Model m = build(header("box.mesh") + tail, "m.toml");
  const Model mm = build(header("box_mm.mesh", "mm") + tail, "mm.toml");
  const Model cm = build(header("box_dm.mesh", "cm", "scale = 10\n") + tail, "cm.toml");  // 40 cm x 10 = 4 m
  for (const Model* o : {&mm, &cm}) {
    ASSERT_EQ(o->mesh.num_nodes(), m.mesh.num_nodes());
    for (std::size_t i = 0; i < m.mesh.num_nodes(); ++i)
      EXPECT_LT((o->mesh.nodes[i] - m.mesh.nodes[i]).norm(), 1e-12) << i;
    EXPECT_EQ(o->fixed, m.fixed);
    EXPECT_EQ(o->candidates, m.candidates);
    EXPECT_EQ(o->stored, m.stored);
    EXPECT_EQ(o->dof_of, m.dof_of);
    ASSERT_EQ(o->springs.size(), 1u);
    EXPECT_EQ(o->springs[0].node, 44u);
    EXPECT_NEAR(o->length_scale_m, std::sqrt(24.0), 1e-12);
    EXPECT_NEAR(o->youngs_ref_pa, 3000.0, 1e-9);
    const Eigen::SparseMatrix<double> ka =
        fem::assemble_stiffness(m.mesh, m.lame, m.springs, m.dof_of, m.num_dofs, false);
    const Eigen::SparseMatrix<double> kb =
        fem::assemble_stiffness(o->mesh, o->lame, o->springs, o->dof_of, o->num_dofs, false);
    EXPECT_LT(Eigen::MatrixXd(ka - kb).norm(), 1e-9 * Eigen::MatrixXd(ka).norm());
  }
  EXPECT_NEAR(m.length_scale_m, std::sqrt(24.0), 1e-12);
}

TEST_F(ModelTest, PerTagMaterial) {
  mesh::Mesh b = box_mesh(kNx, kNy, kNz, 4, 2, 2);
  std::size_t hard = 0;
  for (std::size_t e = 0; e < b.num_tets(); ++e) {
    double cx = 0;
    for (auto v : b.tets[e]) cx += b.nodes[v].x() / 4;
    b.tet_tags[e] = cx < 2 ? 1 : 2;
    hard += cx >= 2;
  }
  ASSERT_EQ(hard, b.num_tets() / 2);
  fixtures::write_medit(dir_ / "tagged.mesh", b);
  const Model m = build(header("tagged.mesh") + "[[material.tag]]\ntag = 2\nyoungs_pa = 9000.0\npoisson = 0.45\n");
  const fem::Lame soft = fem::lame_from_young(3000, 0.3), stiff = fem::lame_from_young(9000, 0.45);
  ASSERT_EQ(m.lame.size(), b.num_tets());
  for (std::size_t e = 0; e < b.num_tets(); ++e) {
    const fem::Lame want = b.tet_tags[e] == 2 ? stiff : soft;
    EXPECT_DOUBLE_EQ(m.lame[e].lambda, want.lambda) << e;
    EXPECT_DOUBLE_EQ(m.lame[e].mu, want.mu) << e;
  }
  EXPECT_NEAR(m.youngs_ref_pa, 6000.0, 1e-9);  // half the volume at 3000 Pa, half at 9000 Pa

  // A [[fixed]] tag region selects the nodes of the tets with that tag: columns i = 0, 1, 2.
  const Model t = build(header("tagged.mesh") + "[[fixed]]\ntag = 1\n");
  EXPECT_EQ(std::count(t.fixed.begin(), t.fixed.end(), 1), 27);

  const std::string msg =
      error_of(header("tagged.mesh") + "[[material.tag]]\ntag = 3\nyoungs_pa = 9000.0\npoisson = 0.45\n");
  EXPECT_EQ(msg.rfind(at(kHeaderLines + 1), 0), 0u) << msg;
  EXPECT_NE(msg.find("material.tag 3 matches no element"), std::string::npos) << msg;
}

TEST_F(ModelTest, TagRegionsByNumberAndByName) {
  mesh::Mesh b = box_mesh(kNx, kNy, kNz, 4, 2, 2);
  // The face x = 0 as tagged file triangles, tag 5 named "wall".
  for (int k = 0; k < kNz; ++k)
    for (int j = 0; j < kNy; ++j) {
      const auto a = box_node(kNx, kNy, 0, j, k), bb = box_node(kNx, kNy, 0, j + 1, k),
                 c = box_node(kNx, kNy, 0, j + 1, k + 1), d = box_node(kNx, kNy, 0, j, k + 1);
      b.triangles.push_back({{a, c, bb}, 5});
      b.triangles.push_back({{a, d, c}, 5});
    }
  b.tag_names[5] = "wall";
  fixtures::write_gmsh22(dir_ / "named.msh", b);
  const std::string base =
      "[mesh]\nfile = \"named.msh\"\nunit = \"m\"\n[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n";
  const auto face = expected_nodes([](int i, int, int) { return i == 0; });
  for (const std::string tag : {"5", "\"wall\""}) {
    const Model m = build(base + "[[fixed]]\ntag = " + tag + "\n");
    std::vector<std::uint32_t> fixed;
    for (std::uint32_t i = 0; i < m.mesh.num_nodes(); ++i)
      if (m.fixed[i]) fixed.push_back(i);
    EXPECT_EQ(fixed, face) << tag;
  }
  const std::string msg = error_of(base + "[[fixed]]\ntag = \"floor\"\n");
  EXPECT_EQ(msg.rfind(at(7), 0), 0u) << msg;
  EXPECT_NE(msg.find("tag \"floor\" is not named in"), std::string::npos) << msg;
  EXPECT_NE(msg.find("wall = 5"), std::string::npos) << msg;
}

// A 2x2x2 uint8 NRRD whose voxel (i, j, k) holds 100 i + 40 j + 20 k, voxel steps 4000, 2000, 2000 (mm): over the
// box the grey level is the linear field 25 x + 20 y + 10 z (x in m), which trilinear interpolation reproduces.
std::string tiny_nrrd() {
  std::string s = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 4000 2000 2000\nencoding: raw\n\n";
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) s += static_cast<char>(100 * i + 40 * j + 20 * k);
  return s;
}

TEST_F(ModelTest, ImageMaterialElementLameIsTheMeanOfNodalLame) {
  fs::create_directories(dir_ / "ct");
  fixtures::write_text(dir_ / "ct/organ.nrrd", tiny_nrrd());
  const Model m = build(header("box.mesh") +
                        "[material.image]\nfile = \"ct/organ.nrrd\"\nunit = \"mm\"\n"
                        "transfer = [[0, 1000.0, 0.2], [160, 9000.0, 0.45]]\n");
  for (const auto& w : m.warnings) EXPECT_EQ(w.find("outside the image"), std::string::npos) << w;
  std::vector<fem::Lame> node_lame(m.mesh.num_nodes());
  for (std::size_t i = 0; i < m.mesh.num_nodes(); ++i) {
    const Eigen::Vector3d& p = m.mesh.nodes[i];
    const double grey = 25 * p.x() + 20 * p.y() + 10 * p.z();
    const double e = 1000 + 50 * grey, nu = 0.2 + 0.25 * grey / 160;
    EXPECT_NEAR(m.node_youngs[i], e, 1e-9 * e) << i;
    EXPECT_NEAR(m.node_poisson[i], nu, 1e-12) << i;
    node_lame[i] = fem::lame_from_young(e, nu);
  }
  bool differs_from_lame_of_mean = false;
  for (std::size_t t = 0; t < m.mesh.num_tets(); ++t) {
    double lambda = 0, mu = 0, e = 0, nu = 0;
    for (auto v : m.mesh.tets[t]) {
      lambda += node_lame[v].lambda / 4;
      mu += node_lame[v].mu / 4;
      e += m.node_youngs[v] / 4;
      nu += m.node_poisson[v] / 4;
    }
    EXPECT_NEAR(m.lame[t].lambda, lambda, 1e-9 * lambda) << t;
    EXPECT_NEAR(m.lame[t].mu, mu, 1e-9 * mu) << t;
    differs_from_lame_of_mean |= std::abs(fem::lame_from_young(e, nu).lambda - lambda) > 1e-6 * lambda;
  }
  EXPECT_TRUE(differs_from_lame_of_mean) << "the test field cannot tell mean-of-Lamé from Lamé-of-mean";
}

TEST_F(ModelTest, ReportsMeshAndSceneHashes) {
  const Model m = build(header("box.mesh"));
  EXPECT_EQ(m.mesh_sha256.size(), 64u);
  EXPECT_EQ(m.scene_sha256.size(), 64u);
  EXPECT_NE(m.mesh_sha256, m.scene_sha256);
}

}  // namespace
}  // namespace tensorhap::scene
