// Pruning rules shared by the builder (which prunes while it solves) and the threshold sweep (which prunes a
// threshold-0 bank after the fact), and the error report both print.
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>

#include "tensorhap/builder/builder.h"

namespace tensorhap::builder {

double spectral_norm3(const double c[9]) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = c[i];
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(m.transpose() * m, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(0.0, es.eigenvalues()[2]));
}

bool keep_block(const double c[9], double limit) {
  double fro2 = 0;
  for (int i = 0; i < 9; ++i) fro2 += c[i] * c[i];
  if (limit <= 0) return fro2 > 0;  // threshold 0: drop only exact zeros
  const double fro = std::sqrt(fro2);
  if (fro < limit) return false;                   // ||C||_2 <= ||C||_F
  if (fro >= limit * std::sqrt(3.0)) return true;  // ||C||_2 >= ||C||_F / sqrt(3)
  return spectral_norm3(c) >= limit;
}

std::uint64_t close_symmetric(bank::BankData& d) {
  // Each column is pruned against its own ||C_nn||, so near a stiff region C_kn can be dropped from n's list
  // while C_nk survives in k's. Maxwell-Betti gives the missing block for free (C_kn = C_nk^T): restore it, so a
  // pair of candidates is kept when either test keeps it and the contact matrix C_SS stays symmetric.
  const std::size_t nc = d.candidates.size();
  std::vector<std::vector<std::pair<std::uint32_t, std::array<double, 9>>>> add(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    const auto& cand = d.candidates[c];
    for (std::uint64_t b = cand.first_block; b < cand.first_block + cand.num_blocks; ++b) {
      const std::int32_t other = d.nodes[d.block_node[b]].candidate;
      if (other < 0 || static_cast<std::size_t>(other) == c) continue;
      const auto& oc = d.candidates[static_cast<std::size_t>(other)];
      const auto first = d.block_node.begin() + static_cast<std::ptrdiff_t>(oc.first_block);
      if (std::binary_search(first, first + oc.num_blocks, cand.stored_index)) continue;
      std::array<double, 9> t{};
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          t[static_cast<std::size_t>(3 * i + j)] = d.blocks[9 * b + static_cast<std::uint64_t>(3 * j + i)];
      add[static_cast<std::size_t>(other)].emplace_back(cand.stored_index, t);
    }
  }
  std::uint64_t added = 0;
  for (const auto& a : add) added += a.size();
  if (added == 0) return 0;
  std::vector<std::uint32_t> nodes;
  std::vector<double> blocks;
  nodes.reserve(d.block_node.size() + added);
  blocks.reserve(d.blocks.size() + 9 * added);
  for (std::size_t c = 0; c < nc; ++c) {
    auto& cand = d.candidates[c];
    auto& extra = add[c];
    std::sort(extra.begin(), extra.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    const std::uint64_t first = nodes.size();
    std::uint64_t i = cand.first_block;
    const std::uint64_t end = cand.first_block + cand.num_blocks;
    std::size_t j = 0;
    while (i < end || j < extra.size()) {
      if (j == extra.size() || (i < end && d.block_node[i] < extra[j].first)) {
        nodes.push_back(d.block_node[i]);
        blocks.insert(blocks.end(), d.blocks.begin() + static_cast<std::ptrdiff_t>(9 * i),
                      d.blocks.begin() + static_cast<std::ptrdiff_t>(9 * i + 9));
        ++i;
      } else {
        nodes.push_back(extra[j].first);
        blocks.insert(blocks.end(), extra[j].second.begin(), extra[j].second.end());
        ++j;
      }
    }
    cand.first_block = first;
    cand.num_blocks = static_cast<std::uint32_t>(nodes.size() - first);
  }
  d.block_node = std::move(nodes);
  d.blocks = std::move(blocks);
  return added;
}

bank::BankData prune_bank(const bank::BankData& full, double threshold) {
  bank::BankData d = full;
  d.threshold = threshold;
  d.block_node.clear();
  d.blocks.clear();
  for (auto& cand : d.candidates) {
    const double limit = threshold * cand.c_nn_norm;
    const std::uint64_t first = d.block_node.size();
    for (std::uint64_t b = cand.first_block; b < cand.first_block + cand.num_blocks; ++b) {
      const double* c = &full.blocks[9 * b];
      if (full.block_node[b] == cand.stored_index || keep_block(c, limit)) {
        d.block_node.push_back(full.block_node[b]);
        d.blocks.insert(d.blocks.end(), c, c + 9);
      }
    }
    cand.first_block = first;
    cand.num_blocks = static_cast<std::uint32_t>(d.block_node.size() - first);
  }
  close_symmetric(d);
  return d;
}

PruningError pruning_error(const BankRef& reference, const BankRef& bank, const std::vector<ContactSet>& samples) {
  PruningError e;
  double f2 = 0, rms2 = 0;
  std::size_t moving = 0;
  for (const auto& s : samples) {
    const Response exact = bank_response(reference, s, true);
    const Response got = bank_response(bank, s, true);
    const ResponseError r = compare(got, exact);
    e.disp_max = std::max(e.disp_max, r.disp_max);
    e.disp_rms_worst = std::max(e.disp_rms_worst, r.disp_rms);
    e.disp_l2 = std::max(e.disp_l2, r.disp_l2);
    e.force_max = std::max(e.force_max, r.force_total);
    e.force_nodes_max = std::max(e.force_nodes_max, r.force);
    f2 += r.force_total * r.force_total;
    rms2 += r.disp_rms * r.disp_rms * static_cast<double>(r.moving);
    moving += r.moving;
  }
  e.samples = static_cast<int>(samples.size());
  if (!samples.empty()) e.force_rms = std::sqrt(f2 / static_cast<double>(samples.size()));
  if (moving) e.disp_rms = std::sqrt(rms2 / static_cast<double>(moving));
  return e;
}

}  // namespace tensorhap::builder
