#include "tensorhap/builder/evaluate.h"

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "tensorhap/util/error.h"

namespace tensorhap::builder {

BankRef BankRef::of(const bank::BankData& d) {
  BankRef r;
  r.nodes = d.nodes;
  r.candidates = d.candidates;
  r.block_node = d.block_node;
  r.blocks_f64 = d.blocks;
  r.triangles = d.triangles;
  return r;
}

BankRef BankRef::of(const bank::Bank& b) {
  BankRef r;
  r.nodes = b.nodes();
  r.candidates = b.candidates();
  r.block_node = b.block_node();
  r.blocks_f64 = b.blocks_f64();
  r.blocks_f32 = b.blocks_f32();
  r.triangles = b.triangles();
  return r;
}

void BankRef::block(std::uint64_t b, double out[9]) const {
  if (!blocks_f64.empty()) {
    for (int i = 0; i < 9; ++i) out[i] = blocks_f64[9 * b + static_cast<std::uint64_t>(i)];
  } else {
    for (int i = 0; i < 9; ++i) out[i] = blocks_f32[9 * b + static_cast<std::uint64_t>(i)];
  }
}

Eigen::Matrix3d BankRef::c_kn(std::uint32_t c, std::uint32_t k) const {
  const auto& cand = candidates[c];
  const auto first = block_node.begin() + static_cast<std::ptrdiff_t>(cand.first_block);
  const auto last = first + cand.num_blocks;
  const auto it = std::lower_bound(first, last, k);
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  if (it == last || *it != k) return m;
  double v[9];
  block(static_cast<std::uint64_t>(it - block_node.begin()), v);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = v[3 * i + j];
  return m;
}

std::int64_t BankRef::candidate_of_mesh_node(std::uint32_t mesh_node) const {
  // Stored nodes are sorted by mesh position.
  const auto it = std::lower_bound(nodes.begin(), nodes.end(), mesh_node,
                                   [](const bank::StoredNode& n, std::uint32_t v) { return n.mesh_index < v; });
  if (it == nodes.end() || it->mesh_index != mesh_node) return -1;
  return it->candidate;
}

double local_edge_m(const BankRef& bank, std::uint32_t k) {
  double h = 0;
  for (const auto& t : bank.triangles)
    for (int a = 0; a < 3; ++a) {
      if (t.v[a] != k) continue;
      for (int b = 1; b < 3; ++b) {
        const auto& p = bank.nodes[k].position;
        const auto& q = bank.nodes[t.v[(a + b) % 3]].position;
        const double e =
            std::sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        if (e > 0 && (h == 0 || e < h)) h = e;
      }
    }
  return h;
}

std::vector<std::string> linear_regime_warnings(const BankRef& bank, const ContactSet& s) {
  std::vector<std::string> out;
  auto mm = [](double m) {
    char b[32];
    if (m >= 1) {
      std::snprintf(b, sizeof b, "%.3g m", m);
    } else {
      std::snprintf(b, sizeof b, "%.3g mm", m * 1e3);
    }
    return std::string(b);
  };
  for (std::size_t i = 0; i < s.nodes.size(); ++i) {
    const std::int64_t c = bank.candidate_of_mesh_node(s.nodes[i]);
    if (c < 0) throw InputError("node " + std::to_string(s.nodes[i]) + " is not a contact candidate of this bank");
    const std::uint32_t k = bank.candidates[static_cast<std::size_t>(c)].stored_index;
    const double h = local_edge_m(bank, k), d = s.disp_m[i].norm();
    if (!(h > 0) || !(d > kLinearDispLimit * h)) continue;
    char ratio[32];
    std::snprintf(ratio, sizeof ratio, "%.3g", d / h);
    out.push_back("node " + std::to_string(s.nodes[i]) + ": imposed displacement " + mm(d) + " is " + ratio +
                  " x the local element size " + mm(h) +
                  ": outside the linear (small-strain) regime the bank models (elements around it can turn inside "
                  "out); the response is linear in the displacement and not physical there");
  }
  return out;
}

Response bank_response(const BankRef& bank, const ContactSet& s, bool want_disp) {
  const std::size_t n = s.nodes.size();
  // The same node twice makes C_SS exactly singular (two identical block rows): no answer exists, refuse it by name.
  std::vector<std::uint32_t> sorted = s.nodes;
  std::sort(sorted.begin(), sorted.end());
  if (const auto dup = std::adjacent_find(sorted.begin(), sorted.end()); dup != sorted.end())
    throw InputError("node " + std::to_string(*dup) +
                     " is given twice in the contact set: one node takes one imposed displacement");
  std::vector<std::uint32_t> cand(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t c = bank.candidate_of_mesh_node(s.nodes[i]);
    if (c < 0) throw InputError("node " + std::to_string(s.nodes[i]) + " is not a contact candidate of this bank");
    cand[i] = static_cast<std::uint32_t>(c);
  }
  Eigen::MatrixXd css(3 * n, 3 * n);
  Eigen::VectorXd d(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    d.segment<3>(static_cast<Eigen::Index>(3 * i)) = s.disp_m[i];
    const std::uint32_t ki = bank.candidates[cand[i]].stored_index;
    for (std::size_t j = 0; j < n; ++j)
      css.block<3, 3>(static_cast<Eigen::Index>(3 * i), static_cast<Eigen::Index>(3 * j)) = bank.c_kn(cand[j], ki);
  }
  // C_SS is symmetric positive definite in exact arithmetic; pruning or float32 can break the symmetry slightly.
  const Eigen::MatrixXd sym = 0.5 * (css + css.transpose());
  const Eigen::VectorXd f = sym.ldlt().solve(d);
  Response r;
  r.warnings = linear_regime_warnings(bank, s);
  r.force_n.resize(n);
  for (std::size_t i = 0; i < n; ++i) r.force_n[i] = f.segment<3>(static_cast<Eigen::Index>(3 * i));
  if (want_disp) {
    r.disp_m.assign(bank.nodes.size(), Eigen::Vector3d::Zero());
    for (std::size_t j = 0; j < n; ++j) {
      const auto& c = bank.candidates[cand[j]];
      const Eigen::Vector3d fj = r.force_n[j];
      for (std::uint64_t b = c.first_block; b < c.first_block + c.num_blocks; ++b) {
        double v[9];
        bank.block(b, v);
        Eigen::Vector3d& u = r.disp_m[bank.block_node[b]];
        u.x() += v[0] * fj.x() + v[1] * fj.y() + v[2] * fj.z();
        u.y() += v[3] * fj.x() + v[4] * fj.y() + v[5] * fj.z();
        u.z() += v[6] * fj.x() + v[7] * fj.y() + v[8] * fj.z();
      }
    }
  }
  return r;
}

DirectSolver::DirectSolver(const scene::Model& model) : model_(model) {
  k_ = fem::assemble_stiffness(model.mesh, model.lame, model.springs, model.dof_of, model.num_dofs, false);
}

Response DirectSolver::solve(const ContactSet& s, const std::vector<std::uint32_t>& stored) const {
  const std::int32_t nd = model_.num_dofs;
  // Split the free DOFs into imposed (contact nodes) and remaining ones.
  std::vector<std::int32_t> imposed_pos(static_cast<std::size_t>(nd), -1);
  Eigen::VectorXd d(static_cast<Eigen::Index>(3 * s.nodes.size()));
  for (std::size_t i = 0; i < s.nodes.size(); ++i) {
    const std::int32_t dof = model_.dof_of[s.nodes[i]];
    if (dof < 0) throw InputError(model_.mesh.node_name(s.nodes[i]) + " is fixed: no displacement can be imposed");
    for (int a = 0; a < 3; ++a) imposed_pos[static_cast<std::size_t>(dof + a)] = static_cast<std::int32_t>(3 * i + a);
    d.segment<3>(static_cast<Eigen::Index>(3 * i)) = s.disp_m[i];
  }
  std::vector<std::int32_t> rest_pos(static_cast<std::size_t>(nd), -1);
  std::int32_t nr = 0;
  for (std::int32_t i = 0; i < nd; ++i)
    if (imposed_pos[static_cast<std::size_t>(i)] < 0) rest_pos[static_cast<std::size_t>(i)] = nr++;
  std::vector<Eigen::Triplet<double>> trr;
  trr.reserve(static_cast<std::size_t>(k_.nonZeros()));
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(nr);
  Eigen::VectorXd f = Eigen::VectorXd::Zero(d.size());
  for (int col = 0; col < k_.outerSize(); ++col)
    for (Eigen::SparseMatrix<double>::InnerIterator it(k_, col); it; ++it) {
      const auto r = static_cast<std::size_t>(it.row()), c = static_cast<std::size_t>(it.col());
      const std::int32_t rr = rest_pos[r], rc = rest_pos[c];
      if (rr >= 0 && rc >= 0) {
        trr.emplace_back(rr, rc, it.value());
      } else if (rr >= 0) {  // column imposed: K_rc d moves to the right-hand side
        rhs[rr] -= it.value() * d[imposed_pos[c]];
      } else if (rc < 0) {  // both imposed: K_cc d
        f[imposed_pos[r]] += it.value() * d[imposed_pos[c]];
      }
    }
  Eigen::SparseMatrix<double> krr(nr, nr);
  krr.setFromTriplets(trr.begin(), trr.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(krr);
  if (ldlt.info() != Eigen::Success) throw InputError("direct solve: the reduced stiffness is not positive definite");
  const Eigen::VectorXd ur = ldlt.solve(rhs);
  // f_c += K_cr u_r
  for (int col = 0; col < k_.outerSize(); ++col)
    for (Eigen::SparseMatrix<double>::InnerIterator it(k_, col); it; ++it) {
      const auto r = static_cast<std::size_t>(it.row()), c = static_cast<std::size_t>(it.col());
      if (imposed_pos[r] >= 0 && rest_pos[c] >= 0) f[imposed_pos[r]] += it.value() * ur[rest_pos[c]];
    }
  Response out;
  out.force_n.resize(s.nodes.size());
  for (std::size_t i = 0; i < s.nodes.size(); ++i) out.force_n[i] = f.segment<3>(static_cast<Eigen::Index>(3 * i));
  out.disp_m.resize(stored.size());
  for (std::size_t k = 0; k < stored.size(); ++k) {
    const std::int32_t dof = model_.dof_of[stored[k]];
    Eigen::Vector3d u = Eigen::Vector3d::Zero();
    if (dof >= 0)
      for (int a = 0; a < 3; ++a) {
        const auto p = static_cast<std::size_t>(dof + a);
        u[a] = imposed_pos[p] >= 0 ? d[imposed_pos[p]] : ur[rest_pos[p]];
      }
    out.disp_m[k] = u;
  }
  return out;
}

ResponseError compare(const Response& got, const Response& ref) {
  ResponseError e;
  double fe = 0, fr = 0;
  for (std::size_t i = 0; i < ref.force_n.size(); ++i) {
    fe += (got.force_n[i] - ref.force_n[i]).squaredNorm();
    fr += ref.force_n[i].squaredNorm();
  }
  e.force = fr > 0 ? std::sqrt(fe / fr) : std::sqrt(fe);
  Eigen::Vector3d tg = Eigen::Vector3d::Zero(), tr = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < ref.force_n.size(); ++i) {
    tg += got.force_n[i];
    tr += ref.force_n[i];
  }
  e.force_total = tr.norm() > 0 ? (tg - tr).norm() / tr.norm() : (tg - tr).norm();
  if (!ref.disp_m.empty() && got.disp_m.size() == ref.disp_m.size()) {
    // Nodes that cannot move (fixed) are exactly zero in both and are left out of the mean.
    double emax = 0, umax = 0, e2 = 0, u2 = 0;
    std::size_t moving = 0;
    for (std::size_t k = 0; k < ref.disp_m.size(); ++k) {
      const double ek = (got.disp_m[k] - ref.disp_m[k]).norm(), uk = ref.disp_m[k].norm();
      if (uk == 0 && got.disp_m[k].norm() == 0) continue;
      ++moving;
      emax = std::max(emax, ek);
      umax = std::max(umax, uk);
      e2 += ek * ek;
      u2 += uk * uk;
    }
    const double scale = umax > 0 ? umax : 1.0;
    e.disp_max = emax / scale;
    e.disp_rms = moving ? std::sqrt(e2 / static_cast<double>(moving)) / scale : 0.0;
    e.disp_l2 = u2 > 0 ? std::sqrt(e2 / u2) : std::sqrt(e2);
    e.moving = moving;
  }
  return e;
}

}  // namespace tensorhap::builder
