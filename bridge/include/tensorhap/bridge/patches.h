// The surface of a bank split into patches for LCM: contiguous ranges of the bank's triangles (stored in surface-BVH
// leaf order, so a range is a spatially coherent piece of the surface), each small enough that its
// tensorhap.surface_rest_t and tensorhap.surface_patch_t messages stay far below LCM 1.3.1's 64 kB fragmentation
// limit (docs/bridge.md). A vertex shared by two patches is listed in both. Not RT: allocates.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "tensorhap/bank/format.h"

namespace tensorhap::bridge {

struct Patch {
  std::uint32_t first_triangle = 0;  ///< range [first_triangle, first_triangle + triangles.size()) of the bank's
  std::vector<std::uint32_t> node;   ///< stored-node index of each patch vertex
  std::vector<std::array<std::int32_t, 3>> triangles;  ///< indices into `node`, bank winding
};

struct PatchLimits {
  std::size_t max_triangles = 256;  ///< per patch: smaller patches mean less to resend when a contact moves
  std::size_t max_bytes = 32768;    ///< encoded surface_rest_t of a patch, at most (the largest of its messages)
};

/// Encoded size of the surface_rest_t of a patch with `vertices` and `triangles` (exact: lcm-gen's layout, with the
/// 8-byte fingerprint). The surface_patch_t of the same patch is always smaller.
std::size_t rest_message_bytes(std::size_t vertices, std::size_t triangles) noexcept;
std::size_t patch_message_bytes(std::size_t vertices) noexcept;

/// Greedy split in triangle order: a patch ends before the triangle that would take it over either limit. Every
/// triangle is in exactly one patch, in order. Throws std::invalid_argument when a vertex index is out of range.
std::vector<Patch> make_patches(std::span<const bank::StoredNode> nodes, std::span<const bank::Triangle> triangles,
                                const PatchLimits& limits = {});

/// Where each stored node appears: for node k, entries [offset[k], offset[k+1]) of (patch, vertex) pairs.
struct NodePatches {
  std::vector<std::uint32_t> offset;
  std::vector<std::array<std::uint32_t, 2>> entry;
  std::span<const std::array<std::uint32_t, 2>> of(std::uint32_t k) const noexcept {
    return {entry.data() + offset[k], entry.data() + offset[k + 1]};
  }
};
NodePatches node_patches(std::size_t num_stored, std::span<const Patch> patches);

}  // namespace tensorhap::bridge
