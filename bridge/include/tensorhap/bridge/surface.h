// The deformed surface, computed off the real-time path: u_k = sum_j C(k, n_j) f_j for the contact set the daemon
// published (rt::ContactSample) and the bank's blocks, the same sum as rt::ContactSolver::displacement but walked
// from the candidates' block ranges (each candidate's blocks list the stored nodes it moves), so only nodes that a
// kept block says can move are visited. Then per patch: which patches to send because their displacement changed.
// Not RT: allocates at construction, then reuses its buffers.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/bridge/patches.h"
#include "tensorhap/rt/controller.h"

namespace tensorhap::bridge {

/// Displacements of every stored node under a contact set (float64 or float32 banks).
class Deformer {
 public:
  /// Keeps a reference to `bank`.
  explicit Deformer(const bank::Bank& bank);
  /// Computes u for `contacts` (nodes without a candidate carry no force and are ignored). Afterwards u(k) is valid
  /// for every k (zero where no kept block reaches) and moved() lists the nodes a block reached, each once.
  void compute(const rt::ContactSample& contacts);
  const double* u(std::uint32_t k) const noexcept { return &u_[3 * static_cast<std::size_t>(k)]; }
  std::span<const std::uint32_t> moved() const noexcept { return moved_; }

 private:
  const bank::Bank& bank_;
  std::vector<double> u_;
  std::vector<std::uint32_t> moved_;
  std::vector<std::uint8_t> mark_;
};

/// Decides which patches to send and with what: a patch goes out when some vertex moved by more than `tolerance_m`
/// since the patch was last sent, or once with zeros when it comes back to rest.
class PatchTracker {
 public:
  PatchTracker(std::span<const Patch> patches, std::size_t num_stored, double tolerance_m);
  /// Forget what was sent (a new load: every viewer starts from the rest surface).
  void reset();
  /// The patches to send for this deformation, with their displacements (m, float, patch vertex order) and largest
  /// displacement; marks them as sent.
  struct Update {
    std::uint32_t patch;
    std::vector<float> displacement;  ///< 3 per vertex
    float max_displacement_m;
  };
  std::vector<Update> update(const Deformer& d);

 private:
  std::span<const Patch> patches_;
  NodePatches node_patches_;
  double tolerance_m_;
  std::vector<std::vector<float>> sent_;  // per patch, the displacement last sent (empty: at rest)
  std::vector<std::uint32_t> candidates_;
  std::vector<std::uint8_t> mark_;
};

}  // namespace tensorhap::bridge
