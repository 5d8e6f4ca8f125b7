// Poisson's ratio towards incompressibility, nu in {0, 0.3, 0.45, 0.49, 0.499, 0.4999}, on one fixed gmsh mesh of
// the cantilever (tests/data/beam/cantilever.geo, h = t/4): every factorization succeeds (K stays positive definite
// for nu < 0.5; nu >= 0.5 is rejected by the scene reader with a one-line message), the bank is finite, and the tip
// deflection error against Timoshenko's beam value shows P1 volumetric locking: it grows monotonically with nu
// (and stays finite), and the model warns from nu = 0.49 on. CHOLMOD's rcond estimate is reported
// (BuildResult::rcond).
// Reproduce: ctest --test-dir build -R extremes_poisson_test -V (docs/extremes.md).
#include <map>

#include "extremes_common.h"

namespace tensorhap::extremes {
namespace {

constexpr double kLength = 1.0, kWidth = 0.1, kHeight = 0.1;  // tests/data/beam/cantilever.geo
constexpr double kYoungs = 1e6, kLoad = 1.0;
constexpr double kH = kHeight / 4;

double timoshenko(double nu) {
  const double area = kWidth * kHeight, inertia = kWidth * kHeight * kHeight * kHeight / 12.0;
  const double g = kYoungs / (2.0 * (1.0 + nu)), kappa = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu);
  return kLoad * kLength * kLength * kLength / (3.0 * kYoungs * inertia) + kLoad * kLength / (kappa * g * area);
}

std::int32_t tag_named(const mesh::Mesh& m, const std::string& name) {
  for (const auto& [id, n] : m.tag_names)
    if (n == name) return id;
  return -1;
}

// Consistent nodal forces of a uniform shear P along -z on the tip face.
std::map<std::uint32_t, Eigen::Vector3d> tip_load(const mesh::Mesh& m, std::int32_t tag) {
  std::map<std::uint32_t, Eigen::Vector3d> f;
  double area = 0;
  for (const auto& t : m.triangles)
    if (t.tag == tag) area += 0.5 * (m.nodes[t.v[1]] - m.nodes[t.v[0]]).cross(m.nodes[t.v[2]] - m.nodes[t.v[0]]).norm();
  for (const auto& t : m.triangles) {
    if (t.tag != tag) continue;
    const double a = 0.5 * (m.nodes[t.v[1]] - m.nodes[t.v[0]]).cross(m.nodes[t.v[2]] - m.nodes[t.v[0]]).norm();
    for (auto v : t.v) f.try_emplace(v, Eigen::Vector3d::Zero()).first->second.z() -= a * kLoad / area / 3.0;
  }
  return f;
}

TEST(Extremes, PoissonTowardsIncompressibilityLocksButStaysFinite) {
  const fs::path gmsh = find_gmsh();
  ASSERT_FALSE(gmsh.empty()) << "gmsh is not on PATH: run scripts/setup (Debian package gmsh)";
  const fs::path dir = fixtures::temp_dir("extremes-poisson");
  const fs::path msh = dir / "beam.msh";
  const std::string err = run_gmsh(gmsh, fs::path(TENSORHAP_TEST_DATA) / "beam" / "cantilever.geo", kH, msh);
  ASSERT_TRUE(err.empty()) << err;

  struct Row {
    double nu, rcond, delta, ref, err, build_s;
    std::size_t nodes, tets;
  };
  std::vector<Row> rows;
  for (double nu : {0.0, 0.3, 0.45, 0.49, 0.499, 0.4999}) {
    const auto t0 = std::chrono::steady_clock::now();
    const fs::path scene = dir / ("nu_" + num(nu) + ".toml");
    fixtures::write_text(scene, "[mesh]\nfile = \"beam.msh\"\nunit = \"m\"\n" + material(kYoungs, nu) +
                                    "[[fixed]]\ntag = \"clamp\"\n[contact]\ntouchable = { tag = \"tip\" }\n"
                                    "[storage]\nthreshold = 0.0\n[check]\nsamples = 0\n");
    const scene::Model model = scene::build_model(scene::load_scene(scene));
    bool warned = false;  // the model says when locking matters (nu >= 0.49), and only then
    for (const auto& w : model.warnings) warned = warned || (contains(w, "lock") && contains(w, "poisson"));
    EXPECT_EQ(warned, nu >= 0.49) << "nu = " << nu;
    if (warned) std::printf("nu = %g: warning: %s\n", nu, model.warnings.back().c_str());
    builder::BuildResult res;
    const std::string why = error_of([&] { res = build(model); });
    ASSERT_TRUE(why.empty()) << "nu = " << nu << ": the factorization must succeed below 0.5: " << why;
    ASSERT_EQ(nonfinite_in(res.data), 0u) << "nu = " << nu;
    const builder::BankRef bank = builder::BankRef::of(res.data);
    const auto load = tip_load(model.mesh, tag_named(model.mesh, "tip"));
    ASSERT_EQ(load.size(), model.candidates.size());
    double sum = 0;
    for (const auto& [k_node, fk] : load) {
      const std::uint32_t k =
          bank.candidates[static_cast<std::size_t>(bank.candidate_of_mesh_node(k_node))].stored_index;
      Eigen::Vector3d u = Eigen::Vector3d::Zero();
      for (const auto& [j_node, fj] : load)
        u += bank.c_kn(static_cast<std::uint32_t>(bank.candidate_of_mesh_node(j_node)), k) * fj;
      ASSERT_TRUE(u.allFinite());
      sum += -u.z();
    }
    Row r{nu,
          res.rcond,
          sum / static_cast<double>(load.size()),
          timoshenko(nu),
          0,
          seconds_since(t0),
          model.mesh.num_nodes(),
          model.mesh.num_tets()};
    r.err = std::abs(r.delta - r.ref) / r.ref;
    rows.push_back(r);
  }

  std::printf(
      "\nPoisson sweep: cantilever %g x %g x %g m, E = %g Pa, tip shear %g N, gmsh h = %g m (%zu nodes, %zu "
      "tets), P1 tets, float64, threshold 0\n",
      kLength, kWidth, kHeight, kYoungs, kLoad, kH, rows[0].nodes, rows[0].tets);
  std::printf("%8s %12s %14s %14s %10s %8s\n", "nu", "rcond(K)", "delta (m)", "Timoshenko", "rel err", "time s");
  for (const auto& r : rows)
    std::printf("%8.4f %12.3e %14.6e %14.6e %9.2f%% %8.2f\n", r.nu, r.rcond, r.delta, r.ref, 100 * r.err, r.build_s);
  std::fflush(stdout);

  for (std::size_t i = 0; i < rows.size(); ++i) {
    EXPECT_TRUE(std::isfinite(rows[i].err) && rows[i].delta > 0) << "nu = " << rows[i].nu;
    EXPECT_GT(rows[i].rcond, 0.0) << "nu = " << rows[i].nu;
    // Locking: every step towards 0.5 makes the (too stiff) answer worse.
    if (i >= 1) {
      EXPECT_GT(rows[i].err, rows[i - 1].err) << "locking must grow with nu: nu = " << rows[i].nu;
      EXPECT_LT(rows[i].delta, rows[i - 1].delta) << "the locked beam gets stiffer: nu = " << rows[i].nu;
    }
  }
  // The condition estimate falls as lambda/mu = 2 nu / (1 - 2 nu) grows.
  EXPECT_LT(rows.back().rcond, rows[1].rcond);

  // nu >= 0.5 (lambda infinite) and below -1 are refused by the scene reader with a line naming the key.
  for (double nu : {0.5, 0.6, -1.0}) {
    const fs::path scene = dir / "bad.toml";
    fixtures::write_text(
        scene, "[mesh]\nfile = \"beam.msh\"\nunit = \"m\"\n" + material(kYoungs, nu) + "[[fixed]]\ntag = \"clamp\"\n");
    const std::string msg = error_of([&] { scene::load_scene(scene); });
    std::printf("nu = %g rejected: %s\n", nu, msg.c_str());
    EXPECT_TRUE(contains(msg, "bad.toml:6") && contains(msg, "poisson must be in (-1, 0.5)")) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line";
  }
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::extremes
