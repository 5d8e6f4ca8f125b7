// Convergence of the whole offline chain (gmsh mesh -> scene -> model -> CHOLMOD bank) on a cantilever: the tip
// deflection under an end shear load P, computed through the bank as u_k = sum_j C_kj f_j, approaches the
// Timoshenko beam value
//   delta = P L^3 / (3 E I) + P L / (kappa G A),   kappa = 10 (1 + nu) / (12 + 11 nu)   (Cowper, rectangular section),
// with the relative error falling monotonically as the mesh is refined and the finest mesh within 5 %.
//
// Why the error is large on coarse meshes and shrinks from below: P1 (constant-strain) tets cannot represent the
// linear-in-z bending strain inside an element, so a coarse mesh stores spurious shear energy and is far too stiff
// in bending (shear locking); a beam needs several elements through its thickness before the deflection gets near
// the beam value. A displacement FE solution minimises the potential energy over a subspace, so its compliance
// f^T u (here P times the load-weighted mean tip deflection) is a lower bound of the exact 3D-elasticity one and
// rises towards it as the meshes are refined.
//
// The meshes are generated at test time from tests/data/beam/cantilever.geo by gmsh (scripts/setup installs it),
// so the test also exercises the Gmsh MSH 2.2 reader, physical names and tag regions. It prints its table (h,
// nodes, tets, deflection, Timoshenko, relative error); reproduce with `ctest -R builder_convergence_test -V`.
// TENSORHAP_CONVERGENCE_H (comma-separated mesh sizes in m, decreasing) overrides the default resolutions.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "../common/test_meshes.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/fem/elasticity.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"

using namespace tensorhap;
namespace fs = std::filesystem;

namespace {

// Must match tests/data/beam/cantilever.geo.
constexpr double kLength = 1.0;  // m, along x
constexpr double kWidth = 0.1;   // m, along y
constexpr double kHeight = 0.1;  // m, along z (the bending direction)
constexpr double kYoungs = 1e6;  // Pa
constexpr double kPoisson = 0.3;
constexpr double kLoad = 1.0;  // N, total end shear, along -z

// Default mesh sizes h = kHeight / n for n = 2, 3, 4, 6, 8, 10 elements through the thickness. The 5 % target
// needs n = 10 (4.2 %; n = 8 gives 5.9 %). Finer meshes go on converging in h^2 (n = 12.5, 15, 17.5: 2.9, 2.2,
// 1.8 %) towards a 3D limit of this fully clamped model about 0.75 % below Timoshenko. About 9 s of CPU (gmsh
// included), most of it on the finest mesh.
const std::vector<double> kDefaultSizes = {kHeight / 2, kHeight / 3, kHeight / 4,
                                           kHeight / 6, kHeight / 8, kHeight / 10};

double timoshenko_deflection() {
  const double area = kWidth * kHeight;
  const double inertia = kWidth * kHeight * kHeight * kHeight / 12.0;
  const double shear_modulus = kYoungs / (2.0 * (1.0 + kPoisson));
  const double kappa = 10.0 * (1.0 + kPoisson) / (12.0 + 11.0 * kPoisson);
  return kLoad * kLength * kLength * kLength / (3.0 * kYoungs * inertia) +
         kLoad * kLength / (kappa * shear_modulus * area);
}

std::vector<double> mesh_sizes() {
  const char* env = std::getenv("TENSORHAP_CONVERGENCE_H");
  if (!env || !*env) return kDefaultSizes;
  std::vector<double> out;
  std::stringstream ss(env);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::stod(item));
  return out;
}

using fixtures::find_gmsh;

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

std::string read_all(const fs::path& p) {
  try {
    return mesh::read_file_bytes(p);
  } catch (const std::exception&) {
    return {};
  }
}

// Runs gmsh on the beam geometry; returns an empty string on success, else what went wrong.
std::string run_gmsh(const fs::path& gmsh, const fs::path& geo, double h, const fs::path& out) {
  const fs::path log = fs::path(out).replace_extension(".log");
  char hs[32];
  std::snprintf(hs, sizeof hs, "%.17g", h);
  const std::string cmd = quoted(gmsh) + " -3 " + quoted(geo) + " -setnumber h " + hs + " -format msh22 -o " +
                          quoted(out) + " -v 0 > " + quoted(log) + " 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc != 0 || !fs::exists(out)) return cmd + " failed (status " + std::to_string(rc) + "): " + read_all(log);
  return {};
}

struct Level {
  double h = 0;
  std::size_t nodes = 0, tets = 0, tip_nodes = 0;
  double deflection = 0;       // mean -u_z over the tip-face nodes (the measure the test asserts on)
  double work_deflection = 0;  // f^T u / P: the load-weighted mean, the work-conjugate of P
  double build_s = 0;          // gmsh + model + bank (+ the cross-check at check_level)
  double rel_error = 0;        // |deflection - delta_T| / delta_T
};

struct TipLoad {
  std::map<std::uint32_t, Eigen::Vector3d> force;  // mesh node -> consistent nodal force, N
  double area = 0;                                 // m^2
};

// Uniform shear traction q = P / A along -z on the tip face, as consistent P1 nodal forces: each tip triangle
// gives area * q / 3 to each of its corners (the integral of a linear shape function over a triangle is area/3).
TipLoad tip_load(const mesh::Mesh& m, std::int32_t tip_tag) {
  TipLoad tl;
  std::vector<std::pair<const mesh::TaggedTriangle*, double>> tris;
  for (const auto& t : m.triangles) {
    if (t.tag != tip_tag) continue;
    const double a = 0.5 * (m.nodes[t.v[1]] - m.nodes[t.v[0]]).cross(m.nodes[t.v[2]] - m.nodes[t.v[0]]).norm();
    tris.emplace_back(&t, a);
    tl.area += a;
  }
  const double q = kLoad / tl.area;  // Pa
  for (const auto& [t, a] : tris)
    for (auto v : t->v) {
      tl.force.try_emplace(v, Eigen::Vector3d::Zero()).first->second.z() -= a * q / 3.0;
    }
  return tl;
}

std::int32_t tag_named(const mesh::Mesh& m, const std::string& name) {
  for (const auto& [id, n] : m.tag_names)
    if (n == name) return id;
  ADD_FAILURE() << m.source << " names no tag \"" << name << "\"";
  return -1;
}

std::string scene_toml(const std::string& mesh_file, double h) {
  std::ostringstream s;
  s.precision(17);
  s << "name = \"cantilever h = " << h << "\"\n"
    << "[mesh]\nfile = \"" << mesh_file << "\"\nunit = \"m\"\n"
    << "[material]\nyoungs_pa = " << kYoungs << "\npoisson = " << kPoisson << "\n"
    << "[[fixed]]\ntag = \"clamp\"\n"
    << "[contact]\ntouchable = { tag = \"tip\" }\n"
    << "[storage]\nthreshold = 0.0\nprecision = \"float64\"\n"
    << "[check]\nsamples = 0\n";
  return s.str();
}

// u_k = sum_j C_kj f_j for every tip node k, through the bank blocks.
std::map<std::uint32_t, Eigen::Vector3d> bank_displacements(const builder::BankRef& bank, const TipLoad& load) {
  std::map<std::uint32_t, std::uint32_t> cand;  // loaded mesh node -> candidate index
  for (const auto& [node, f] : load.force) {
    const std::int64_t c = bank.candidate_of_mesh_node(node);
    EXPECT_GE(c, 0) << "tip node " << node << " is not a contact candidate";
    if (c >= 0) cand[node] = static_cast<std::uint32_t>(c);
  }
  std::map<std::uint32_t, Eigen::Vector3d> u;
  for (const auto& [k_node, k_cand] : cand) {
    const std::uint32_t k = bank.candidates[k_cand].stored_index;
    Eigen::Vector3d uk = Eigen::Vector3d::Zero();
    for (const auto& [j_node, j_cand] : cand) uk += bank.c_kn(j_cand, k) * load.force.at(j_node);
    u[k_node] = uk;
  }
  return u;
}

// Reference: K u = f on the free DOFs with Eigen's SimplicialLDLT (independent of CHOLMOD and of the bank).
std::map<std::uint32_t, Eigen::Vector3d> direct_displacements(const scene::Model& model, const TipLoad& load) {
  const Eigen::SparseMatrix<double> k =
      fem::assemble_stiffness(model.mesh, model.lame, model.springs, model.dof_of, model.num_dofs, false);
  Eigen::VectorXd f = Eigen::VectorXd::Zero(model.num_dofs);
  for (const auto& [node, fn] : load.force) f.segment<3>(model.dof_of[node]) = fn;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(k);
  EXPECT_EQ(ldlt.info(), Eigen::Success);
  const Eigen::VectorXd x = ldlt.solve(f);
  std::map<std::uint32_t, Eigen::Vector3d> u;
  for (const auto& [node, fn] : load.force) u[node] = x.segment<3>(model.dof_of[node]);
  return u;
}

}  // namespace

TEST(Convergence, CantileverTipDeflectionApproachesTimoshenko) {
  const fs::path geo = fs::path(TENSORHAP_TEST_DATA) / "beam" / "cantilever.geo";
  ASSERT_TRUE(fs::exists(geo)) << geo;
  const fs::path gmsh = find_gmsh();
  ASSERT_FALSE(gmsh.empty()) << "gmsh is not on PATH (nor given by $TENSORHAP_GMSH): this test generates its meshes "
                                "with it. Run scripts/setup, which installs it (Debian package gmsh).";
  const std::vector<double> sizes = mesh_sizes();
  ASSERT_GE(sizes.size(), 4u) << "the convergence study needs at least 4 resolutions";
  for (std::size_t i = 1; i < sizes.size(); ++i) ASSERT_LT(sizes[i], sizes[i - 1]) << "sizes must decrease";

  const fs::path dir = fixtures::temp_dir("convergence");
  const double delta_t = timoshenko_deflection();
  const std::size_t check_level = 1;  // the resolution cross-checked against a direct force solve
  std::vector<Level> levels;

  for (std::size_t li = 0; li < sizes.size(); ++li) {
    const double h = sizes[li];
    const auto t0 = std::chrono::steady_clock::now();
    const std::string stem = "beam_" + std::to_string(li);
    const fs::path msh = dir / (stem + ".msh");
    const std::string err = run_gmsh(gmsh, geo, h, msh);
    ASSERT_TRUE(err.empty()) << err;
    const fs::path scene_path = dir / (stem + ".toml");
    fixtures::write_text(scene_path, scene_toml(msh.filename().string(), h));

    const scene::Model model = scene::build_model(scene::load_scene(scene_path));
    builder::BuildOptions opt;
    opt.threads = 2;
    const builder::BuildResult res = builder::build_bank(model, opt);
    const builder::BankRef bank = builder::BankRef::of(res.data);

    const std::int32_t tip_tag = tag_named(model.mesh, "tip");
    const TipLoad load = tip_load(model.mesh, tip_tag);
    ASSERT_NEAR(load.area, kWidth * kHeight, 1e-9) << "the tip face of " << msh << " is not the 0.1 x 0.1 section";
    ASSERT_EQ(load.force.size(), model.candidates.size()) << "the candidates should be exactly the tip-face nodes";
    const auto u = bank_displacements(bank, load);
    ASSERT_EQ(u.size(), load.force.size());

    Level lv;
    lv.h = h;
    lv.nodes = model.mesh.num_nodes();
    lv.tets = model.mesh.num_tets();
    lv.tip_nodes = u.size();
    // The tip deflection: the plain mean of the vertical displacement over the tip-face nodes (the section stays
    // nearly plane and its vertical motion nearly uniform, so this is the beam's deflection; the node at the tip
    // centroid would be an alternative, but an unstructured mesh need not have one). f^T u / P, the load-weighted
    // mean, is printed alongside: it is the quantity the energy argument bounds from below.
    double sum = 0, work = 0;
    for (const auto& [node, uk] : u) {
      sum += -uk.z();
      work += load.force.at(node).dot(uk);
    }
    lv.deflection = sum / static_cast<double>(u.size());
    lv.work_deflection = work / kLoad;
    lv.rel_error = std::abs(lv.deflection - delta_t) / delta_t;

    if (li == check_level) {
      // The bank must reproduce a direct force solve: the blocks are exact columns of K^-1 (threshold 0, float64).
      const auto ud = direct_displacements(model, load);
      double emax = 0, umax = 0;
      for (const auto& [node, uk] : u) {
        emax = std::max(emax, (uk - ud.at(node)).norm());
        umax = std::max(umax, ud.at(node).norm());
      }
      EXPECT_LE(emax, 1e-9 * umax) << "bank vs direct force solve at h = " << h;
      // And the run-time multi-contact formula inverts it: imposing those displacements at the tip nodes asks for
      // the tip load back, from the bank (dense C_SS solve) and from the builder's Dirichlet reference solver.
      builder::ContactSet cs;
      for (const auto& [node, ud_k] : ud) {
        cs.nodes.push_back(node);
        cs.disp_m.push_back(ud_k);
      }
      const builder::Response from_bank = builder::bank_response(bank, cs, false);
      const builder::Response from_direct = builder::DirectSolver(model).solve(cs, {});
      double fe_bank = 0, fe_direct = 0, fnorm = 0;
      for (std::size_t i = 0; i < cs.nodes.size(); ++i) {
        const Eigen::Vector3d& f = load.force.at(cs.nodes[i]);
        fe_bank = std::max(fe_bank, (from_bank.force_n[i] - f).norm());
        fe_direct = std::max(fe_direct, (from_direct.force_n[i] - f).norm());
        fnorm = std::max(fnorm, f.norm());
      }
      EXPECT_LE(fe_bank, 1e-6 * fnorm) << "bank_response forces vs the applied load";
      EXPECT_LE(fe_direct, 1e-6 * fnorm) << "DirectSolver forces vs the applied load";
      std::printf(
          "cross-check at h = %g: bank vs direct force solve max |du| / max |u| = %.2e; imposed-displacement "
          "forces vs load: bank %.2e, DirectSolver %.2e (relative)\n",
          h, emax / umax, fe_bank / fnorm, fe_direct / fnorm);
    }
    lv.build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    levels.push_back(lv);
  }

  std::printf("\nCantilever L = %g m, section %g x %g m (L/t = %g), E = %g Pa, nu = %g, tip shear P = %g N\n", kLength,
              kWidth, kHeight, kLength / kHeight, kYoungs, kPoisson, kLoad);
  std::printf("Timoshenko delta = P L^3/(3EI) + P L/(kappa G A) = %.6e m (kappa = %.4f)\n", delta_t,
              10.0 * (1.0 + kPoisson) / (12.0 + 11.0 * kPoisson));
  std::printf("%8s %5s %8s %8s %6s %13s %13s %13s %9s %7s\n", "h (m)", "t/h", "nodes", "tets", "tip", "delta (m)",
              "f.u/P (m)", "Timoshenko", "rel err", "time s");
  for (const auto& lv : levels)
    std::printf("%8.5f %5.1f %8zu %8zu %6zu %13.6e %13.6e %13.6e %8.2f%% %7.2f\n", lv.h, kHeight / lv.h, lv.nodes,
                lv.tets, lv.tip_nodes, lv.deflection, lv.work_deflection, delta_t, 100.0 * lv.rel_error, lv.build_s);
  std::fflush(stdout);

  for (std::size_t i = 1; i < levels.size(); ++i)
    EXPECT_LT(levels[i].rel_error, levels[i - 1].rel_error)
        << "the error must fall monotonically: h = " << levels[i].h << " vs h = " << levels[i - 1].h;
  EXPECT_LE(levels.back().rel_error, 0.05)
      << "the finest mesh (h = " << levels.back().h << ") must be within 5 % of Timoshenko";
  if (HasFailure()) {
    std::printf("meshes, scenes and gmsh logs kept in %s\n", dir.c_str());
  } else {
    fs::remove_all(dir);
  }
}
