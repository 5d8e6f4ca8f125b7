// The compliance blocks the solve uses, copied out of the bank once and kept while they are needed:
//   Slots   the distinct nodes that carry force (the nodes of the points), compact 0..num-1, with the dense
//           compliance among them, C_SS: block (a, b) = C(node of a, candidate of b), so that u_S = C_SS F_S;
//   Near    the touchable nodes the broad phase found near a tool, each with its row of blocks against the slots
//           (filled lazily, at most once per node and slot), so that its displacement is one small dense product.
// A block is read from the bank through a per-candidate index (stored node -> block, O(1)); the index buffers are
// pooled and remember their candidate, so a node that comes back costs nothing. Everything is preallocated for the
// model; every method is RT-safe. Private to rt/contact.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "tensorhap/rt/contact.h"

namespace tensorhap::rt::detail {

class Slots {
 public:
  static constexpr int kLd = 3 * kMaxSlots;  ///< leading dimension of C_SS
  explicit Slots(const ContactModel& model);
  ~Slots();
  Slots(const Slots&) = delete;
  Slots& operator=(const Slots&) = delete;

  int num = 0;
  std::array<std::uint32_t, kMaxSlots> node{};
  std::array<std::uint32_t, kMaxSlots> cand{};
  std::array<int, kMaxSlots> refs{};
  std::array<std::uint32_t, kMaxSlots> gen{};  ///< changes whenever slot s starts holding a (new) node
  std::array<double, kMaxSlots> sqrt_norm{};   ///< sqrt(||C_nn||_2) of the slot's node: the blocks' bound
  double* css = nullptr;                       ///< kLd x kLd, row-major

  /// The slot of stored node v (a candidate), adding it with refs 0 when it has none: its blocks against every
  /// slot are read from the bank (num reads). -1 when every slot is taken. *reads counts bank blocks read.
  int acquire(std::uint32_t v, double* reads) noexcept;
  int of_node(std::uint32_t v) const noexcept { return of_node_[v]; }
  /// Frees slot s (refs must be 0): the last slot moves into its place. Returns the slot that moved (its old
  /// index; == s when s was the last).
  int release(int s) noexcept;
  /// C(stored node k, candidate of slot s), 0 when pruned. O(1).
  bool block(int s, std::uint32_t k, double out[9]) const noexcept;
  void clear() noexcept;
  /// Becomes a copy of `o` (same model): what is in use only. Not for the RT thread (tests, replays).
  void assign(const Slots& o);

 private:
  const ContactModel& m_;
  std::vector<std::int16_t> of_node_;
  // Index buffers: kPool of them, each num_stored entries (-1: pruned); buf_cand_ the candidate a buffer holds.
  static constexpr int kPool = kMaxSlots + 24;
  std::vector<std::int32_t> index_;
  std::array<std::int64_t, kPool> buf_cand_{};
  std::array<std::uint64_t, kPool> buf_used_{};
  std::array<int, kMaxSlots> buf_of_{};
  std::array<bool, kPool> buf_busy_{};
  std::uint64_t clock_ = 0;
  std::uint32_t next_gen_ = 1;
  int take_buffer(std::uint32_t c) noexcept;
};

class Near {
 public:
  static constexpr int kLd = 3 * kMaxSlots;
  explicit Near(const ContactModel& model);
  ~Near();
  Near(const Near&) = delete;
  Near& operator=(const Near&) = delete;

  int num = 0;
  std::array<std::uint32_t, kMaxNearNodes> node{};
  // Per entry, as of its last exact evaluation: the displacement, how far outside every tool it was (m; < 0
  // inside), the cumulative force-change bound and the tools' cumulative travel then (see Solver::evaluate_near).
  std::array<Eigen::Vector3d, kMaxNearNodes> u{};
  std::array<double, kMaxNearNodes> slack{};
  std::array<double, kMaxNearNodes> prev_slack{};  ///< slack at the evaluation before (-inf: none)
  std::array<double, kMaxNearNodes> phi{};
  std::array<std::array<double, kMaxTools>, kMaxNearNodes> travel{};
  std::array<double, kMaxNearNodes> sqrt_norm{};
  std::array<std::uint32_t, kMaxNearNodes> mark{};  ///< the listing stamp that last kept it

  int of_node(std::uint32_t v) const noexcept { return of_node_[v]; }
  /// Adds node v (never evaluated yet: slack -inf); -1 when full.
  int add(std::uint32_t v) noexcept;
  /// Removes entry e (the last entry moves into its place, its blocks for the first used_cols / 3 slots with it).
  void remove(int e, int used_cols) noexcept;
  /// Slot `from` moved to `to` (Slots::release): move its column of blocks.
  void slot_moved(int from, int to, const Slots& slots) noexcept;
  /// u of entry e under the slot forces f (3 per slot): fills the blocks it lacks first. *reads counts bank reads.
  Eigen::Vector3d displacement(int e, const Slots& slots, const double* f, double* reads) noexcept;
  void clear() noexcept;
  /// Becomes a copy of `o` (same model): what is in use only. Not for the RT thread (tests, replays).
  void assign(const Near& o);

 private:
  const ContactModel& m_;
  std::vector<std::int16_t> of_node_;
  double* cns_ = nullptr;            // kMaxNearNodes x 3 rows x kLd
  std::vector<std::uint32_t> cgen_;  // kMaxNearNodes x kMaxSlots: the slot gen each block holds
};

}  // namespace tensorhap::rt::detail
