// Mesh size from 100 to more than 20 000 nodes: structured boxes (6 tets per cube, interior nodes jittered by 20 %
// of a cell so the tets are not all alike), bottom clamped, a few touchable nodes at the top centre (the scene's
// touchable region decides how many columns are solved, so the 22 000-node case costs one factorization and a
// few dozen solves), every node stored. Every build succeeds, the bank is finite and symmetric, and:
//  - every stored column x = C e_n (all nodes) solves K x = e_n with a normwise backward error
//    |K x - e| / (|K| |x|) below 1e-14 (infinity norms; K assembled again here, one sparse product per column:
//    independent of CHOLMOD, and cheap at any size);
//  - on the builder's sampled contacts (1, 2, 5 and up to 20 nodes) it reproduces a direct sparse solve (Eigen's
//    SimplicialLDLT on the Dirichlet-eliminated system, independent of CHOLMOD) within 1e-9, the bound of
//    tests/unit/builder/exactness_test.cc: every sample up to 1 089 nodes, one sample at 5 625 nodes; above, the
//    simplicial factorization alone takes minutes (one per sample), so only the backward error is checked.
// Reproduce: ctest --test-dir build -R extremes_mesh_size_test -V (docs/extremes.md).
#include "extremes_common.h"
#include "tensorhap/fem/elasticity.h"

namespace tensorhap::extremes {
namespace {

TEST(Extremes, MeshesFromHundredToTwentyThousandNodesBuildExactly) {
  const fs::path dir = fixtures::temp_dir("extremes-mesh-size");
  struct Size {
    int nx, ny, nz;
  };
  struct Row {
    std::size_t nodes, tets, dofs, cands, stored;
    std::uint64_t factor_nnz;
    double rcond, model_s, build_s, direct_s, exact, sym, backward;
    std::size_t direct_sets;
  };
  std::vector<Row> rows;
  for (const Size sz : {Size{4, 4, 3}, Size{10, 10, 8}, Size{24, 24, 8}, Size{60, 60, 5}}) {
    const double h = 0.1 / sz.nx;  // cubes of h, the box 10 cm wide
    const mesh::Mesh m = fixtures::box_mesh(sz.nx, sz.ny, sz.nz, sz.nx * h, sz.ny * h, sz.nz * h, 0.2, 5);
    const std::string touch = "[contact]\ntouchable = { sphere = { center = [" + num(sz.nx * h / 2) + ", " +
                              num(sz.ny * h / 2) + ", " + num(sz.nz * h) + "], radius = " + num(1.5 * h) + " } }\n";
    auto t0 = std::chrono::steady_clock::now();
    const scene::Model model = scene::build_model(scene::load_scene(
        write_scene(dir, "box", m,
                    material(3000.0, 0.45) + "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-9] }\n" + touch +
                        "[storage]\nnodes = \"all\"\nthreshold = 0.0\n[check]\nsamples = 8\n")));
    Row r{};
    r.model_s = seconds_since(t0);
    t0 = std::chrono::steady_clock::now();
    const builder::BuildResult res = build(model);
    r.build_s = seconds_since(t0);
    ASSERT_EQ(nonfinite_in(res.data), 0u) << m.num_nodes() << " nodes";
    const builder::BankRef bank = builder::BankRef::of(res.data);
    // Backward error of every stored column.
    const Eigen::SparseMatrix<double> k =
        fem::assemble_stiffness(model.mesh, model.lame, model.springs, model.dof_of, model.num_dofs, false);
    double k_norm = 0;  // infinity norm: largest absolute row sum (K is symmetric, so columns do)
    for (int c = 0; c < k.outerSize(); ++c) {
      double sum = 0;
      for (Eigen::SparseMatrix<double>::InnerIterator it(k, c); it; ++it) sum += std::abs(it.value());
      k_norm = std::max(k_norm, sum);
    }
    for (std::uint32_t c = 0; c < bank.candidates.size(); ++c) {
      const std::uint32_t n = bank.nodes[bank.candidates[c].stored_index].mesh_index;
      for (int a = 0; a < 3; ++a) {
        Eigen::VectorXd x = Eigen::VectorXd::Zero(model.num_dofs), e = Eigen::VectorXd::Zero(model.num_dofs);
        e[model.dof_of[n] + a] = 1;
        for (std::uint32_t kk = 0; kk < bank.nodes.size(); ++kk) {
          const std::int32_t dof = model.dof_of[bank.nodes[kk].mesh_index];
          if (dof < 0) continue;
          x.segment<3>(dof) = bank.c_kn(c, kk).col(a);
        }
        r.backward =
            std::max(r.backward, (k * x - e).lpNorm<Eigen::Infinity>() / (k_norm * x.lpNorm<Eigen::Infinity>()));
      }
    }
    t0 = std::chrono::steady_clock::now();
    const std::size_t sets = model.mesh.num_nodes() <= 2000   ? res.samples.size()
                             : model.mesh.num_nodes() <= 6000 ? 1
                                                              : 0;
    if (sets > 0) {
      const builder::DirectSolver direct(model);
      for (std::size_t i = 0; i < sets; ++i) {
        const builder::ContactSet& s = res.samples[res.samples.size() - 1 - i];  // the largest set first
        const builder::Response got = builder::bank_response(bank, s, true);
        ASSERT_EQ(nonfinite_in(got), 0u);
        const builder::ResponseError e = builder::compare(got, direct.solve(s, model.stored));
        r.exact = std::max({r.exact, e.disp_max, e.force});
      }
    }
    r.direct_sets = sets;
    r.direct_s = seconds_since(t0);
    r.nodes = model.mesh.num_nodes();
    r.tets = model.mesh.num_tets();
    r.dofs = static_cast<std::size_t>(model.num_dofs);
    r.cands = model.candidates.size();
    r.stored = model.stored.size();
    r.factor_nnz = res.factor_nnz;
    r.rcond = res.rcond;
    r.sym = symmetry_error(bank);
    rows.push_back(r);
    EXPECT_EQ(res.samples.size(), 8u);
    EXPECT_LE(r.exact, 1e-9) << r.nodes << " nodes: bank vs direct solve";
    EXPECT_LE(r.backward, 1e-14) << r.nodes << " nodes: backward error of the stored columns";
    EXPECT_LE(r.sym, 1e-12) << r.nodes << " nodes: Maxwell-Betti";
  }
  std::printf(
      "\nMesh size: jittered boxes 10 cm wide, E = 3000 Pa, nu = 0.45, bottom clamped, touchable: top-centre "
      "sphere of 1.5 cells, all nodes stored; sampled contacts (1/2/5/20 nodes) vs SimplicialLDLT\n");
  std::printf("%7s %7s %7s %6s %7s %11s %10s %8s %8s %10s %5s %9s %10s %10s\n", "nodes", "tets", "DOFs", "cands",
              "stored", "nnz(L)", "rcond(K)", "model s", "build s", "backward", "sets", "direct s", "vs direct",
              "sym err");
  for (const auto& r : rows)
    std::printf("%7zu %7zu %7zu %6zu %7zu %11llu %10.3e %8.2f %8.2f %10.3e %5zu %9.2f %10.3e %10.3e\n", r.nodes, r.tets,
                r.dofs, r.cands, r.stored, static_cast<unsigned long long>(r.factor_nnz), r.rcond, r.model_s, r.build_s,
                r.backward, r.direct_sets, r.direct_s, r.exact, r.sym);
  std::fflush(stdout);
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_LE(rows.front().nodes, 100u);
  EXPECT_GE(rows.back().nodes, 20000u);
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::extremes
