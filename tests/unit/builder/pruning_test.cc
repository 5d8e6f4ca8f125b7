// Pruning on the liver with a broad fixed region: what is dropped is exactly what the threshold says, the counts
// and byte totals agree, the self block is always kept, and the reported error is zero unpruned and grows with
// the threshold. float32 halves the block storage at a small cost.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <string>

#include "../common/test_meshes.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/scene/model.h"

namespace tensorhap::builder {
namespace {

namespace fs = std::filesystem;

const double kThresholds[] = {0.0, 1e-3, 1e-2, 1e-1};

double spectral_norm(const Eigen::Matrix3d& m) { return Eigen::JacobiSVD<Eigen::Matrix3d>(m).singularValues()[0]; }

class Pruning : public ::testing::Test {
 protected:
  static scene::Model load(const std::string& storage) {
    const fs::path p = *dir_ / "liver.toml";
    // The liver (cm) resting on its whole downward-facing surface: a push barely moves distant nodes.
    fixtures::write_text(p, "[mesh]\nfile = \"" + std::string(TENSORHAP_TEST_DATA) +
                                "/meshes/liver.msh\"\nunit = \"cm\"\n"
                                "[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n"
                                "[[fixed]]\nfacing = { direction = [0.0, 0.0, -1.0], min_cos = 0.0 }\n"
                                "[check]\nsamples = 12\nseed = 5\n"
                                "[storage]\n" +
                                storage);
    return scene::build_model(scene::load_scene(p));
  }
  static void SetUpTestSuite() {
    dir_ = new fs::path(fixtures::temp_dir("pruning"));
    for (double t : kThresholds) {
      scene::Model m = load("threshold = " + std::to_string(t) + "\n");
      BuildOptions opt;
      results_[t] = std::make_unique<BuildResult>(build_bank(m, opt));
      if (t == 0) model_ = new scene::Model(std::move(m));
    }
  }
  static void TearDownTestSuite() {
    results_.clear();
    delete model_;
    fs::remove_all(*dir_);
    delete dir_;
  }
  static const BuildResult& at(double t) { return *results_.at(t); }

  static fs::path* dir_;
  static scene::Model* model_;
  static std::map<double, std::unique_ptr<BuildResult>> results_;
};
fs::path* Pruning::dir_ = nullptr;
scene::Model* Pruning::model_ = nullptr;
std::map<double, std::unique_ptr<BuildResult>> Pruning::results_;

TEST_F(Pruning, TheFixedRegionIsBroad) {
  const auto fixed = std::count(model_->fixed.begin(), model_->fixed.end(), 1);
  EXPECT_GT(fixed, 50);
  EXPECT_GE(model_->candidates.size(), 60u);
}

TEST_F(Pruning, KeptBlocksDoNotIncreaseWithTheThreshold) {
  std::size_t prev = SIZE_MAX;
  for (double t : kThresholds) {
    const std::size_t kept = at(t).data.block_node.size();
    EXPECT_LE(kept, prev) << "threshold " << t;
    prev = kept;
  }
  EXPECT_EQ(at(0).data.block_node.size(), at(0).data.num_blocks_unpruned);
  EXPECT_LT(at(1e-1).data.block_node.size(), at(1e-2).data.block_node.size());
  EXPECT_LT(at(1e-2).data.block_node.size(), at(1e-3).data.block_node.size());
  EXPECT_LT(at(1e-3).data.block_node.size(), at(0).data.block_node.size());
}

TEST_F(Pruning, CountsAndBytesAreConsistent) {
  std::size_t free_stored = 0;
  for (auto k : model_->stored) free_stored += model_->dof_of[k] >= 0;
  for (double t : kThresholds) {
    const BuildResult& r = at(t);
    EXPECT_EQ(r.data.threshold, t);
    EXPECT_EQ(r.data.num_blocks_unpruned, r.data.candidates.size() * free_stored);
    EXPECT_EQ(r.data.blocks.size(), 9 * r.data.block_node.size());
    EXPECT_EQ(r.bytes_unpruned, r.data.num_blocks_unpruned * (9 * 8 + 4));
    EXPECT_EQ(r.bytes_pruned, r.data.block_node.size() * (9 * 8 + 4));
    std::uint64_t sum = 0, next = 0;
    for (const auto& c : r.data.candidates) {
      EXPECT_EQ(c.first_block, next);
      next += c.num_blocks;
      sum += c.num_blocks;
    }
    EXPECT_EQ(sum, r.data.block_node.size());
  }
}

TEST_F(Pruning, TheSelfBlockIsAlwaysKept) {
  for (double t : kThresholds) {
    const BuildResult& r = at(t);
    for (std::size_t c = 0; c < r.data.candidates.size(); ++c) {
      const auto& cand = r.data.candidates[c];
      const auto first = r.data.block_node.begin() + static_cast<std::ptrdiff_t>(cand.first_block);
      EXPECT_TRUE(std::binary_search(first, first + cand.num_blocks, cand.stored_index))
          << "threshold " << t << " candidate " << c;
    }
  }
}

// A block C_kn is kept when ||C_kn|| >= t ||C_nn||, or when it is the self block, or (symmetric closure) when k
// is a candidate too and its own column keeps the reciprocal block: ||C_nk|| = ||C_kn|| >= t ||C_kk||. Anything
// else is dropped. Kept blocks are the unpruned values (a restored one is the transpose of its partner).
TEST_F(Pruning, ExactlyTheBlocksBelowTheThresholdAreDropped) {
  const BankRef full = BankRef::of(at(0).data);
  const auto& cands0 = at(0).data.candidates;
  double cmax = 0;
  for (const auto& c : cands0) cmax = std::max(cmax, c.c_nn_norm);
  for (double t : {1e-3, 1e-2, 1e-1}) {
    const BuildResult& r = at(t);
    const BankRef pruned = BankRef::of(r.data);
    ASSERT_EQ(r.data.candidates.size(), cands0.size());
    std::size_t dropped = 0, kept = 0, by_closure = 0;
    for (std::uint32_t c = 0; c < r.data.candidates.size(); ++c) {
      EXPECT_NEAR(r.data.candidates[c].c_nn_norm, cands0[c].c_nn_norm, 1e-13 * cands0[c].c_nn_norm);
      const double own_limit = t * cands0[c].c_nn_norm;
      for (std::uint32_t k = 0; k < model_->stored.size(); ++k) {
        if (model_->dof_of[model_->stored[k]] < 0) continue;  // fixed: no block at all
        const Eigen::Matrix3d ref = full.c_kn(c, k), got = pruned.c_kn(c, k);
        const double norm = spectral_norm(ref);
        const std::int32_t kc = r.data.nodes[k].candidate;
        const double partner_limit = kc >= 0 ? t * cands0[static_cast<std::size_t>(kc)].c_nn_norm : HUGE_VAL;
        const bool by_own = norm >= own_limit, by_partner = norm >= partner_limit;
        if (std::abs(norm - own_limit) <= 1e-9 * own_limit || std::abs(norm - partner_limit) <= 1e-9 * partner_limit)
          continue;  // on a boundary: either answer is right
        const bool self = k == r.data.candidates[c].stored_index;
        if (got.isZero(0)) {
          ++dropped;
          EXPECT_FALSE(by_own || by_partner || self)
              << "threshold " << t << ": dropped block (" << c << ", " << k << ") of norm " << norm << " (own limit "
              << own_limit << ", partner limit " << partner_limit << ")";
        } else {
          ++kept;
          by_closure += !by_own && !self;
          EXPECT_TRUE(by_own || by_partner || self)
              << "threshold " << t << ": kept block (" << c << ", " << k << ") of norm " << norm << " < " << own_limit;
          EXPECT_LE((got - ref).cwiseAbs().maxCoeff(), 1e-12 * cmax) << "threshold " << t;
        }
      }
    }
    EXPECT_GT(dropped, 0u) << "threshold " << t;
    EXPECT_EQ(kept, r.data.block_node.size()) << "threshold " << t;
    EXPECT_EQ(by_closure, r.blocks_restored) << "threshold " << t;
    EXPECT_GT(r.blocks_restored, 0u) << "threshold " << t;  // near the stiff support the closure matters
  }
}

TEST_F(Pruning, ReportedErrorIsZeroUnprunedAndGrows) {
  EXPECT_EQ(at(0).error.samples, 12);
  EXPECT_EQ(at(0).error.disp_max, 0.0);
  EXPECT_EQ(at(0).error.disp_rms, 0.0);
  EXPECT_EQ(at(0).error.force_max, 0.0);
  EXPECT_EQ(at(0).error.force_rms, 0.0);
  for (double t : {1e-3, 1e-2, 1e-1}) {
    EXPECT_GT(at(t).error.disp_max, 0.0) << t;
    RecordProperty("disp_max_" + std::to_string(t), std::to_string(at(t).error.disp_max));
  }
  EXPECT_GT(at(1e-2).error.disp_max, at(1e-3).error.disp_max);
  EXPECT_GT(at(1e-1).error.disp_max, at(1e-2).error.disp_max);
  EXPECT_GT(at(1e-1).error.force_max, 0.0);
  // The default threshold costs well under 1 %.
  EXPECT_LT(at(1e-3).error.disp_max, 1e-2);
}

TEST_F(Pruning, Float32HalvesTheStorageAtASmallCost) {
  scene::Model m = load("threshold = 0.0\nprecision = \"float32\"\n");
  const BuildResult r = build_bank(m, BuildOptions{});
  const BuildResult& d = at(0);
  EXPECT_EQ(r.data.precision, bank::Precision::kFloat32);
  EXPECT_EQ(r.data.block_node.size(), d.data.block_node.size());
  EXPECT_EQ(r.bytes_pruned, r.data.block_node.size() * (9 * 4 + 4));
  const double ratio = double(r.bytes_pruned) / double(d.bytes_pruned);
  EXPECT_NEAR(ratio, 40.0 / 76.0, 1e-12);  // 9 floats + the node index, against 9 doubles + the index
  EXPECT_GT(r.error.disp_max, 0.0);        // rounding to float is measured
  EXPECT_LT(r.error.disp_max, 1e-5);
  EXPECT_LT(r.error.force_max, 1e-5);
  // The written file stores floats, and reads back as the rounded blocks.
  const fs::path file = *dir_ / "f32.bank";
  bank::write_bank(file, r.data);
  const bank::Bank b = bank::Bank::open(file);
  ASSERT_EQ(b.precision(), bank::Precision::kFloat32);
  ASSERT_EQ(b.blocks_f32().size(), r.data.blocks.size());
  EXPECT_TRUE(b.blocks_f64().empty());
  for (std::size_t i = 0; i < r.data.blocks.size(); ++i)
    ASSERT_EQ(b.blocks_f32()[i], static_cast<float>(r.data.blocks[i])) << i;
  EXPECT_GT(fs::file_size(file), 40 * r.data.block_node.size());
  EXPECT_LT(fs::file_size(file), 76 * r.data.block_node.size());
}

}  // namespace
}  // namespace tensorhap::builder
