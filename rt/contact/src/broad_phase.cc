#include "broad_phase.h"

#include <algorithm>

namespace tensorhap::rt::detail {

BroadPhase::BroadPhase(const ContactModel& model) : m_(model), qmark_(model.num_stored(), 0u) { qr_.fill(-1.0); }

void BroadPhase::assign(const BroadPhase& o) {
  queries = o.queries;
  num_tri_ = o.num_tri_, num_nodes_ = o.num_nodes_, tri_ = o.tri_, nodes_ = o.nodes_;
  qa_ = o.qa_, qb_ = o.qb_, qr_ = o.qr_, qmark_ = o.qmark_, qstamp_ = o.qstamp_;
}

void BroadPhase::drop(int t) noexcept {
  const auto ti = static_cast<std::size_t>(t);
  num_tri_[ti] = num_nodes_[ti] = 0;
  qr_[ti] = -1;
}

void BroadPhase::clear() noexcept {
  for (int t = 0; t < kMaxTools; ++t) drop(t);
}

bool BroadPhase::update(int t, const Core& c, double reach, bool* truncated) noexcept {
  const auto ti = static_cast<std::size_t>(t);
  const double drift = std::max((c.a - qa_[ti]).norm(), (c.b - qb_[ti]).norm());
  if (qr_[ti] >= 0 && drift + reach <= qr_[ti]) return false;
  const double qr = reach + std::min(0.5 * c.r, 1e-3);
  qr_[ti] = qr;
  qa_[ti] = c.a;
  qb_[ti] = c.b;
  ++queries;
  std::span<std::uint32_t> out(tri_.data() + ti * kMaxNearTriangles, kMaxNearTriangles);
  std::size_t n = m_.triangles_near(c.a, c.b, qr, out);
  if (n > out.size()) {
    *truncated = true;
    n = out.size();
    qr_[ti] = -1;  // truncated: never reuse it
  }
  // Only triangles with a touchable node matter (the others can carry no force, and no node of theirs is watched).
  std::size_t kept = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const bank::Triangle& tr = m_.triangle(out[i]);
    if (m_.candidate(tr.v[0]) >= 0 || m_.candidate(tr.v[1]) >= 0 || m_.candidate(tr.v[2]) >= 0) out[kept++] = out[i];
  }
  n = kept;
  num_tri_[ti] = static_cast<int>(n);
  if (++qstamp_ == 0) {
    std::fill(qmark_.begin(), qmark_.end(), 0u);
    qstamp_ = 1;
  }
  std::uint32_t* nodes = nodes_.data() + ti * kMaxNearNodes;
  int nn = 0;
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t v : m_.triangle(out[i]).v) {
      if (qmark_[v] == qstamp_ || m_.candidate(v) < 0) continue;
      qmark_[v] = qstamp_;
      if (nn >= kMaxNearNodes) {
        *truncated = true;
        qr_[ti] = -1;
        break;
      }
      nodes[nn++] = v;
    }
  num_nodes_[ti] = nn;
  return true;
}

}  // namespace tensorhap::rt::detail
