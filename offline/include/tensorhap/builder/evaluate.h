// Contact responses from a bank (the run-time formula, here in plain offline code) and from a direct sparse
// solve of the full FEM system (the reference `check` compares against).
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/scene/model.h"

namespace tensorhap::builder {

/// Imposed displacements at a set of contact nodes (mesh positions), m.
struct ContactSet {
  std::vector<std::uint32_t> nodes;
  std::vector<Eigen::Vector3d> disp_m;
};

/// The response: forces the nodes must be pushed with (N, one per contact node), and the displacement of every
/// stored node (m, in stored-node order; empty when not asked for).
struct Response {
  std::vector<Eigen::Vector3d> force_n;
  std::vector<Eigen::Vector3d> disp_m;
  /// One line per contact node whose imposed displacement is outside the linear (small-strain) regime the bank
  /// models (see linear_regime_warnings); empty when all are inside it. The response is still computed.
  std::vector<std::string> warnings;
};

/// A read-only view of bank contents, from the in-memory BankData or from a mapped Bank.
struct BankRef {
  std::span<const bank::StoredNode> nodes;
  std::span<const bank::Candidate> candidates;
  std::span<const std::uint32_t> block_node;
  std::span<const double> blocks_f64;
  std::span<const float> blocks_f32;
  std::span<const bank::Triangle> triangles;  ///< the surface (stored indices): local element sizes for warnings
  static BankRef of(const bank::BankData& d);
  static BankRef of(const bank::Bank& b);
  void block(std::uint64_t b, double out[9]) const;
  /// C_kn for candidate c and stored node k, zero when pruned.
  Eigen::Matrix3d c_kn(std::uint32_t c, std::uint32_t k) const;
  /// Candidate index of a mesh node, or -1.
  std::int64_t candidate_of_mesh_node(std::uint32_t mesh_node) const;
};

/// Exact multi-contact response from the bank: solves the dense system C_SS f = d (never a sum of single-node
/// responses), then u_k = sum_j C_kj f_j. Throws InputError if a node is not a candidate or appears twice. Fills
/// Response::warnings from linear_regime_warnings.
Response bank_response(const BankRef& bank, const ContactSet& s, bool want_disp);

/// An imposed displacement larger than this many local element sizes h (the shortest surface edge at the node) is
/// outside the linear regime the bank models: at |d| ~ h the elements around the node can turn inside out under the
/// displacement field, which linear (small-strain) elasticity does not see. The answer stays finite and linear in d,
/// but it no longer describes the tissue. The run-time contact report flags the same (rt::kOutsideLinear).
inline constexpr double kLinearDispLimit = 1.0;

/// Shortest surface edge at stored node k (m), from the bank's triangles; 0 when it is on none (or none are given).
double local_edge_m(const BankRef& bank, std::uint32_t k);

/// One line per contact node with |d| > kLinearDispLimit * local_edge_m ("node 12: imposed displacement 5 mm is 2.5 x
/// the local element size 2 mm: outside the linear (small-strain) regime ..."). Throws
/// InputError like bank_response for a node that is not a candidate.
std::vector<std::string> linear_regime_warnings(const BankRef& bank, const ContactSet& s);

/// Reference: impose u = d at the contact nodes on the full sparse system K u = f (Dirichlet elimination, Eigen's
/// SimplicialLDLT, independent of CHOLMOD and of the bank), f at the contact nodes, u at `stored` (mesh positions).
class DirectSolver {
 public:
  explicit DirectSolver(const scene::Model& model);
  Response solve(const ContactSet& s, const std::vector<std::uint32_t>& stored) const;

 private:
  const scene::Model& model_;
  Eigen::SparseMatrix<double> k_;  // full symmetric, free DOFs
};

/// Errors of a response against a reference, over the stored nodes that move (fixed nodes are left out):
///  disp_max = max_k |u_k - u*_k| / max_k |u*_k|          (worst node, in units of the largest displacement)
///  disp_rms = sqrt(mean_k |u_k - u*_k|^2) / max_k |u*_k|  (RMS over nodes, same unit: for one contact node the
///                                                           largest displacement is the one the tool imposes)
///  disp_l2  = sqrt(sum_k |u_k - u*_k|^2 / sum_k |u*_k|^2)  (relative L2 of the whole field: stricter, since
///                                                           the far field is many small values)
///  force    = |f - f*| / |f*| over the stacked per-node contact forces (how the load is spread);
///  force_total = |sum f - sum f*| / |sum f*|: the force the device renders (feedback = -sum f).
struct ResponseError {
  double disp_max = 0, disp_rms = 0, disp_l2 = 0, force = 0, force_total = 0;
  std::size_t moving = 0;  ///< stored nodes that move (the RMS is over these)
};
ResponseError compare(const Response& got, const Response& ref);

}  // namespace tensorhap::builder
