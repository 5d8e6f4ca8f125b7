// Shared helpers of the extremes tests (docs/extremes.md): scenes on generated meshes, finiteness checks over
// everything a bank holds, gmsh, and a table printer, so each test prints the figures the docs quote.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "../unit/common/test_meshes.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"

namespace tensorhap::extremes {

namespace fs = std::filesystem;

inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Non-finite values in every number of a bank (blocks, C_nn, F_n, positions, normals); 0 when all finite.
inline std::size_t nonfinite_in(const bank::BankData& d) {
  std::size_t bad = 0;
  for (double v : d.blocks) bad += !std::isfinite(v);
  for (const auto& c : d.candidates)
    for (int i = 0; i < 9; ++i) bad += !std::isfinite(c.c_nn[i]) + !std::isfinite(c.f_n[i]);
  for (const auto& n : d.nodes)
    for (int i = 0; i < 3; ++i) bad += !std::isfinite(n.position[i]) + !std::isfinite(n.normal[i]);
  return bad;
}

inline std::size_t nonfinite_in(const builder::Response& r) {
  std::size_t bad = 0;
  for (const auto& f : r.force_n) bad += !f.allFinite();
  for (const auto& u : r.disp_m) bad += !u.allFinite();
  return bad;
}

/// Largest |C_kn - C_nk^T| over candidate pairs (both blocks kept) relative to the largest |C_nn| (Maxwell-Betti).
inline double symmetry_error(const builder::BankRef& b) {
  double worst = 0, scale = 0;
  for (std::uint32_t c = 0; c < b.candidates.size(); ++c) scale = std::max(scale, b.candidates[c].c_nn_norm);
  for (std::uint32_t c = 0; c < b.candidates.size(); ++c)
    for (std::uint32_t e = c + 1; e < b.candidates.size(); ++e) {
      const Eigen::Matrix3d ce = b.c_kn(c, b.candidates[e].stored_index);  // u at e from f at c
      const Eigen::Matrix3d ec = b.c_kn(e, b.candidates[c].stored_index);
      worst = std::max(worst, (ce - ec.transpose()).cwiseAbs().maxCoeff());
    }
  return scale > 0 ? worst / scale : 0;
}

/// A box scene file: `mesh` written as MEDIT into dir/name.mesh, the TOML body appended after [mesh].
inline fs::path write_scene(const fs::path& dir, const std::string& name, const mesh::Mesh& m,
                            const std::string& body) {
  fixtures::write_medit(dir / (name + ".mesh"), m);
  const fs::path p = dir / (name + ".toml");
  fixtures::write_text(p, "name = \"" + name + "\"\n[mesh]\nfile = \"" + name + ".mesh\"\nunit = \"m\"\n" + body);
  return p;
}

/// "[material]..." for a uniform material.
inline std::string material(double youngs_pa, double poisson) {
  std::ostringstream s;
  s.precision(17);
  s << "[material]\nyoungs_pa = " << youngs_pa << "\npoisson = " << poisson << "\n";
  return s.str();
}

inline std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

/// The message of the InputError (or other exception) `f` throws, "" when it does not throw.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

using fixtures::find_gmsh;

/// Runs gmsh -3 on `geo` with -setnumber h; "" on success, else what went wrong.
inline std::string run_gmsh(const fs::path& gmsh, const fs::path& geo, double h, const fs::path& out) {
  const fs::path log = fs::path(out).replace_extension(".log");
  char hs[32];
  std::snprintf(hs, sizeof hs, "%.17g", h);
  const std::string cmd = "'" + gmsh.string() + "' -3 '" + geo.string() + "' -setnumber h " + hs +
                          " -format msh22 -o '" + out.string() + "' -v 0 > '" + log.string() + "' 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc != 0 || !fs::exists(out)) return cmd + " failed (status " + std::to_string(rc) + ")";
  return {};
}

inline builder::BuildResult build(const scene::Model& m) {
  builder::BuildOptions opt;
  opt.threads = 2;
  return builder::build_bank(m, opt);
}

}  // namespace tensorhap::extremes
