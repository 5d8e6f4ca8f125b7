// Supports: which rigid motions a set of fixed nodes and springs leaves free (and the message that says so), a
// springs-only body under a rigid translation (the reactions are exactly the spring forces), a stiff spring
// approaching a fixed node, and a spring too weak to hold anything.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <regex>
#include <string>

#include "../common/test_meshes.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/util/error.h"

namespace tensorhap::builder {
namespace {

namespace fs = std::filesystem;
using fixtures::box_node;

// A 4 cm x 2 cm x 2 cm box of 4 x 2 x 2 cells: grid point (i, j, k) at (1 cm) * (i, j, k).
constexpr int kNx = 4, kNy = 2, kNz = 2;
constexpr double kE = 3000.0;
std::uint32_t node(int i, int j, int k) { return box_node(kNx, kNy, i, j, k); }

std::string nodes_list(const std::vector<std::uint32_t>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s + "]";
}

std::string spring(const std::vector<std::uint32_t>& nodes, double k, const Eigen::Vector3d& dir) {
  char b[200];
  std::snprintf(b, sizeof b, "k_n_per_m = %.17g\ndirection = [%.17g, %.17g, %.17g]\n", k, dir.x(), dir.y(), dir.z());
  return "[[spring]]\nnodes = " + nodes_list(nodes) + "\n" + b;
}

std::vector<std::uint32_t> corners() {
  std::vector<std::uint32_t> c;
  for (int k : {0, kNz})
    for (int j : {0, kNy})
      for (int i : {0, kNx}) c.push_back(node(i, j, k));
  std::sort(c.begin(), c.end());
  return c;
}

class Supports : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fixtures::temp_dir(std::string("supports-") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fixtures::write_medit(dir_ / "box.mesh", fixtures::box_mesh(kNx, kNy, kNz, 0.04, 0.02, 0.02));
  }
  void TearDown() override { fs::remove_all(dir_); }

  scene::Model model(const std::string& supports, const std::string& storage = "", const std::string& name = "s") {
    const fs::path p = dir_ / (name + ".toml");
    fixtures::write_text(
        p, "[mesh]\nfile = \"box.mesh\"\nunit = \"m\"\n[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n" + supports +
               "[storage]\nthreshold = 0.0\n" + storage);
    return scene::build_model(scene::load_scene(p));
  }
  std::string error_of(const std::string& supports) {
    try {
      model(supports);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }

  fs::path dir_;
};

// The vectors printed after `label` ("rotation about (x, y, z)").
std::vector<Eigen::Vector3d> vectors_after(const std::string& msg, const std::string& label) {
  std::vector<Eigen::Vector3d> out;
  const std::regex re(label + " \\(([-0-9.e+]+), ([-0-9.e+]+), ([-0-9.e+]+)\\)");
  for (std::sregex_iterator it(msg.begin(), msg.end(), re), end; it != end; ++it)
    out.emplace_back(std::stod((*it)[1]), std::stod((*it)[2]), std::stod((*it)[3]));
  return out;
}

TEST_F(Supports, NothingHeldLeavesAllSixRigidMotionsFree) {
  const std::string msg = error_of("");
  EXPECT_NE(msg.find("(0 fixed nodes, 0 springs) leave 6 rigid motion(s) free, so K is singular"), std::string::npos)
      << msg;
  EXPECT_EQ(vectors_after(msg, "translation along").size(), 3u) << msg;
  EXPECT_EQ(vectors_after(msg, "rotation about").size(), 3u) << msg;
  EXPECT_EQ(msg.rfind((dir_ / "s.toml").string() + ": ", 0), 0u) << msg;
}

TEST_F(Supports, OneFixedNodeLeavesTheThreeRotationsFree) {
  const std::string msg = error_of("[[fixed]]\nnodes = [" + std::to_string(node(2, 1, 2)) + "]\n");
  EXPECT_NE(msg.find("(1 fixed nodes, 0 springs) leave 3 rigid motion(s) free"), std::string::npos) << msg;
  EXPECT_EQ(vectors_after(msg, "rotation about").size(), 3u) << msg;
  EXPECT_EQ(msg.find("translation"), std::string::npos) << msg;
}

TEST_F(Supports, TwoFixedNodesLeaveTheRotationAboutTheirAxisFree) {
  const std::string msg =
      error_of("[[fixed]]\nnodes = [" + std::to_string(node(0, 0, 0)) + ", " + std::to_string(node(kNx, 0, 0)) + "]\n");
  EXPECT_NE(msg.find("leave 1 rigid motion(s) free, so K is singular: rotation about ("), std::string::npos) << msg;
  const auto axes = vectors_after(msg, "rotation about");
  ASSERT_EQ(axes.size(), 1u) << msg;
  EXPECT_NEAR(std::abs(axes[0].x()), 1.0, 1e-3) << msg;  // the line through both nodes, along x
  EXPECT_NEAR(axes[0].y(), 0.0, 1e-3) << msg;
  EXPECT_NEAR(axes[0].z(), 0.0, 1e-3) << msg;
  EXPECT_EQ(msg.find("translation"), std::string::npos) << msg;
}

TEST_F(Supports, SpringsAllAlongZLeaveTranslationsInXAndYFree) {
  const std::string msg = error_of(spring(corners(), 50.0, Eigen::Vector3d::UnitZ()));
  // Free: t_x, t_y and the rotation about z, in some basis of that space (at least two of its vectors are
  // mostly translation, since translations span two of its three dimensions).
  EXPECT_NE(msg.find("(0 fixed nodes, 8 springs) leave 3 rigid motion(s) free"), std::string::npos) << msg;
  const auto t = vectors_after(msg, "translation along");
  const auto r = vectors_after(msg, "rotation about");
  EXPECT_GE(t.size(), 2u) << msg;
  EXPECT_EQ(t.size() + r.size(), 3u) << msg;
  for (const auto& v : t) EXPECT_NEAR(v.z(), 0.0, 1e-3) << msg;
  for (const auto& v : r) EXPECT_NEAR(std::abs(v.z()), 1.0, 1e-3) << msg;
}

TEST_F(Supports, SpringsAlongXYZAtTheCornersHoldEverything) {
  const std::string supports = spring(corners(), 50.0, Eigen::Vector3d::UnitX()) +
                               spring(corners(), 80.0, Eigen::Vector3d::UnitY()) +
                               spring(corners(), 120.0, Eigen::Vector3d::UnitZ());
  const scene::Model m = model(supports);
  EXPECT_EQ(std::count(m.fixed.begin(), m.fixed.end(), 1), 0);
  EXPECT_EQ(m.springs.size(), 24u);
  EXPECT_EQ(m.num_dofs, 3 * 45);
  const BuildResult r = build_bank(m, BuildOptions{});
  EXPECT_EQ(r.data.candidates.size(), 42u);
}

// A springs-only body moved rigidly: the elastic forces of a rigid translation vanish, so the force each surface
// node must be pushed with is what its springs resist. A spring of axis n at a node displaced by t pulls the node
// with -k (t.n) n; the imposed-displacement force f = K u that holds it there is the opposite, +k (t.n) n (the
// bank's force_n is what the tool pushes the node with). Nodes without springs need no force.
TEST_F(Supports, RigidTranslationOfASpringsOnlyBodyIsResistedOnlyBySprings) {
  const Eigen::Vector3d oblique = Eigen::Vector3d(1, 1, 0).normalized();
  const std::uint32_t side = node(2, 0, 1);  // middle of the face y = 0
  const std::string supports = spring(corners(), 50.0, Eigen::Vector3d::UnitX()) +
                               spring(corners(), 80.0, Eigen::Vector3d::UnitY()) +
                               spring(corners(), 120.0, Eigen::Vector3d::UnitZ()) + spring({side}, 40.0, oblique);
  const scene::Model m = model(supports, "nodes = \"all\"\n");
  ASSERT_EQ(m.stored.size(), 45u);  // the 3 interior nodes too
  const BuildResult r = build_bank(m, BuildOptions{});
  const BankRef ref = BankRef::of(r.data);

  const Eigen::Vector3d t(1e-3, -2e-3, 0.5e-3);
  ContactSet s;
  for (auto c : m.candidates) {
    s.nodes.push_back(c);
    s.disp_m.push_back(t);
  }
  ASSERT_EQ(s.nodes.size(), 42u);  // every surface node
  const Response got = bank_response(ref, s, true);

  std::vector<Eigen::Vector3d> want(m.mesh.num_nodes(), Eigen::Vector3d::Zero());
  for (const auto& sp : m.springs) want[sp.node] += sp.k_n_per_m * t.dot(sp.direction) * sp.direction;
  double fmax = 0;
  for (const auto& w : want) fmax = std::max(fmax, w.norm());
  ASSERT_NEAR(fmax, Eigen::Vector3d(50 * 1e-3, 80 * 2e-3, 120 * 0.5e-3).norm(), 1e-15);
  for (std::size_t i = 0; i < s.nodes.size(); ++i)
    EXPECT_LE((got.force_n[i] - want[s.nodes[i]]).norm(), 1e-9 * fmax)
        << "node " << s.nodes[i] << ": got " << got.force_n[i].transpose() << ", want " << want[s.nodes[i]].transpose();
  // The oblique spring's node feels only its own spring: 40 (t.n) n with t.n = -1e-3 / sqrt(2), i.e. (-0.02, -0.02, 0).
  const auto side_at = static_cast<std::size_t>(std::find(s.nodes.begin(), s.nodes.end(), side) - s.nodes.begin());
  EXPECT_LE((got.force_n[side_at] - Eigen::Vector3d(-0.02, -0.02, 0)).norm(), 1e-9 * fmax);
  // Every stored node, the interior ones included, moves by t.
  for (std::size_t k = 0; k < got.disp_m.size(); ++k)
    EXPECT_LE((got.disp_m[k] - t).norm(), 1e-9 * t.norm()) << "stored node " << k;
  // And the total is the sum of all spring forces (equilibrium of the whole body).
  Eigen::Vector3d total = Eigen::Vector3d::Zero();
  for (const auto& f : got.force_n) total += f;
  const Eigen::Vector3d expected_total =
      8 * Eigen::Vector3d(50 * t.x(), 80 * t.y(), 120 * t.z()) + 40 * t.dot(oblique) * oblique;
  EXPECT_LE((total - expected_total).norm(), 1e-9 * expected_total.norm());
}

TEST_F(Supports, AVeryStiffSpringApproachesAFixedNode) {
  const std::string clamp = "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1e-6, 1, 1] }\n";
  const std::uint32_t p = node(kNx, kNy, kNz), q = node(kNx - 1, kNy, kNz);  // tip corner and its neighbour
  const scene::Model fixed = model(clamp + "[[fixed]]\nnodes = [" + std::to_string(p) + "]\n", "", "fixed");
  const double k = 1e12 * kE * fixed.length_scale_m;
  const scene::Model sprung =
      model(clamp + spring({p}, k, Eigen::Vector3d::UnitX()) + spring({p}, k, Eigen::Vector3d::UnitY()) +
                spring({p}, k, Eigen::Vector3d::UnitZ()),
            "", "sprung");
  ASSERT_EQ(fixed.stored, sprung.stored);
  const BuildResult a = build_bank(fixed, BuildOptions{}), b = build_bank(sprung, BuildOptions{});
  const BankRef ra = BankRef::of(a.data), rb = BankRef::of(b.data);
  const std::int64_t ca = ra.candidate_of_mesh_node(q), cb = rb.candidate_of_mesh_node(q);
  ASSERT_GE(ca, 0);
  ASSERT_GE(cb, 0);
  EXPECT_LT(ra.candidate_of_mesh_node(p), 0);  // fixed: not a candidate
  EXPECT_GE(rb.candidate_of_mesh_node(p), 0);  // on a spring: still a candidate
  const double norm = a.data.candidates[static_cast<std::size_t>(ca)].c_nn_norm;
  double worst = 0;
  for (std::uint32_t s = 0; s < fixed.stored.size(); ++s) {
    const Eigen::Matrix3d ma = ra.c_kn(static_cast<std::uint32_t>(ca), s);
    const Eigen::Matrix3d mb = rb.c_kn(static_cast<std::uint32_t>(cb), s);
    worst = std::max(worst, (ma - mb).norm());
  }
  EXPECT_LT(worst, 1e-6 * norm);
  // The compliance of q really changed from the free-tip case: the comparison means something.
  const scene::Model free_tip = model(clamp, "", "free");
  const BuildResult c = build_bank(free_tip, BuildOptions{});
  const BankRef rc = BankRef::of(c.data);
  const auto cc = static_cast<std::uint32_t>(rc.candidate_of_mesh_node(q));
  EXPECT_GT((rc.c_kn(cc, c.data.candidates[cc].stored_index) -
             ra.c_kn(static_cast<std::uint32_t>(ca), a.data.candidates[static_cast<std::size_t>(ca)].stored_index))
                .norm(),
            0.1 * norm);
}

TEST_F(Supports, AVanishinglyWeakSpringIsRejectedAsFree) {
  const std::string supports = spring(corners(), 1e-20, Eigen::Vector3d::UnitX()) +
                               spring(corners(), 1e-20, Eigen::Vector3d::UnitY()) +
                               spring(corners(), 1e-20, Eigen::Vector3d::UnitZ());
  const std::string msg = error_of(supports);
  EXPECT_NE(msg.find("(0 fixed nodes, 24 springs) leave 6 rigid motion(s) free"), std::string::npos) << msg;
}

}  // namespace
}  // namespace tensorhap::builder
