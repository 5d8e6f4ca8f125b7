// An unpruned float64 bank is exact: the run-time multi-contact formula (solve C_SS f = d, u = C f) on its blocks
// reproduces a direct sparse solve of the full FEM system, for contact sets of 1 to 20 nodes, on a box cantilever
// and on the liver. Threads and batch sizes do not change the blocks; the written file gives the same answers.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "../common/test_meshes.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/scene/model.h"

namespace tensorhap::builder {
namespace {

namespace fs = std::filesystem;
using fixtures::box_node;

constexpr int kNx = 8, kNy = 2, kNz = 2;
constexpr double kTol = 1e-9;

class Exactness : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fixtures::temp_dir("exactness"));
    // An 8 cm x 2 cm x 2 cm cantilever, interior nodes jittered, clamped at x = 0.
    fixtures::write_medit(*dir_ / "beam.mesh", fixtures::box_mesh(kNx, kNy, kNz, 0.08, 0.02, 0.02, 0.2, 3));
    fixtures::write_text(*dir_ / "beam.toml",
                         "[mesh]\nfile = \"beam.mesh\"\nunit = \"m\"\n"
                         "[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n"
                         "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1e-6, 1, 1] }\n"
                         "[storage]\nnodes = \"all\"\nthreshold = 0.0\nprecision = \"float64\"\n");
    beam_ = new scene::Model(scene::build_model(scene::load_scene(*dir_ / "beam.toml")));
    BuildOptions opt;
    opt.threads = 2;
    beam_bank_ = new BuildResult(build_bank(*beam_, opt));
  }
  static void TearDownTestSuite() {
    delete beam_bank_;
    delete beam_;
    fs::remove_all(*dir_);
    delete dir_;
  }

  static fs::path* dir_;
  static scene::Model* beam_;
  static BuildResult* beam_bank_;
};
fs::path* Exactness::dir_ = nullptr;
scene::Model* Exactness::beam_ = nullptr;
BuildResult* Exactness::beam_bank_ = nullptr;

// Bank vs direct solve for every set; returns the worst errors seen.
ResponseError check_sets(const scene::Model& model, const BankRef& ref, const std::vector<ContactSet>& sets) {
  const DirectSolver direct(model);
  ResponseError worst;
  for (const auto& s : sets) {
    const Response got = bank_response(ref, s, true);
    const Response want = direct.solve(s, model.stored);
    EXPECT_EQ(got.force_n.size(), s.nodes.size());
    EXPECT_EQ(got.disp_m.size(), model.stored.size());
    const ResponseError e = compare(got, want);
    EXPECT_LE(e.disp_max, kTol) << s.nodes.size() << " contacts at node " << s.nodes.front();
    EXPECT_LE(e.force, kTol) << s.nodes.size() << " contacts at node " << s.nodes.front();
    // The imposed displacements come back exactly at the contact nodes.
    for (std::size_t i = 0; i < s.nodes.size(); ++i) {
      const auto k = static_cast<std::size_t>(std::lower_bound(model.stored.begin(), model.stored.end(), s.nodes[i]) -
                                              model.stored.begin());
      EXPECT_LT((got.disp_m[k] - s.disp_m[i]).norm(), kTol * s.disp_m[i].norm());
    }
    // A non-trivial answer: the forces are not zero.
    double fmax = 0;
    for (const auto& f : want.force_n) fmax = std::max(fmax, f.norm());
    EXPECT_GT(fmax, 0.0);
    worst.disp_max = std::max(worst.disp_max, e.disp_max);
    worst.force = std::max(worst.force, e.force);
  }
  return worst;
}

TEST_F(Exactness, BeamSampledContactsOf1_2_5_20Nodes) {
  const BuildResult& r = *beam_bank_;
  EXPECT_EQ(r.data.block_node.size(), r.data.num_blocks_unpruned);  // threshold 0 keeps everything non-zero
  const auto sets = sample_contacts(*beam_, 8, 11, {1, 2, 5, 20});
  ASSERT_EQ(sets.size(), 8u);
  for (std::size_t i = 0; i < sets.size(); ++i)
    EXPECT_EQ(sets[i].nodes.size(), (std::vector<std::size_t>{1, 2, 5, 20})[i % 4]);
  const ResponseError worst = check_sets(*beam_, BankRef::of(r.data), sets);
  RecordProperty("worst_disp", std::to_string(worst.disp_max));
  RecordProperty("worst_force", std::to_string(worst.force));
  // The builder's own report agrees: threshold 0 and float64 cost nothing.
  EXPECT_EQ(r.error.disp_max, 0.0);
  EXPECT_EQ(r.error.force_max, 0.0);
}

TEST_F(Exactness, BeamHandPickedAdjacentNodes) {
  const auto n = [](int i, int j, int k) { return box_node(kNx, kNy, i, j, k); };
  std::vector<ContactSet> sets;
  // Two neighbours on the top face pushed in opposite directions (a pinch: large, nearly cancelling forces).
  sets.push_back({{n(4, 1, 2), n(5, 1, 2)}, {Eigen::Vector3d(1e-3, 0, -1e-3), Eigen::Vector3d(-1e-3, 0, -1e-3)}});
  // The whole tip face (9 nodes), all down: bending the cantilever.
  ContactSet tip;
  for (int k = 0; k <= kNz; ++k)
    for (int j = 0; j <= kNy; ++j) {
      tip.nodes.push_back(n(kNx, j, k));
      tip.disp_m.push_back(Eigen::Vector3d(0, 0, -2e-3));
    }
  std::sort(tip.nodes.begin(), tip.nodes.end());
  sets.push_back(tip);
  // A 3x3 patch of the top face near the clamp, each node a different direction.
  ContactSet patch;
  for (int j = 0; j <= 2; ++j)
    for (int i = 1; i <= 3; ++i) {
      patch.nodes.push_back(n(i, j, kNz));
      patch.disp_m.push_back(Eigen::Vector3d(0.1 * i, -0.2 * j, -1.0) * 1e-3);
    }
  sets.push_back(patch);
  // A single corner node of the tip.
  sets.push_back({{n(kNx, kNy, kNz)}, {Eigen::Vector3d(0, 5e-4, 0)}});
  check_sets(*beam_, BankRef::of(beam_bank_->data), sets);
}

TEST_F(Exactness, ThreadsAndBatchSizesDoNotChangeTheBlocks) {
  BuildOptions one;
  one.threads = 1;
  const BuildResult a = build_bank(*beam_, one);
  BuildOptions two;
  two.threads = 2;
  const BuildResult b = build_bank(*beam_, two);
  ASSERT_EQ(a.data.block_node, b.data.block_node);
  ASSERT_EQ(a.data.blocks.size(), b.data.blocks.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.data.blocks.size(); ++i) differ += a.data.blocks[i] != b.data.blocks[i];
  EXPECT_EQ(differ, 0u) << "1 thread and 2 threads give different blocks";

  BuildOptions single = one, batched = one;
  single.candidates_per_solve = 1;
  batched.candidates_per_solve = 64;
  const BuildResult s = build_bank(*beam_, single);
  const BuildResult m = build_bank(*beam_, batched);
  ASSERT_EQ(s.data.block_node, m.data.block_node);
  ASSERT_EQ(s.data.candidates.size(), m.data.candidates.size());
  double cmax = 0;
  for (const auto& c : m.data.candidates) cmax = std::max(cmax, c.c_nn_norm);
  double worst = 0;
  for (std::size_t i = 0; i < s.data.blocks.size(); ++i)
    worst = std::max(worst, std::abs(s.data.blocks[i] - m.data.blocks[i]));
  EXPECT_LE(worst, 1e-13 * cmax);
}

TEST_F(Exactness, WrittenFileGivesTheSameResponsesAsMemory) {
  BuildResult r = *beam_bank_;
  r.data.provenance = provenance_json(*beam_, r);
  const fs::path file = *dir_ / "beam.bank";
  bank::write_bank(file, r.data);
  const bank::Bank b = bank::Bank::open(file);
  EXPECT_EQ(b.header().num_candidates, r.data.candidates.size());
  EXPECT_EQ(b.header().num_blocks, r.data.block_node.size());
  EXPECT_EQ(b.precision(), bank::Precision::kFloat64);
  const BankRef mem = BankRef::of(r.data), mapped = BankRef::of(b);
  for (const auto& s : sample_contacts(*beam_, 8, 5)) {
    const Response x = bank_response(mem, s, true), y = bank_response(mapped, s, true);
    ASSERT_EQ(x.force_n.size(), y.force_n.size());
    for (std::size_t i = 0; i < x.force_n.size(); ++i) EXPECT_EQ(x.force_n[i], y.force_n[i]);
    ASSERT_EQ(x.disp_m.size(), y.disp_m.size());
    for (std::size_t k = 0; k < x.disp_m.size(); ++k) EXPECT_EQ(x.disp_m[k], y.disp_m[k]);
  }
}

// The supports of config/scenes/liver.toml on tests/data/meshes/liver.msh, unpruned.
scene::Model liver_model(const fs::path& dir) {
  const std::string mesh = std::string(TENSORHAP_TEST_DATA) + "/meshes/liver.msh";
  fixtures::write_text(dir / "liver.toml",
                       "[mesh]\nfile = \"" + mesh +
                           "\"\nunit = \"cm\"\n"
                           "[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n"
                           "[[fixed]]\nnodes = [3, 39, 64]\n"
                           "[[spring]]\nsphere = { center = [-0.020, 0.045, 0.022], radius = 0.006 }\n"
                           "k_n_per_m = 20.0\ndirection = [0.0, 0.0, 1.0]\n"
                           "[storage]\nthreshold = 0.0\n");
  return scene::build_model(scene::load_scene(dir / "liver.toml"));
}

TEST(ExactnessLiver, SampledContactsOnTheLiverWithItsSupports) {
  const fs::path dir = fixtures::temp_dir("exactness-liver");
  const scene::Model model = liver_model(dir);
  ASSERT_EQ(model.mesh.num_nodes(), 181u);
  ASSERT_EQ(std::count(model.fixed.begin(), model.fixed.end(), 1), 3);
  ASSERT_GE(model.springs.size(), 1u);
  const BuildResult r = build_bank(model, BuildOptions{});
  const ResponseError worst = check_sets(model, BankRef::of(r.data), sample_contacts(model, 12, 3, {1, 2, 5, 20}));
  RecordProperty("worst_disp", std::to_string(worst.disp_max));
  fs::remove_all(dir);
}

// The liver's supernodes are large enough for OpenBLAS to thread inside the factorization: the blocks must still
// not depend on the thread count, nor on what an earlier build in the same process left behind.
TEST(ExactnessLiver, BlocksDoNotDependOnThreadsOrOnEarlierBuilds) {
  const fs::path dir = fixtures::temp_dir("exactness-liver-threads");
  const scene::Model model = liver_model(dir);
  BuildOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const BuildResult a = build_bank(model, two);
  const BuildResult b = build_bank(model, one);
  const BuildResult c = build_bank(model, two);
  ASSERT_EQ(a.data.block_node, b.data.block_node);
  ASSERT_EQ(a.data.block_node, c.data.block_node);
  std::size_t differ_ab = 0, differ_ac = 0;
  for (std::size_t i = 0; i < a.data.blocks.size(); ++i) {
    differ_ab += a.data.blocks[i] != b.data.blocks[i];
    differ_ac += a.data.blocks[i] != c.data.blocks[i];
  }
  EXPECT_EQ(differ_ab, 0u) << "of " << a.data.blocks.size() << " values, 2 threads vs 1 thread";
  EXPECT_EQ(differ_ac, 0u) << "of " << a.data.blocks.size() << " values, the same 2-thread build repeated";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::builder
