// float32 banks against float64 on the same blocks: the builder's own report (BuildResult::error: sampled contacts
// of 1, 2, 5 and 20 nodes, the written precision against the unpruned float64 blocks) on a 6 x 6 x 2 cm block,
// uniform, with a stiffness contrast of 1e2 ... 1e6 between its two halves (per-tag materials; contacts on both),
// and held by springs of 1e3 ... 1e12 E*L. Bound, from a float's unit rounding 6e-8: displacements, rendered
// force and per-node forces all within 1e-6 (16 roundings: the sums over a patch and the solve of C_SS f = d,
// whose condition on these 1- to 20-node patches amplifies little; measured below 1e-7 in every case, contrast or
// not). The written file holds only finite floats. Reproduce: ctest --test-dir build -R extremes_float32_test
// -V (docs/extremes.md).
#include "extremes_common.h"

namespace tensorhap::extremes {
namespace {

constexpr double kE = 3000.0, kLx = 0.06, kLz = 0.02;

TEST(Extremes, Float32BanksStayWithinBoundsOfFloat64) {
  const fs::path dir = fixtures::temp_dir("extremes-float32");
  mesh::Mesh m = fixtures::box_mesh(8, 8, 3, kLx, kLx, kLz);
  for (std::size_t e = 0; e < m.num_tets(); ++e) {
    double cx = 0;
    for (auto v : m.tets[e]) cx += m.nodes[v].x() / 4;
    m.tet_tags[e] = cx < kLx / 2 ? 1 : 2;
  }
  const std::string fixed = "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-9] }\n";
  const std::string rest =
      "[contact]\ntouchable = { facing = { direction = [0.0, 0.0, 1.0], min_cos = 0.5 } }\n"
      "[check]\nsamples = 16\n[storage]\nthreshold = 0.0\nprecision = \"float32\"\n";
  struct Case {
    std::string name, body;
  };
  std::vector<Case> cases = {{"uniform", material(kE, 0.3) + fixed}};
  for (double contrast : {1e2, 1e4, 1e6}) {
    char name[32];
    std::snprintf(name, sizeof name, "contrast %.0e", contrast);
    cases.push_back({name, material(kE, 0.3) + "[[material.tag]]\ntag = 1\nyoungs_pa = " + num(kE * contrast) +
                               "\npoisson = 0.3\n[[material.tag]]\ntag = 2\nyoungs_pa = " + num(kE) +
                               "\npoisson = 0.3\n" + fixed});
  }
  const double el = kE * std::sqrt(2 * kLx * kLx + kLz * kLz);  // E * L (bounding-box diagonal)
  for (double k_rel : {1e3, 1e6, 1e12}) {
    std::string s = material(kE, 0.3);
    for (const char* d : {"[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]", "[0.0, 0.0, 1.0]"})
      s += "[[spring]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-9] }\nk_n_per_m = " + num(k_rel * el) +
           "\ndirection = " + d + "\n";
    char name[32];
    std::snprintf(name, sizeof name, "springs %.0e EL", k_rel);
    cases.push_back({name, s});
  }

  std::printf(
      "\nfloat32 vs float64 blocks: block %g x %g x %g m (8 x 8 x 3 cubes), E = %g Pa, nu = 0.3; 16 sampled "
      "contacts of 1/2/5/20 nodes; errors relative (docs/extremes.md)\n",
      kLx, kLx, kLz, kE);
  std::printf("%16s %11s %11s %11s %11s %11s %11s\n", "case", "rcond(K)", "disp max", "disp rms", "force tot",
              "force node", "max |C|");
  for (const auto& c : cases) {
    const scene::Model model = scene::build_model(scene::load_scene(write_scene(dir, "f32", m, c.body + rest)));
    const builder::BuildResult res = build(model);
    ASSERT_EQ(nonfinite_in(res.data), 0u) << c.name;
    bank::write_bank(dir / "f32.bank", res.data);
    const bank::Bank b = bank::Bank::open(dir / "f32.bank");
    ASSERT_EQ(b.header().precision, static_cast<std::uint32_t>(bank::Precision::kFloat32));
    float cmax = 0;
    std::size_t bad = 0;
    for (float v : b.blocks_f32()) {
      bad += !std::isfinite(v);
      cmax = std::max(cmax, std::abs(v));
    }
    EXPECT_EQ(bad, 0u) << c.name;
    const builder::PruningError& e = res.error;
    std::printf("%16s %11.3e %11.3e %11.3e %11.3e %11.3e %11.3e\n", c.name.c_str(), res.rcond, e.disp_max, e.disp_rms,
                e.force_max, e.force_nodes_max, static_cast<double>(cmax));
    EXPECT_EQ(e.samples, 16) << c.name;
    EXPECT_TRUE(std::isfinite(e.disp_max) && std::isfinite(e.force_max) && std::isfinite(e.force_nodes_max));
    EXPECT_GT(e.disp_max, 0.0) << c.name << ": rounding to float must show (else the comparison compared nothing)";
    EXPECT_LE(e.disp_max, 1e-6) << c.name;
    EXPECT_LE(e.force_max, 1e-6) << c.name;
    EXPECT_LE(e.force_nodes_max, 1e-6) << c.name;
  }
  std::fflush(stdout);
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::extremes
