// Dense kernels of the contact solve: row-major matrices with an explicit leading dimension, no allocation, no
// exceptions. Compiled twice on x86-64 (the baseline and x86-64-v3: AVX2 + FMA), the right one picked once when
// the library is loaded (ifunc), so a .deb built here runs on any x86-64 and uses AVX2 where there is one.
// Private to rt/contact.
#pragma once

#include <cstddef>

namespace tensorhap::rt::detail {

/// y[0..m) = A x for the m x n matrix A (row i at a + i * lda).
void gemv(const double* a, std::ptrdiff_t lda, int m, int n, const double* x, double* y) noexcept;

/// y[0..n) = A^T x for the m x n matrix A.
void gemv_t(const double* a, std::ptrdiff_t lda, int m, int n, const double* x, double* y) noexcept;

/// A -= U V for the m x n matrix A, U m x k (row i at u + i * ldu), V k x n (row p at v + p * ldv), k <= 3.
void rank_sub(double* a, std::ptrdiff_t lda, int m, int n, const double* u, std::ptrdiff_t ldu, const double* v,
              std::ptrdiff_t ldv, int k) noexcept;

/// In-place inverse of the n x n matrix A by Gauss-Jordan with partial pivoting (piv: n ints of scratch).
/// Returns false (A then undefined) when a pivot is zero or not finite.
bool invert(double* a, std::ptrdiff_t lda, int n, int* piv) noexcept;

/// Multiply-adds of the kernels above, for the solver's work count.
constexpr double gemv_work(int m, int n) noexcept { return static_cast<double>(m) * n; }
constexpr double invert_work(int n) noexcept { return static_cast<double>(n) * n * n; }

}  // namespace tensorhap::rt::detail
