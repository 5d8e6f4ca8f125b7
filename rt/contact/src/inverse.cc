#include "inverse.h"

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>

#include "kernels.h"

namespace tensorhap::rt::detail {
namespace {
constexpr std::size_t kSq = static_cast<std::size_t>(Inverse::kLd) * Inverse::kLd;
}

Inverse::Inverse() {
  // One block: m, aux, then the bordering scratch; 64-byte aligned for the kernels' vector loads.
  const std::size_t doubles = 2 * kSq + 3 * static_cast<std::size_t>(kLd) * 3;
  buf_ = static_cast<double*>(std::aligned_alloc(64, ((doubles * sizeof(double) + 63) / 64) * 64));
  piv_ = static_cast<int*>(std::malloc(sizeof(int) * kLd));
  if (!buf_ || !piv_) throw std::bad_alloc();
  std::fill(buf_, buf_ + doubles, 0.0);
  m = buf_;
  aux = buf_ + kSq;
  mb_ = aux + kSq;
  cm_ = mb_ + 3 * kLd;
  u_ = cm_ + 3 * kLd;
}

Inverse::~Inverse() {
  std::free(buf_);
  std::free(piv_);
}

void Inverse::assign(const Inverse& o) {
  n = o.n;
  for (int r = 0; r < n; ++r)
    std::copy(o.m + static_cast<std::ptrdiff_t>(r) * kLd, o.m + static_cast<std::ptrdiff_t>(r) * kLd + n,
              m + static_cast<std::ptrdiff_t>(r) * kLd);
}

bool Inverse::append(const double* b, const double* c, const double* d, int k, double* info) noexcept {
  using M3 = Eigen::Matrix3d;
  for (int j = 0; j < k; ++j) gemv(m, kLd, n, n, b + j * kLd, mb_ + j * kLd);
  for (int i = 0; i < k; ++i) gemv_t(m, kLd, n, n, c + i * kLd, cm_ + i * kLd);
  M3 s = M3::Identity();
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) {
      double v = d[3 * i + j];
      const double* ci = c + i * kLd;
      const double* mbj = mb_ + j * kLd;
      for (int r = 0; r < n; ++r) v -= ci[r] * mbj[r];
      s(i, j) = v;
    }
  double ratio = 1;
  for (int i = 0; i < k; ++i) {
    const double di = d[3 * i + i];
    ratio = std::min(ratio, di != 0 ? s(i, i) / di : 0.0);
  }
  // New rows that repeat each other (not only the old ones) show in S's pivots, not its diagonal: S scaled by its
  // diagonals' magnitude, d^-1/2 S d^-1/2, must keep every pivot of a full-pivoting LU above rounding level.
  {
    using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3>;  // fixed storage: no allocation
    Small sm = s.topLeftCorner(k, k);
    if (!sm.allFinite()) return false;
    for (int i = 0; i < k; ++i)
      for (int j = 0; j < k; ++j) {
        const double di = std::fabs(d[3 * i + i]), dj = std::fabs(d[3 * j + j]);
        if (!(di > 0 && dj > 0)) return false;
        sm(i, j) /= std::sqrt(di * dj);
      }
    const Eigen::FullPivLU<Small> lu(sm);
    for (int i = 0; i < k; ++i)
      if (!(std::fabs(lu.matrixLU()(i, i)) > 1e-12)) return false;
  }
  // S^-1 (k <= 3): Gauss-Jordan on a copy; a zero or non-finite pivot means the rows repeat the others.
  double sk[9];
  int piv[3];
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) sk[3 * i + j] = s(i, j);
  if (!invert(sk, 3, k, piv)) return false;
  M3 si = M3::Identity();
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) si(i, j) = sk[3 * i + j];
  if (!si.allFinite()) return false;
  *info = ratio;
  // T = S^-1 C M (k x n), written straight into the new bottom rows (negated: they are -T).
  for (int i = 0; i < k; ++i) {
    double* row = m + static_cast<std::ptrdiff_t>(n + i) * kLd;
    for (int r = 0; r < n; ++r) {
      double t = 0;
      for (int q = 0; q < k; ++q) t += si(i, q) * cm_[q * kLd + r];
      row[r] = -t;
    }
  }
  // M += (M B) T  ==  M -= (M B) (-T): the rank-k update of the old block.
  for (int r = 0; r < n; ++r)
    for (int q = 0; q < k; ++q) u_[3 * r + q] = mb_[q * kLd + r];
  rank_sub(m, kLd, n, n, u_, 3, m + static_cast<std::ptrdiff_t>(n) * kLd, kLd, k);
  // New columns: -(M B) S^-1; corner: S^-1.
  for (int r = 0; r < n; ++r)
    for (int j = 0; j < k; ++j) {
      double t = 0;
      for (int q = 0; q < k; ++q) t += mb_[q * kLd + r] * si(q, j);
      m[static_cast<std::ptrdiff_t>(r) * kLd + n + j] = -t;
    }
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) m[static_cast<std::ptrdiff_t>(n + i) * kLd + n + j] = si(i, j);
  n += k;
  return true;
}

void Inverse::move(int from, int to) noexcept {
  double* rf = m + static_cast<std::ptrdiff_t>(from) * kLd;
  double* rt = m + static_cast<std::ptrdiff_t>(to) * kLd;
  std::copy(rf, rf + n, rt);
  for (int r = 0; r < n; ++r)
    m[static_cast<std::ptrdiff_t>(r) * kLd + to] = m[static_cast<std::ptrdiff_t>(r) * kLd + from];
}

int Inverse::remove(const int* rows, int k, int* moved_from, int* moved_to) noexcept {
  // M_QQ -= M_QP (M_PP)^-1 M_PQ over the whole matrix (the P rows and columns are discarded afterwards).
  double mpp[9];
  int piv[3];
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) mpp[3 * i + j] = m[static_cast<std::ptrdiff_t>(rows[i]) * kLd + rows[j]];
  bool ok = invert(mpp, 3, k, piv);
  Eigen::Matrix3d q = Eigen::Matrix3d::Zero();
  for (int i = 0; i < k && ok; ++i)
    for (int j = 0; j < k; ++j) q(i, j) = mpp[3 * i + j];
  if (ok && q.allFinite()) {
    // X = Q M_P: (k x n) into cm_; U = M[:, P] into u_.
    for (int i = 0; i < k; ++i)
      for (int c = 0; c < n; ++c) {
        double t = 0;
        for (int p = 0; p < k; ++p) t += q(i, p) * m[static_cast<std::ptrdiff_t>(rows[p]) * kLd + c];
        cm_[i * kLd + c] = t;
      }
    for (int r = 0; r < n; ++r)
      for (int p = 0; p < k; ++p) u_[3 * r + p] = m[static_cast<std::ptrdiff_t>(r) * kLd + rows[p]];
    rank_sub(m, kLd, n, n, u_, 3, cm_, kLd, k);
  }
  // (If M_PP was singular the rows carried no information about the others: dropping them is all there is.)
  const int keep = n - k;
  auto in_p = [&](int r) {
    for (int i = 0; i < k; ++i)
      if (rows[i] == r) return true;
    return false;
  };
  int moved = 0, src = n - 1;
  for (int i = 0; i < k; ++i) {
    // Holes below `keep`, in any order: fill each from the highest row that stays.
    int hole = rows[i];
    if (hole >= keep) continue;
    while (src >= keep && in_p(src)) --src;
    move(src, hole);
    moved_from[moved] = src, moved_to[moved] = hole, ++moved;
    --src;
  }
  n = keep;
  return moved;
}

void Inverse::apply(const double* x, double* y) const noexcept { gemv(m, kLd, n, n, x, y); }

bool Inverse::refresh() noexcept {
  if (!invert(aux, kLd, n, piv_)) return false;
  std::swap(m, aux);
  return true;
}

}  // namespace tensorhap::rt::detail
