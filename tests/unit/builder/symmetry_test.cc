// Properties of the compliance blocks of an unpruned bank: Maxwell-Betti reciprocity C_kn = C_nk^T, F_n = C_nn^-1,
// and the transfer tensor T_kn = C_kn F_n (displacement of k per unit imposed displacement at n) against a direct
// solve.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "../common/test_meshes.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/scene/model.h"

namespace tensorhap::builder {
namespace {

namespace fs = std::filesystem;

Eigen::Matrix3d mat9(const double v[9]) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = v[i];
  return m;
}

class Symmetry : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fixtures::temp_dir("symmetry"));
    // A jittered 5 x 3 x 2 block clamped on x = 0, one soft spring on the far top edge so springs are in K too.
    fixtures::write_medit(*dir_ / "block.mesh", fixtures::box_mesh(5, 3, 2, 0.05, 0.03, 0.02, 0.25, 9));
    fixtures::write_text(*dir_ / "block.toml",
                         "[mesh]\nfile = \"block.mesh\"\nunit = \"m\"\n"
                         "[material]\nyoungs_pa = 5000.0\npoisson = 0.42\n"
                         "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1e-6, 1, 1] }\n"
                         "[[spring]]\nbox = { min = [0.049, -1, 0.019], max = [1, 1, 1] }\nk_n_per_m = 30.0\n"
                         "direction = [1.0, 2.0, 2.0]\n"
                         "[storage]\nthreshold = 0.0\n");
    model_ = new scene::Model(scene::build_model(scene::load_scene(*dir_ / "block.toml")));
    result_ = new BuildResult(build_bank(*model_, BuildOptions{}));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete model_;
    fs::remove_all(*dir_);
    delete dir_;
  }
  static fs::path* dir_;
  static scene::Model* model_;
  static BuildResult* result_;
};
fs::path* Symmetry::dir_ = nullptr;
scene::Model* Symmetry::model_ = nullptr;
BuildResult* Symmetry::result_ = nullptr;

TEST_F(Symmetry, MaxwellBettiForEveryPairOfCandidates) {
  const BankRef ref = BankRef::of(result_->data);
  const auto& cands = result_->data.candidates;
  ASSERT_GT(cands.size(), 50u);
  ASSERT_FALSE(model_->springs.empty());
  double cmax = 0;
  for (const auto& c : cands) cmax = std::max(cmax, c.c_nn_norm);
  ASSERT_GT(cmax, 0.0);
  double worst = 0, smallest_pair = 1e300;
  for (std::uint32_t a = 0; a < cands.size(); ++a)
    for (std::uint32_t b = a; b < cands.size(); ++b) {
      const Eigen::Matrix3d c_ab = ref.c_kn(b, cands[a].stored_index);  // motion of a under a force at b
      const Eigen::Matrix3d c_ba = ref.c_kn(a, cands[b].stored_index);
      worst = std::max(worst, (c_ab - c_ba.transpose()).cwiseAbs().maxCoeff());
      smallest_pair = std::min(smallest_pair, c_ab.norm());
    }
  EXPECT_LE(worst, 1e-12 * cmax);
  EXPECT_GT(smallest_pair, 0.0);  // threshold 0: every pair is stored, none is a zero block
  RecordProperty("worst_relative_asymmetry", std::to_string(worst / cmax));
}

TEST_F(Symmetry, SelfBlockIsSymmetricPositiveDefiniteAndFIsItsInverse) {
  const BankRef ref = BankRef::of(result_->data);
  for (std::uint32_t c = 0; c < result_->data.candidates.size(); ++c) {
    const auto& cand = result_->data.candidates[c];
    const Eigen::Matrix3d cnn = mat9(cand.c_nn), f = mat9(cand.f_n);
    EXPECT_EQ(cnn, cnn.transpose()) << c;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cnn);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0.0) << c;
    EXPECT_NEAR(cand.c_nn_norm, es.eigenvalues().maxCoeff(), 1e-12 * cand.c_nn_norm) << c;
    const double cond = es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff();
    EXPECT_LE((f * cnn - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14 * cond) << c;
    EXPECT_LE((cnn * f - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14 * cond) << c;
    // The self block in the block list agrees with the one in the candidate record.
    EXPECT_LE((ref.c_kn(c, cand.stored_index) - cnn).cwiseAbs().maxCoeff(), 1e-12 * cand.c_nn_norm) << c;
  }
}

TEST_F(Symmetry, TransferTensorMatchesADirectSolveOfAUnitImposedDisplacement) {
  const BankRef ref = BankRef::of(result_->data);
  const DirectSolver direct(*model_);
  const auto& cands = result_->data.candidates;
  for (std::uint32_t c = 0; c < cands.size(); c += 7) {
    const std::uint32_t n = model_->candidates[c];
    ASSERT_EQ(result_->data.nodes[cands[c].stored_index].mesh_index, n);
    const Eigen::Matrix3d f = mat9(cands[c].f_n);
    for (int axis = 0; axis < 3; ++axis) {
      ContactSet s{{n}, {Eigen::Vector3d::Unit(axis)}};
      const Response want = direct.solve(s, model_->stored);
      double umax = 0, emax = 0;
      for (std::uint32_t k = 0; k < model_->stored.size(); ++k) {
        const Eigen::Matrix3d t_kn = ref.c_kn(c, k) * f;
        const Eigen::Vector3d got = t_kn.col(axis);
        emax = std::max(emax, (got - want.disp_m[k]).norm());
        umax = std::max(umax, want.disp_m[k].norm());
      }
      EXPECT_GE(umax, 1.0 - 1e-12);  // at least the imposed unit motion (a lever can move other nodes more)
      EXPECT_LE(emax, 1e-10 * umax) << "candidate " << c << " axis " << axis;
      // The force that imposes it is F_n e_axis.
      EXPECT_LE((want.force_n[0] - f.col(axis)).norm(), 1e-9 * f.col(axis).norm()) << c;
    }
  }
}

}  // namespace
}  // namespace tensorhap::builder
