// The offline tensor-bank builder: factor K once, solve for the compliance columns of every contact candidate,
// keep the blocks of the stored nodes, prune, and report what the pruning and the precision cost.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/scene/model.h"

namespace tensorhap::builder {

struct BuildOptions {
  int threads = 2;                              ///< solver threads, each with its own CHOLMOD workspace
  int candidates_per_solve = 64;                ///< unit right-hand sides per solve = 3 x this
  bool progress = false;                        ///< draw a progress bar on stderr
  std::function<void(const std::string&)> log;  ///< progress lines (may be empty)
};

struct Timing {
  double model_s = 0;      ///< read mesh, check, material, regions (filled by the caller if it built the model)
  double assembly_s = 0;   ///< assemble K
  double factor_s = 0;     ///< CHOLMOD analyze + supernodal factorize
  double solve_s = 0;      ///< wall time of the solve phase (solves + block extraction + pruning)
  double solve_cpu_s = 0;  ///< of which thread time in the triangular solves (solve_unit on the CHOLMOD factor)
  double prune_cpu_s = 0;  ///< of which thread time extracting blocks and testing norms
  double evaluate_s = 0;   ///< sampled-contact error report
  double write_s = 0;      ///< writing the file (set by write)
};

/// The error that pruning and precision cost, measured on sampled contacts against the unpruned float64 blocks.
/// Displacements are in units of each sample's largest displacement (see ResponseError).
struct PruningError {
  int samples = 0;
  double disp_max = 0;         ///< worst node of the worst sample
  double disp_rms = 0;         ///< RMS over the moving nodes of all samples
  double disp_rms_worst = 0;   ///< the worst sample's RMS
  double disp_l2 = 0;          ///< worst sample of the relative L2 error of the whole field
  double force_max = 0;        ///< worst sample of the rendered (total) force error |sum f - sum f*| / |sum f*|
  double force_rms = 0;        ///< RMS over samples of the rendered force error
  double force_nodes_max = 0;  ///< worst sample of the per-node force error |f - f*| / |f*| (stacked)
};

struct BuildResult {
  bank::BankData data;
  Timing timing;
  PruningError error;
  std::uint64_t factor_nnz = 0;
  /// CHOLMOD's reciprocal condition estimate of K, (min diag L / max diag L)^2: cheap and only an estimate (it can
  /// be orders of magnitude optimistic), but it falls with the conditioning of K (nu -> 0.5, stiffness contrast,
  /// stiff springs). 1e-16 means no digit of a double is left.
  double rcond = 0;
  std::uint64_t bytes_unpruned = 0;   ///< block storage before pruning (at the chosen precision)
  std::uint64_t bytes_pruned = 0;     ///< block storage kept
  std::uint64_t blocks_restored = 0;  ///< candidate-candidate blocks kept by the symmetric closure (C_kn = C_nk^T)
  std::vector<ContactSet> samples;    ///< the sampled contacts used for the error
};

/// Builds the bank of a model. Throws InputError when K is not positive definite (naming the node).
BuildResult build_bank(const scene::Model& model, const BuildOptions& opt);

/// Sampled contact sets: `count` sets cycling through sizes 1, 2, 5, 20 (capped by the candidates), each a seed
/// candidate and its nearest candidates, all given the same unit displacement into the surface (a rigid tool
/// pressing on a patch). Deterministic.
std::vector<ContactSet> sample_contacts(const scene::Model& model, int count, std::uint64_t seed,
                                        const std::vector<int>& sizes = {1, 2, 5, 20});

/// The provenance JSON written into the bank (hashes, parameters, counts, timing, tool version, build time).
std::string provenance_json(const scene::Model& model, const BuildResult& r);

/// Pruning rule: keep a block when ||C||_2 >= limit (limit = threshold * ||C_nn||); limit 0 keeps all non-zero.
bool keep_block(const double c[9], double limit);
double spectral_norm3(const double c[9]);
/// Restores candidate-pair blocks dropped on one side only (C_kn = C_nk^T). Returns how many were added.
std::uint64_t close_symmetric(bank::BankData& d);
/// A copy of a threshold-0 bank pruned at `threshold` by exactly the builder's rule (with the closure).
bank::BankData prune_bank(const bank::BankData& full, double threshold);
/// Errors of `bank` against `reference` (the unpruned float64 blocks) on the sampled contacts.
PruningError pruning_error(const BankRef& reference, const BankRef& bank, const std::vector<ContactSet>& samples);

/// "12.3 MiB"
std::string human_bytes(double bytes);

}  // namespace tensorhap::builder
