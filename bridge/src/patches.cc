#include "tensorhap/bridge/patches.h"

#include <stdexcept>
#include <string>
#include <unordered_map>

namespace tensorhap::bridge {

std::size_t rest_message_bytes(std::size_t vertices, std::size_t triangles) noexcept {
  // fingerprint 8; utime, generation 8+8; load_seq, patch, num_patches, num_vertices 4 each; node 4 per vertex;
  // position 12 per vertex; num_triangles 4; triangle 12 each.
  return 8 + 16 + 16 + 16 * vertices + 4 + 12 * triangles;
}

std::size_t patch_message_bytes(std::size_t vertices) noexcept {
  // fingerprint 8; utime, generation 8+8; load_seq 4; tick 8; patch, num_vertices 4+4; 12 per vertex; max 4.
  return 8 + 16 + 4 + 8 + 8 + 12 * vertices + 4;
}

std::vector<Patch> make_patches(std::span<const bank::StoredNode> nodes, std::span<const bank::Triangle> triangles,
                                const PatchLimits& limits) {
  std::vector<Patch> out;
  std::unordered_map<std::uint32_t, std::int32_t> local;  // stored node -> vertex of the current patch
  Patch cur;
  auto flush = [&] {
    if (cur.triangles.empty()) return;
    out.push_back(std::move(cur));
    cur = Patch{};
    local.clear();
  };
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const bank::Triangle& tri = triangles[t];
    std::size_t fresh = 0;
    for (std::uint32_t v : tri.v) {
      if (v >= nodes.size())
        throw std::invalid_argument("triangle " + std::to_string(t) + ": vertex " + std::to_string(v) +
                                    " out of range (" + std::to_string(nodes.size()) + " stored nodes)");
      fresh += local.count(v) == 0 ? 1 : 0;
    }
    if (!cur.triangles.empty() &&
        (cur.triangles.size() + 1 > limits.max_triangles ||
         rest_message_bytes(cur.node.size() + fresh, cur.triangles.size() + 1) > limits.max_bytes))
      flush();
    if (cur.triangles.empty()) cur.first_triangle = static_cast<std::uint32_t>(t);
    std::array<std::int32_t, 3> idx{};
    for (int i = 0; i < 3; ++i) {
      const std::uint32_t v = tri.v[i];
      auto [it, inserted] = local.emplace(v, static_cast<std::int32_t>(cur.node.size()));
      if (inserted) cur.node.push_back(v);
      idx[static_cast<std::size_t>(i)] = it->second;
    }
    cur.triangles.push_back(idx);
  }
  flush();
  return out;
}

NodePatches node_patches(std::size_t num_stored, std::span<const Patch> patches) {
  NodePatches np;
  np.offset.assign(num_stored + 1, 0);
  for (const Patch& p : patches)
    for (std::uint32_t k : p.node) ++np.offset[k + 1];
  for (std::size_t k = 0; k < num_stored; ++k) np.offset[k + 1] += np.offset[k];
  np.entry.resize(np.offset[num_stored]);
  std::vector<std::uint32_t> fill(np.offset.begin(), np.offset.end() - 1);
  for (std::size_t p = 0; p < patches.size(); ++p)
    for (std::size_t v = 0; v < patches[p].node.size(); ++v) {
      const std::uint32_t k = patches[p].node[v];
      np.entry[fill[k]++] = {static_cast<std::uint32_t>(p), static_cast<std::uint32_t>(v)};
    }
  return np;
}

}  // namespace tensorhap::bridge
