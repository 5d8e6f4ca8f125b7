// Non-homogeneous elasticity with a stiffness contrast of 1 ... 1e6 (per-tag materials, docs/scene.md): a bar of
// two materials in series along x, clamped at x = 0 and pulled by a uniform traction at x = L. With nu = 0 the
// exact solution is piecewise linear, which P1 tets represent exactly, so the tip displacement must equal the
// series compliance u = F (L1/E1 + L2/E2) / A up to rounding; rounding grows with the condition of K, i.e. with
// the contrast c, hence the bound 1e-12 * max(1, c) on the relative error (a double has 1e-16; the margin covers
// the factor, the solves and the sum over the loaded nodes). The bank stays finite and symmetric (Maxwell-Betti,
// C_kn = C_nk^T over every candidate pair, bound 1e-12 * max(1, c) of the largest C_nn), and it reproduces a
// direct sparse solve (Eigen's SimplicialLDLT, independent of CHOLMOD) on sampled contacts of 1 to 20 nodes within
// 1e-11 * max(1, c). Reproduce: ctest --test-dir build -R extremes_contrast_test -V (docs/extremes.md).
#include "extremes_common.h"

namespace tensorhap::extremes {
namespace {

constexpr int kNx = 10, kNy = 2, kNz = 2;
constexpr double kL = 0.1, kW = 0.02;  // bar 10 x 2 x 2 cm
constexpr double kSoft = 3000.0;       // Pa
constexpr double kForce = 0.01;        // N along +x on the x = L face

TEST(Extremes, StiffnessContrastSeriesBarAndSymmetry) {
  const fs::path dir = fixtures::temp_dir("extremes-contrast");
  mesh::Mesh m = fixtures::box_mesh(kNx, kNy, kNz, kL, kW, kW);
  for (std::size_t e = 0; e < m.num_tets(); ++e) {  // tag 1: x < L/2 (clamped half), tag 2: the free half
    double cx = 0;
    for (auto v : m.tets[e]) cx += m.nodes[v].x() / 4;
    m.tet_tags[e] = cx < kL / 2 ? 1 : 2;
  }
  struct Row {
    const char* layout;
    double c, e1, e2, rcond, u, ref, err, sym, exact;
  };
  std::vector<Row> rows;
  for (int stiff_first = 1; stiff_first >= 0; --stiff_first)
    for (double c : {1.0, 1e2, 1e4, 1e6}) {
      const double e1 = stiff_first ? kSoft * c : kSoft, e2 = stiff_first ? kSoft : kSoft * c;
      const fs::path scene = write_scene(dir, "bar", m,
                                         material(kSoft, 0.0) + "[[material.tag]]\ntag = 1\nyoungs_pa = " + num(e1) +
                                             "\npoisson = 0.0\n[[material.tag]]\ntag = 2\nyoungs_pa = " + num(e2) +
                                             "\npoisson = 0.0\n"
                                             "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1e-9, 1, 1] }\n"
                                             "[storage]\nthreshold = 0.0\n[check]\nsamples = 8\n");
      const scene::Model model = scene::build_model(scene::load_scene(scene));
      const builder::BuildResult res = build(model);
      ASSERT_EQ(nonfinite_in(res.data), 0u) << "contrast " << c;
      const builder::BankRef bank = builder::BankRef::of(res.data);

      // Consistent nodal forces of a uniform traction on the x = L face: a third of each triangle's share.
      std::map<std::uint32_t, Eigen::Vector3d> f;
      double area = 0;
      for (const auto& t : model.surface.triangles) {
        if (!(model.mesh.nodes[t[0]].x() > kL - 1e-9 && model.mesh.nodes[t[1]].x() > kL - 1e-9 &&
              model.mesh.nodes[t[2]].x() > kL - 1e-9))
          continue;
        const auto& p = model.mesh.nodes;
        const double a = 0.5 * (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]).norm();
        area += a;
        for (auto v : t) f.try_emplace(v, Eigen::Vector3d::Zero()).first->second.x() += a / 3;
      }
      ASSERT_NEAR(area, kW * kW, 1e-12);
      for (auto& [n, fn] : f) fn *= kForce / area;
      double worst = 0, ux_mean = 0;
      const double ref = kForce * (kL / 2 / e1 + kL / 2 / e2) / (kW * kW);
      for (const auto& [k_node, fk] : f) {
        const auto kc = bank.candidate_of_mesh_node(k_node);
        ASSERT_GE(kc, 0);
        Eigen::Vector3d u = Eigen::Vector3d::Zero();
        for (const auto& [j_node, fj] : f)
          u += bank.c_kn(static_cast<std::uint32_t>(bank.candidate_of_mesh_node(j_node)),
                         bank.candidates[static_cast<std::size_t>(kc)].stored_index) *
               fj;
        ASSERT_TRUE(u.allFinite());
        worst = std::max(worst, (u - Eigen::Vector3d(ref, 0, 0)).norm() / ref);
        ux_mean += u.x() / static_cast<double>(f.size());
      }
      // Exactness on the builder's own sampled contacts (1, 2, 5, 20 nodes) against the direct solve.
      const builder::DirectSolver direct(model);
      double exact = 0;
      for (const auto& s : res.samples) {
        const builder::Response got = builder::bank_response(bank, s, true);
        const builder::Response want = direct.solve(s, model.stored);
        ASSERT_EQ(nonfinite_in(got), 0u);
        const builder::ResponseError e = builder::compare(got, want);
        exact = std::max({exact, e.disp_max, e.force});
      }
      rows.push_back({stiff_first ? "stiff|soft" : "soft|stiff", c, e1, e2, res.rcond, ux_mean, ref, worst,
                      symmetry_error(bank), exact});
    }

  std::printf(
      "\nTwo materials in series: bar %g x %g x %g m (%d x %d x %d cubes, 6 tets each), nu = 0, "
      "clamped x = 0, traction %g N at x = L; E_soft = %g Pa\n",
      kL, kW, kW, kNx, kNy, kNz, kForce, kSoft);
  std::printf("%10s %8s %10s %10s %11s %13s %13s %10s %10s %10s\n", "layout", "contrast", "E1 (Pa)", "E2 (Pa)",
              "rcond(K)", "u_tip (m)", "series (m)", "rel err", "sym err", "vs direct");
  for (const auto& r : rows) {
    std::printf("%10s %8.0e %10.3g %10.3g %11.3e %13.6e %13.6e %10.2e %10.2e %10.2e\n", r.layout, r.c, r.e1, r.e2,
                r.rcond, r.u, r.ref, r.err, r.sym, r.exact);
    const double bound = std::max(1.0, r.c);
    EXPECT_LE(r.err, 1e-12 * bound) << r.layout << " contrast " << r.c << ": compliance must add in series";
    EXPECT_LE(r.sym, 1e-12 * bound) << r.layout << " contrast " << r.c << ": Maxwell-Betti";
    EXPECT_LE(r.exact, 1e-11 * bound) << r.layout << " contrast " << r.c << ": bank vs direct solve";
  }
  std::fflush(stdout);
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::extremes
