#include "kernels.h"

#include <cmath>
#include <utility>

// Function multiversioning: GCC and clang build each kernel for the baseline and for x86-64-v3 and resolve the
// call once at load time. Sanitizer and fuzzing builds keep one version (their instrumentation and ifunc
// resolvers do not mix well), as does any other architecture.
#if defined(__x86_64__) && !defined(__SANITIZE_ADDRESS__) && !defined(TENSORHAP_NO_CLONES)
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(undefined_behavior_sanitizer)
#define TENSORHAP_NO_CLONES 1
#endif
#endif
#endif
#if defined(__x86_64__) && !defined(__SANITIZE_ADDRESS__) && !defined(TENSORHAP_NO_CLONES)
#define TH_KERNEL __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define TH_KERNEL
#endif

namespace tensorhap::rt::detail {

TH_KERNEL void gemv(const double* a, std::ptrdiff_t lda, int m, int n, const double* x, double* y) noexcept {
  int i = 0;
  // Four rows at a time: each x[j] is loaded once for four dot products.
  for (; i + 4 <= m; i += 4) {
    const double* r0 = a + i * lda;
    const double* r1 = r0 + lda;
    const double* r2 = r1 + lda;
    const double* r3 = r2 + lda;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
#pragma omp simd reduction(+ : s0, s1, s2, s3)
    for (int j = 0; j < n; ++j) {
      const double xj = x[j];
      s0 += r0[j] * xj;
      s1 += r1[j] * xj;
      s2 += r2[j] * xj;
      s3 += r3[j] * xj;
    }
    y[i] = s0, y[i + 1] = s1, y[i + 2] = s2, y[i + 3] = s3;
  }
  for (; i < m; ++i) {
    const double* r = a + i * lda;
    double s = 0;
#pragma omp simd reduction(+ : s)
    for (int j = 0; j < n; ++j) s += r[j] * x[j];
    y[i] = s;
  }
}

TH_KERNEL void gemv_t(const double* a, std::ptrdiff_t lda, int m, int n, const double* x, double* y) noexcept {
  for (int j = 0; j < n; ++j) y[j] = 0;
  for (int i = 0; i < m; ++i) {
    const double* r = a + i * lda;
    const double xi = x[i];
    if (xi == 0) continue;
#pragma omp simd
    for (int j = 0; j < n; ++j) y[j] += r[j] * xi;
  }
}

TH_KERNEL void rank_sub(double* a, std::ptrdiff_t lda, int m, int n, const double* u, std::ptrdiff_t ldu,
                        const double* v, std::ptrdiff_t ldv, int k) noexcept {
  for (int i = 0; i < m; ++i) {
    double* r = a + i * lda;
    const double* ui = u + i * ldu;
    if (k == 1) {
      const double u0 = ui[0];
#pragma omp simd
      for (int j = 0; j < n; ++j) r[j] -= u0 * v[j];
    } else if (k == 2) {
      const double u0 = ui[0], u1 = ui[1];
      const double* v1 = v + ldv;
#pragma omp simd
      for (int j = 0; j < n; ++j) r[j] -= u0 * v[j] + u1 * v1[j];
    } else {
      const double u0 = ui[0], u1 = ui[1], u2 = ui[2];
      const double* v1 = v + ldv;
      const double* v2 = v1 + ldv;
#pragma omp simd
      for (int j = 0; j < n; ++j) r[j] -= u0 * v[j] + u1 * v1[j] + u2 * v2[j];
    }
  }
}

TH_KERNEL bool invert(double* a, std::ptrdiff_t lda, int n, int* piv) noexcept {
  // Gauss-Jordan with row pivoting, in place: after step k, column k holds the inverse's column (up to the final
  // column permutation that undoes the row swaps).
  for (int k = 0; k < n; ++k) {
    int p = k;
    double best = std::fabs(a[k * lda + k]);
    for (int i = k + 1; i < n; ++i)
      if (const double v = std::fabs(a[i * lda + k]); v > best) best = v, p = i;
    if (!(best > 0) || !std::isfinite(best)) return false;
    piv[k] = p;
    if (p != k)
      for (int j = 0; j < n; ++j) std::swap(a[k * lda + j], a[p * lda + j]);
    double* rk = a + k * lda;
    const double inv = 1 / rk[k];
    rk[k] = 1;
#pragma omp simd
    for (int j = 0; j < n; ++j) rk[j] *= inv;
    for (int i = 0; i < n; ++i) {
      if (i == k) continue;
      double* ri = a + i * lda;
      const double f = ri[k];
      if (f == 0) continue;
      ri[k] = 0;
#pragma omp simd
      for (int j = 0; j < n; ++j) ri[j] -= f * rk[j];
    }
  }
  for (int k = n - 1; k >= 0; --k)
    if (piv[k] != k)
      for (int i = 0; i < n; ++i) std::swap(a[i * lda + k], a[i * lda + piv[k]]);
  return true;
}

}  // namespace tensorhap::rt::detail
