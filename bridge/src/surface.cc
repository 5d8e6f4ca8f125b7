#include "tensorhap/bridge/surface.h"

#include <algorithm>
#include <cmath>

namespace tensorhap::bridge {

Deformer::Deformer(const bank::Bank& bank)
    : bank_(bank), u_(3 * bank.nodes().size(), 0.0), mark_(bank.nodes().size(), 0) {}

void Deformer::compute(const rt::ContactSample& contacts) {
  for (std::uint32_t k : moved_) {
    u_[3 * k] = u_[3 * k + 1] = u_[3 * k + 2] = 0;
    mark_[k] = 0;
  }
  moved_.clear();
  const auto nodes = bank_.nodes();
  const auto cands = bank_.candidates();
  const auto block_node = bank_.block_node();
  const int n = std::clamp(contacts.num_nodes, 0, rt::kMaxSlots);
  for (int j = 0; j < n; ++j) {
    const std::uint32_t s = contacts.node[j];
    if (s >= nodes.size() || nodes[s].candidate < 0) continue;
    const bank::Candidate& c = cands[static_cast<std::size_t>(nodes[s].candidate)];
    const double* f = contacts.force_N[j];
    for (std::uint64_t b = c.first_block; b < c.first_block + c.num_blocks; ++b) {
      double m[9];
      bank_.block(b, m);
      const std::uint32_t k = block_node[b];
      double* u = &u_[3 * static_cast<std::size_t>(k)];
      for (int r = 0; r < 3; ++r) u[r] += m[3 * r] * f[0] + m[3 * r + 1] * f[1] + m[3 * r + 2] * f[2];
      if (!mark_[k]) {
        mark_[k] = 1;
        moved_.push_back(k);
      }
    }
  }
}

PatchTracker::PatchTracker(std::span<const Patch> patches, std::size_t num_stored, double tolerance_m)
    : patches_(patches),
      node_patches_(node_patches(num_stored, patches)),
      tolerance_m_(tolerance_m),
      sent_(patches.size()),
      mark_(patches.size(), 0) {}

void PatchTracker::reset() {
  for (auto& s : sent_) s.clear();
}

std::vector<PatchTracker::Update> PatchTracker::update(const Deformer& d) {
  // Patches to look at: those with a vertex the contact can move, and those not at rest as last sent.
  candidates_.clear();
  auto add = [&](std::uint32_t p) {
    if (!mark_[p]) {
      mark_[p] = 1;
      candidates_.push_back(p);
    }
  };
  for (std::uint32_t k : d.moved())
    for (const auto& e : node_patches_.of(k)) add(e[0]);
  for (std::uint32_t p = 0; p < sent_.size(); ++p)
    if (!sent_[p].empty()) add(p);
  std::sort(candidates_.begin(), candidates_.end());

  std::vector<Update> out;
  const float tol = static_cast<float>(tolerance_m_);
  for (std::uint32_t p : candidates_) {
    mark_[p] = 0;
    const Patch& patch = patches_[p];
    Update up{p, std::vector<float>(3 * patch.node.size()), 0.0f};
    float max2 = 0;
    for (std::size_t v = 0; v < patch.node.size(); ++v) {
      const double* u = d.u(patch.node[v]);
      float n2 = 0;
      for (int i = 0; i < 3; ++i) {
        up.displacement[3 * v + static_cast<std::size_t>(i)] = static_cast<float>(u[i]);
        n2 += static_cast<float>(u[i] * u[i]);
      }
      max2 = std::max(max2, n2);
    }
    up.max_displacement_m = std::sqrt(max2);
    std::vector<float>& last = sent_[p];
    const bool at_rest = up.max_displacement_m <= tol;
    bool send;
    if (last.empty()) {
      send = !at_rest;  // was at rest: send once it visibly moves
    } else if (at_rest) {
      send = true;  // back to rest: one update with zeros, then nothing
      std::fill(up.displacement.begin(), up.displacement.end(), 0.0f);
      up.max_displacement_m = 0;
    } else {
      float change = 0;
      for (std::size_t i = 0; i < last.size(); ++i) change = std::max(change, std::fabs(up.displacement[i] - last[i]));
      send = change > tol;
    }
    if (!send) continue;
    if (at_rest)
      last.clear();
    else
      last = up.displacement;
    out.push_back(std::move(up));
  }
  return out;
}

}  // namespace tensorhap::bridge
