#include "blocks.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>

#include "kernels.h"

namespace tensorhap::rt::detail {
namespace {

double* alloc_doubles(std::size_t n) {
  auto* p = static_cast<double*>(std::aligned_alloc(64, ((n * sizeof(double) + 63) / 64) * 64));
  if (!p) throw std::bad_alloc();
  std::fill(p, p + n, 0.0);
  return p;
}

}  // namespace

Slots::Slots(const ContactModel& model)
    : m_(model), of_node_(model.num_stored(), -1), index_(static_cast<std::size_t>(kPool) * model.num_stored(), -1) {
  css = alloc_doubles(static_cast<std::size_t>(kLd) * kLd);
  buf_cand_.fill(-1);
  buf_of_.fill(-1);
}

Slots::~Slots() { std::free(css); }

void Slots::assign(const Slots& o) {
  num = o.num;
  node = o.node, cand = o.cand, refs = o.refs, gen = o.gen, sqrt_norm = o.sqrt_norm;
  for (int r = 0; r < 3 * num; ++r)
    std::copy(o.css + static_cast<std::ptrdiff_t>(r) * kLd, o.css + static_cast<std::ptrdiff_t>(r) * kLd + 3 * num,
              css + static_cast<std::ptrdiff_t>(r) * kLd);
  of_node_ = o.of_node_;
  const std::size_t stored = m_.num_stored();
  for (int b = 0; b < kPool; ++b)  // the index buffers that hold a candidate (in use or cached)
    if (o.buf_cand_[static_cast<std::size_t>(b)] >= 0)
      std::copy(o.index_.begin() + static_cast<std::ptrdiff_t>(b * stored),
                o.index_.begin() + static_cast<std::ptrdiff_t>((b + 1) * stored),
                index_.begin() + static_cast<std::ptrdiff_t>(b * stored));
  buf_cand_ = o.buf_cand_, buf_used_ = o.buf_used_, buf_of_ = o.buf_of_, buf_busy_ = o.buf_busy_;
  clock_ = o.clock_, next_gen_ = o.next_gen_;
}

void Slots::clear() noexcept {
  for (int s = 0; s < num; ++s) {
    of_node_[node[static_cast<std::size_t>(s)]] = -1;
    buf_busy_[static_cast<std::size_t>(buf_of_[static_cast<std::size_t>(s)])] = false;
    buf_of_[static_cast<std::size_t>(s)] = -1;
    refs[static_cast<std::size_t>(s)] = 0;
  }
  num = 0;
}

int Slots::take_buffer(std::uint32_t c) noexcept {
  // A free buffer that already indexes c, else the one unused the longest (its old entries are cleared).
  int best = -1;
  for (int b = 0; b < kPool; ++b) {
    const auto bi = static_cast<std::size_t>(b);
    if (buf_busy_[bi]) continue;
    if (buf_cand_[bi] == static_cast<std::int64_t>(c)) {
      best = b;
      break;
    }
    if (best < 0 || buf_used_[bi] < buf_used_[static_cast<std::size_t>(best)]) best = b;
  }
  const auto bi = static_cast<std::size_t>(best);
  std::int32_t* idx = index_.data() + bi * m_.num_stored();
  const auto bn = m_.bank().block_node();
  if (buf_cand_[bi] != static_cast<std::int64_t>(c)) {
    if (buf_cand_[bi] >= 0) {
      const bank::Candidate& old = m_.bank().candidates()[static_cast<std::size_t>(buf_cand_[bi])];
      for (std::uint64_t b = old.first_block; b < old.first_block + old.num_blocks; ++b) idx[bn[b]] = -1;
    }
    const bank::Candidate& cd = m_.bank().candidates()[c];
    for (std::uint64_t b = cd.first_block; b < cd.first_block + cd.num_blocks; ++b)
      idx[bn[b]] = static_cast<std::int32_t>(b);
    buf_cand_[bi] = c;
  }
  buf_busy_[bi] = true;
  buf_used_[bi] = ++clock_;
  return best;
}

bool Slots::block(int s, std::uint32_t k, double out[9]) const noexcept {
  const std::int32_t b = index_[static_cast<std::size_t>(buf_of_[static_cast<std::size_t>(s)]) * m_.num_stored() + k];
  if (b < 0) {
    std::fill(out, out + 9, 0.0);
    return false;
  }
  m_.bank().block(static_cast<std::uint64_t>(b), out);
  return true;
}

int Slots::acquire(std::uint32_t v, double* reads) noexcept {
  if (of_node_[v] >= 0) return of_node_[v];
  if (num >= kMaxSlots) return -1;
  const int s = num++;
  const auto si = static_cast<std::size_t>(s);
  const auto c = static_cast<std::uint32_t>(m_.candidate(v));
  node[si] = v;
  cand[si] = c;
  refs[si] = 0;
  gen[si] = next_gen_++;
  const bank::Candidate& cd = m_.bank().candidates()[c];
  sqrt_norm[si] = std::sqrt(cd.c_nn_norm);
  buf_of_[si] = take_buffer(c);
  of_node_[v] = static_cast<std::int16_t>(s);
  // C(s, s) = C_nn in float64; C(s, b) = C(v, cand b) from b's index, C(b, s) its transpose (Maxwell-Betti: the
  // system stays symmetric whatever the bank's rounding).
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) css[(3 * s + i) * kLd + 3 * s + j] = cd.c_nn[3 * i + j];
  for (int b = 0; b < s; ++b) {
    double blk[9];
    block(b, v, blk);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        css[(3 * s + i) * kLd + 3 * b + j] = blk[3 * i + j];
        css[(3 * b + j) * kLd + 3 * s + i] = blk[3 * i + j];
      }
  }
  *reads += s;
  return s;
}

int Slots::release(int s) noexcept {
  const auto si = static_cast<std::size_t>(s);
  of_node_[node[si]] = -1;
  buf_busy_[static_cast<std::size_t>(buf_of_[si])] = false;
  const int last = --num;
  if (s == last) {
    buf_of_[si] = -1;
    return s;
  }
  const auto li = static_cast<std::size_t>(last);
  node[si] = node[li], cand[si] = cand[li], refs[si] = refs[li], gen[si] = gen[li];
  sqrt_norm[si] = sqrt_norm[li], buf_of_[si] = buf_of_[li];
  buf_of_[li] = -1;
  of_node_[node[si]] = static_cast<std::int16_t>(s);
  // Row and column blocks of `last` into `s` (3 rows, then 3 columns over the remaining slots).
  for (int i = 0; i < 3; ++i) {
    const double* from = css + (3 * last + i) * kLd;
    double* to = css + (3 * s + i) * kLd;
    std::copy(from, from + 3 * num, to);
  }
  for (int r = 0; r < 3 * num; ++r)
    for (int j = 0; j < 3; ++j) css[r * kLd + 3 * s + j] = css[r * kLd + 3 * last + j];
  // The diagonal block was copied with the row (columns 3 last.. are beyond 3 num now): restore it.
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) css[(3 * s + i) * kLd + 3 * s + j] = css[(3 * last + i) * kLd + 3 * last + j];
  return last;
}

Near::Near(const ContactModel& model) : m_(model), of_node_(model.num_stored(), -1) {
  cns_ = alloc_doubles(static_cast<std::size_t>(kMaxNearNodes) * 3 * kLd);
  cgen_.assign(static_cast<std::size_t>(kMaxNearNodes) * kMaxSlots, 0u);
}

Near::~Near() { std::free(cns_); }

void Near::assign(const Near& o) {
  num = o.num;
  node = o.node, u = o.u, slack = o.slack, prev_slack = o.prev_slack, phi = o.phi, travel = o.travel;
  sqrt_norm = o.sqrt_norm, mark = o.mark;
  of_node_ = o.of_node_;
  const std::size_t rows = static_cast<std::size_t>(num) * 3 * kLd;
  std::copy(o.cns_, o.cns_ + rows, cns_);
  std::copy(o.cgen_.begin(), o.cgen_.begin() + static_cast<std::ptrdiff_t>(num) * kMaxSlots, cgen_.begin());
}

void Near::clear() noexcept {
  for (int e = 0; e < num; ++e) of_node_[node[static_cast<std::size_t>(e)]] = -1;
  num = 0;
}

int Near::add(std::uint32_t v) noexcept {
  if (of_node_[v] >= 0) return of_node_[v];
  if (num >= kMaxNearNodes) return -1;
  const int e = num++;
  const auto ei = static_cast<std::size_t>(e);
  node[ei] = v;
  of_node_[v] = static_cast<std::int16_t>(e);
  u[ei].setZero();
  slack[ei] = prev_slack[ei] = -std::numeric_limits<double>::infinity();
  phi[ei] = 0;
  travel[ei].fill(0.0);
  sqrt_norm[ei] = std::sqrt(m_.bank().candidates()[static_cast<std::size_t>(m_.candidate(v))].c_nn_norm);
  std::fill(cgen_.begin() + static_cast<std::ptrdiff_t>(ei * kMaxSlots),
            cgen_.begin() + static_cast<std::ptrdiff_t>((ei + 1) * kMaxSlots), 0u);
  return e;
}

void Near::remove(int e, int used_cols) noexcept {
  const auto ei = static_cast<std::size_t>(e);
  of_node_[node[ei]] = -1;
  const int last = --num;
  if (e == last) return;
  const auto li = static_cast<std::size_t>(last);
  node[ei] = node[li], u[ei] = u[li], slack[ei] = slack[li], prev_slack[ei] = prev_slack[li], phi[ei] = phi[li],
  travel[ei] = travel[li];
  sqrt_norm[ei] = sqrt_norm[li], mark[ei] = mark[li];
  of_node_[node[ei]] = static_cast<std::int16_t>(e);
  for (std::size_t r = 0; r < 3; ++r)  // the columns of the slots in use (the others hold no valid block)
    std::copy(cns_ + (li * 3 + r) * kLd, cns_ + (li * 3 + r) * kLd + used_cols, cns_ + (ei * 3 + r) * kLd);
  std::copy(cgen_.begin() + static_cast<std::ptrdiff_t>(li * kMaxSlots),
            cgen_.begin() + static_cast<std::ptrdiff_t>((li + 1) * kMaxSlots),
            cgen_.begin() + static_cast<std::ptrdiff_t>(ei * kMaxSlots));
}

void Near::slot_moved(int from, int to, const Slots& slots) noexcept {
  for (int e = 0; e < num; ++e) {
    const auto ei = static_cast<std::size_t>(e);
    double* rows = cns_ + ei * 3 * kLd;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) rows[i * kLd + 3 * to + j] = rows[i * kLd + 3 * from + j];
    std::uint32_t* g = cgen_.data() + ei * kMaxSlots;
    // Valid only if it held the moved node's blocks (the gen travels with the node).
    g[to] = g[from] == slots.gen[static_cast<std::size_t>(to)] ? g[from] : 0u;
  }
}

Eigen::Vector3d Near::displacement(int e, const Slots& slots, const double* f, double* reads) noexcept {
  const auto ei = static_cast<std::size_t>(e);
  double* rows = cns_ + ei * 3 * kLd;
  std::uint32_t* g = cgen_.data() + ei * kMaxSlots;
  const std::uint32_t k = node[ei];
  for (int s = 0; s < slots.num; ++s) {
    if (g[s] == slots.gen[static_cast<std::size_t>(s)]) continue;
    double blk[9];
    slots.block(s, k, blk);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) rows[i * kLd + 3 * s + j] = blk[3 * i + j];
    g[s] = slots.gen[static_cast<std::size_t>(s)];
    *reads += 1;
  }
  double out[3];
  gemv(rows, kLd, 3, 3 * slots.num, f, out);
  return {out[0], out[1], out[2]};
}

}  // namespace tensorhap::rt::detail
