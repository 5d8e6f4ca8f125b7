// Small dense solves for the contact system, in place on row-major storage with a fixed leading dimension.
// No allocation, no exceptions. Private to rt/contact.
#pragma once

#include <cmath>
#include <cstddef>
#include <utility>

namespace tensorhap::rt::detail {

/// In-place Cholesky LL^T of the symmetric n x n matrix a (lower triangle used, row-major: rows are contiguous, so
/// every inner loop is a dot product of two contiguous rows). Returns false when a pivot is not positive.
/// min_ratio gets the smallest pivot^2 / original diagonal (a conditioning indicator).
inline bool cholesky_factor(double* a, int n, int ld, double* min_ratio) noexcept {
  double worst = 1;
  for (int j = 0; j < n; ++j) {
    double* rj = a + static_cast<std::ptrdiff_t>(j) * ld;
    const double diag0 = rj[j];
    double d = diag0;
    for (int k = 0; k < j; ++k) d -= rj[k] * rj[k];
    if (!(d > 0) || !std::isfinite(d)) return false;
    if (diag0 > 0) worst = std::fmin(worst, d / diag0);
    const double l = std::sqrt(d);
    rj[j] = l;
    const double inv = 1 / l;
    for (int i = j + 1; i < n; ++i) {
      double* ri = a + static_cast<std::ptrdiff_t>(i) * ld;
      double s = ri[j];
      for (int k = 0; k < j; ++k) s -= ri[k] * rj[k];
      ri[j] = s * inv;
    }
  }
  *min_ratio = worst;
  return true;
}

/// Row-wise (Cholesky-Banachiewicz) L L^T of the symmetric n x n matrix a, resuming at row `from`: rows < from
/// already hold the factor of the leading from x from block (which depends on nothing else), rows >= from hold the
/// lower triangle of a. So a system that grew by a few rows, or lost rows after its first `from`, costs only the
/// rows that changed. Returns false when a pivot is not positive; min_ratio as in cholesky_factor (new rows only).
inline bool cholesky_factor_from(double* a, int n, int ld, int from, double* min_ratio) noexcept {
  double worst = 1;
  for (int i = from; i < n; ++i) {
    double* ri = a + static_cast<std::ptrdiff_t>(i) * ld;
    for (int j = 0; j < i; ++j) {
      const double* rj = a + static_cast<std::ptrdiff_t>(j) * ld;
      double s = ri[j];
      for (int k = 0; k < j; ++k) s -= ri[k] * rj[k];
      ri[j] = s / rj[j];
    }
    const double diag0 = ri[i];
    double d = diag0;
    for (int k = 0; k < i; ++k) d -= ri[k] * ri[k];
    if (!(d > 0) || !std::isfinite(d)) return false;
    if (diag0 > 0) worst = std::fmin(worst, d / diag0);
    ri[i] = std::sqrt(d);
  }
  *min_ratio = worst;
  return true;
}

/// Solves L L^T x = b in place (b in x) with the factor from cholesky_factor.
inline void cholesky_solve(const double* a, int n, int ld, double* x) noexcept {
  for (int i = 0; i < n; ++i) {
    const double* ri = a + static_cast<std::ptrdiff_t>(i) * ld;
    double s = x[i];
    for (int k = 0; k < i; ++k) s -= ri[k] * x[k];
    x[i] = s / ri[i];
  }
  for (int i = n - 1; i >= 0; --i) {
    double s = x[i];
    for (int k = i + 1; k < n; ++k) s -= a[static_cast<std::ptrdiff_t>(k) * ld + i] * x[k];
    x[i] = s / a[static_cast<std::ptrdiff_t>(i) * ld + i];
  }
}

/// In-place LU with partial pivoting of the general n x n matrix a. Returns false on a zero pivot.
inline bool lu_factor(double* a, int n, int ld, int* piv, double* min_ratio) noexcept {
  double amax = 0;
  for (int i = 0; i < n; ++i) amax = std::fmax(amax, std::fabs(a[static_cast<std::ptrdiff_t>(i) * ld + i]));
  double worst = 1;
  for (int j = 0; j < n; ++j) {
    int p = j;
    double best = std::fabs(a[static_cast<std::ptrdiff_t>(j) * ld + j]);
    for (int i = j + 1; i < n; ++i)
      if (const double v = std::fabs(a[static_cast<std::ptrdiff_t>(i) * ld + j]); v > best) best = v, p = i;
    piv[j] = p;
    if (!(best > 0) || !std::isfinite(best)) return false;
    if (amax > 0) worst = std::fmin(worst, best / amax);
    if (p != j)
      for (int k = 0; k < n; ++k)
        std::swap(a[static_cast<std::ptrdiff_t>(j) * ld + k], a[static_cast<std::ptrdiff_t>(p) * ld + k]);
    const double* rj = a + static_cast<std::ptrdiff_t>(j) * ld;
    for (int i = j + 1; i < n; ++i) {
      double* ri = a + static_cast<std::ptrdiff_t>(i) * ld;
      const double l = ri[j] / rj[j];
      ri[j] = l;
      for (int k = j + 1; k < n; ++k) ri[k] -= l * rj[k];
    }
  }
  *min_ratio = worst;
  return true;
}

inline void lu_solve(const double* a, int n, int ld, const int* piv, double* x) noexcept {
  for (int i = 0; i < n; ++i)
    if (piv[i] != i) std::swap(x[i], x[piv[i]]);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < i; ++k) x[i] -= a[static_cast<std::ptrdiff_t>(i) * ld + k] * x[k];
  for (int i = n - 1; i >= 0; --i) {
    for (int k = i + 1; k < n; ++k) x[i] -= a[static_cast<std::ptrdiff_t>(i) * ld + k] * x[k];
    x[i] /= a[static_cast<std::ptrdiff_t>(i) * ld + i];
  }
}

}  // namespace tensorhap::rt::detail
