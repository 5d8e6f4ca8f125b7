// The broad phase: per tool, the surface triangles near its core (the bank's BVH, queried with a skin so that the
// next ticks reuse the answer while the tool stays inside it: a Verlet list) and their touchable nodes, each once.
// Preallocated; RT-safe. Private to rt/contact.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "geometry.h"
#include "tensorhap/rt/contact.h"

namespace tensorhap::rt::detail {

class BroadPhase {
 public:
  explicit BroadPhase(const ContactModel& model);

  /// Makes tool t's lists cover everything within `reach` of its core: reuses the last query while the core stays
  /// inside it, else queries again with a skin (half a radius, at most 1 mm). Returns true when it queried;
  /// *truncated when a list overflowed (that query is then never reused).
  bool update(int t, const Core& c, double reach, bool* truncated) noexcept;
  /// Forgets tool t's lists (it is away).
  void drop(int t) noexcept;
  void clear() noexcept;
  /// Becomes a copy of `o` (same model). Not for the RT thread (tests, replays).
  void assign(const BroadPhase& o);

  int num_triangles(int t) const noexcept { return num_tri_[static_cast<std::size_t>(t)]; }
  const std::uint32_t* triangles(int t) const noexcept {
    return tri_.data() + static_cast<std::size_t>(t) * kMaxNearTriangles;
  }
  int num_nodes(int t) const noexcept { return num_nodes_[static_cast<std::size_t>(t)]; }
  const std::uint32_t* nodes(int t) const noexcept {
    return nodes_.data() + static_cast<std::size_t>(t) * kMaxNearNodes;
  }
  double queries = 0;  ///< BVH queries made (cumulative)

 private:
  const ContactModel& m_;
  std::array<int, kMaxTools> num_tri_{}, num_nodes_{};
  std::array<std::uint32_t, kMaxTools * kMaxNearTriangles> tri_{};
  std::array<std::uint32_t, kMaxTools * kMaxNearNodes> nodes_{};
  std::array<V3, kMaxTools> qa_{}, qb_{};
  std::array<double, kMaxTools> qr_{};
  std::vector<std::uint32_t> qmark_;
  std::uint32_t qstamp_ = 0;
};

}  // namespace tensorhap::rt::detail
