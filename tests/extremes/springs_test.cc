// Springs from 1e-12 to 1e12 times the organ's own stiffness scale E*L (docs/scene.md): a 6 x 6 x 2 cm block held
// only by three springs (x, y, z) at every bottom node. As k -> infinity the bank must approach the bank of the
// same block with its bottom fixed: the top-surface compliance differs by O(1/k) (the springs add a compliance
// 1/k in series), so the measured difference is asserted to fall monotonically with k and to stay below 0.1 / k_rel
// (relative to the largest fixed C_nn; measured 8.8e-3 / k_rel), or a rounding floor of 1e-12. As k -> 0 with no other
// support the scene must be rejected before any factorization with a one-line message naming the free motions (below
// 1e-10 E*L a spring counts as no support); every accepted value gives a finite bank. Reproduce: ctest --test-dir build
// -R extremes_springs_test -V (docs/extremes.md).
#include "extremes_common.h"

namespace tensorhap::extremes {
namespace {

constexpr double kE = 3000.0, kLx = 0.06, kLz = 0.02;

std::string bottom_springs(double k) {
  std::string s;
  for (const char* d : {"[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]", "[0.0, 0.0, 1.0]"})
    s += "[[spring]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-9] }\nk_n_per_m = " + num(k) + "\ndirection = " + d +
         "\n";
  return s;
}

const std::string kRest =
    "[contact]\ntouchable = { facing = { direction = [0.0, 0.0, 1.0], min_cos = 0.5 } }\n"
    "[storage]\nthreshold = 0.0\n[check]\nsamples = 0\n";

// max over top candidate pairs |C(k) - C_fixed| / max |C_fixed|
double difference(const builder::BankRef& a, const builder::BankRef& ref) {
  double worst = 0, scale = 0;
  for (std::uint32_t c = 0; c < ref.candidates.size(); ++c) {
    scale = std::max(scale, ref.candidates[c].c_nn_norm);
    const std::uint32_t mc = ref.nodes[ref.candidates[c].stored_index].mesh_index;
    const auto ac = a.candidate_of_mesh_node(mc);
    EXPECT_GE(ac, 0);
    for (std::uint32_t e = 0; e < ref.candidates.size(); ++e) {
      const std::uint32_t me = ref.nodes[ref.candidates[e].stored_index].mesh_index;
      const auto ae = a.candidate_of_mesh_node(me);
      const Eigen::Matrix3d ca =
          a.c_kn(static_cast<std::uint32_t>(ac), a.candidates[static_cast<std::size_t>(ae)].stored_index);
      const Eigen::Matrix3d cr = ref.c_kn(c, ref.candidates[e].stored_index);
      worst = std::max(worst, (ca - cr).cwiseAbs().maxCoeff());
    }
  }
  return worst / scale;
}

TEST(Extremes, SpringsApproachAFixedNodeAndVanishingOnesAreRejected) {
  const fs::path dir = fixtures::temp_dir("extremes-springs");
  const mesh::Mesh m = fixtures::box_mesh(6, 6, 2, kLx, kLx, kLz);
  const scene::Model fixed = scene::build_model(scene::load_scene(write_scene(
      dir, "fixed", m, material(kE, 0.3) + "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-9] }\n" + kRest)));
  const builder::BuildResult fixed_res = build(fixed);
  ASSERT_EQ(nonfinite_in(fixed_res.data), 0u);
  const double el = kE * fixed.length_scale_m;  // the stiffness scale the rigid-mode check uses, N/m

  struct Row {
    double k_rel, rcond, diff, cnn;
    std::string outcome;
  };
  std::vector<Row> rows;
  for (double k_rel : {1e-12, 1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9, 1e12}) {
    const fs::path p = write_scene(dir, "springs", m, material(kE, 0.3) + bottom_springs(k_rel * el) + kRest);
    Row r{k_rel, 0, 0, 0, "built"};
    scene::Model model;
    const std::string why = error_of([&] { model = scene::build_model(scene::load_scene(p)); });
    if (!why.empty()) {
      r.outcome = why;
      rows.push_back(r);
      continue;
    }
    const builder::BuildResult res = build(model);
    ASSERT_EQ(nonfinite_in(res.data), 0u) << "k_rel " << k_rel;
    const builder::BankRef bank = builder::BankRef::of(res.data);
    r.rcond = res.rcond;
    r.diff = difference(bank, builder::BankRef::of(fixed_res.data));
    for (const auto& c : res.data.candidates) r.cnn = std::max(r.cnn, c.c_nn_norm);
    rows.push_back(r);
  }

  std::printf(
      "\nSprings-only support: block %g x %g x %g m, E = %g Pa, nu = 0.3, 3 springs (x, y, z) at each of the "
      "49 bottom nodes, k = k_rel * E * L (E * L = %.4g N/m); reference: bottom fixed (max C_nn %.4e m/N)\n",
      kLx, kLx, kLz, kE, el, fixed_res.data.candidates.empty() ? 0.0 : [&] {
        double x = 0;
        for (const auto& c : fixed_res.data.candidates) x = std::max(x, c.c_nn_norm);
        return x;
      }());
  std::printf("%8s %11s %12s %14s  %s\n", "k_rel", "rcond(K)", "max C_nn", "|C - C_fixed|", "outcome");
  for (const auto& r : rows)
    std::printf("%8.0e %11.3e %12.4e %14.3e  %s\n", r.k_rel, r.rcond, r.cnn, r.diff, r.outcome.c_str());
  std::fflush(stdout);

  ASSERT_EQ(rows.size(), 9u);
  // k -> 0: rejected with the one-line rigid-motion message, before any factorization.
  for (const auto& r : rows) {
    if (r.k_rel >= 1e-9) {
      EXPECT_EQ(r.outcome, "built") << "k_rel " << r.k_rel << " is above the 1e-10 E*L floor and must be accepted";
      continue;
    }
    EXPECT_TRUE(contains(r.outcome, "rigid motion(s) free") && contains(r.outcome, "147 springs")) << r.outcome;
    EXPECT_EQ(r.outcome.find('\n'), std::string::npos);
  }
  // k -> infinity: monotone approach to the fixed bank, O(1/k) down to rounding.
  for (std::size_t i = 2; i < rows.size(); ++i) {
    const Row& r = rows[i];
    EXPECT_TRUE(std::isfinite(r.diff) && std::isfinite(r.cnn) && r.cnn > 0) << "k_rel " << r.k_rel;
    EXPECT_LE(r.diff, std::max(0.1 / r.k_rel, 1e-12)) << "k_rel " << r.k_rel << ": should approach the fixed bank";
    if (i > 2 && rows[i - 1].diff > 1e-12) {
      EXPECT_LT(r.diff, rows[i - 1].diff) << "k_rel " << r.k_rel << ": the difference must fall with k";
    }
  }
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::extremes
