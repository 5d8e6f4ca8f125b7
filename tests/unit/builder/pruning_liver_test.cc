// Pruning on a >= 4000-node liver (config/scenes/liver_fine.toml): memory vs threshold, and the scene's default
// threshold and precision must keep the error within the bounds users were promised:
// RMS displacement <= 1% and rendered force <= 0.5%, with >= 80% less memory than the unpruned float64 bank.
#include <gtest/gtest.h>

#include <cstdio>

#include "tensorhap/builder/builder.h"
#include "tensorhap/scene/model.h"

using namespace tensorhap;

TEST(PruningLiverFine, MemoryVsThresholdAndTheDefaultMeetsTheBounds) {
  scene::Scene sc = scene::load_scene(std::string(TENSORHAP_SOURCE_DIR) + "/config/scenes/liver_fine.toml");
  const double default_threshold = sc.threshold;
  const bank::Precision default_precision = sc.precision;
  ASSERT_GT(default_threshold, 0.0);
  sc.threshold = 0;
  sc.precision = bank::Precision::kFloat64;
  sc.check_samples = 48;
  const scene::Model model = scene::build_model(sc);
  ASSERT_GE(model.mesh.num_nodes(), 4000u);
  ASSERT_GE(model.mesh.num_tets(), 20000u);
  const builder::BuildResult full = builder::build_bank(model, {});
  const builder::BankRef ref = builder::BankRef::of(full.data);
  const double unpruned64 = double(full.data.num_blocks_unpruned) * (9 * 8 + 4);

  std::printf("threshold  blocks     saved(f64)  disp_rms  disp_max  force\n");
  std::size_t last_blocks = full.data.block_node.size() + 1;
  double last_rms = -1;
  for (double t : {0.0, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1}) {
    const bank::BankData p = builder::prune_bank(full.data, t);
    const builder::PruningError e = builder::pruning_error(ref, builder::BankRef::of(p), full.samples);
    const double saved = 1.0 - double(p.block_node.size()) * (9 * 8 + 4) / unpruned64;
    std::printf("%-9g  %-9zu  %6.1f%%     %6.3f%%   %6.3f%%   %6.3f%%\n", t, p.block_node.size(), 100 * saved,
                100 * e.disp_rms, 100 * e.disp_max, 100 * e.force_max);
    EXPECT_LE(p.block_node.size(), last_blocks) << "memory must not grow with the threshold";
    EXPECT_GE(e.disp_rms, last_rms - 1e-12) << "error must not shrink as more is dropped";
    if (t == 0) {
      EXPECT_EQ(e.disp_max, 0.0);
    }
    last_blocks = p.block_node.size();
    last_rms = e.disp_rms;
  }

  // The scene's own choice, as the loop will see it (pruned and rounded to the stored precision).
  const bank::BankData p = builder::prune_bank(full.data, default_threshold);
  builder::BankRef b = builder::BankRef::of(p);
  std::vector<float> f32;
  std::size_t scalar = 8;
  if (default_precision == bank::Precision::kFloat32) {
    f32.assign(p.blocks.begin(), p.blocks.end());
    b.blocks_f64 = {};
    b.blocks_f32 = f32;
    scalar = 4;
  }
  const builder::PruningError e = builder::pruning_error(ref, b, full.samples);
  const double saved = 1.0 - double(p.block_node.size()) * double(9 * scalar + 4) / unpruned64;
  const double saved_by_pruning = 1.0 - double(p.block_node.size()) / double(full.data.num_blocks_unpruned);
  std::printf(
      "default: threshold %g, %s: %.1f%% less memory than unpruned float64 (%.1f%% from pruning alone); "
      "RMS displacement %.3f%%, max %.3f%%, rendered force %.3f%% (per-node %.3f%%) over %d contacts\n",
      default_threshold, scalar == 4 ? "float32" : "float64", 100 * saved, 100 * saved_by_pruning, 100 * e.disp_rms,
      100 * e.disp_max, 100 * e.force_max, 100 * e.force_nodes_max, e.samples);
  EXPECT_GE(saved, 0.80);
  EXPECT_LE(e.disp_rms, 0.01);
  EXPECT_LE(e.force_max, 0.005);
  EXPECT_GE(saved_by_pruning, 0.60);
}
