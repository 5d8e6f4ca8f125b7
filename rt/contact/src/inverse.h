// The contact system's explicit inverse, kept from tick to tick: points joining append rows (bordering, O(n^2) per
// row), points leaving remove them (a Schur downdate, O(n^2)), and the solver refines against the exact operator
// with it, so a stale inverse (rows that drifted since) costs a refinement step, never a wrong answer.
// Preallocated; every method RT-safe (noexcept, no allocation). Private to rt/contact.
#pragma once

#include <cstdint>

#include "tensorhap/rt/contact.h"

namespace tensorhap::rt::detail {

struct Inverse {
  static constexpr int kLd = kMaxRows;
  Inverse();
  ~Inverse();
  Inverse(const Inverse&) = delete;
  Inverse& operator=(const Inverse&) = delete;

  int n = 0;              ///< rows in use
  double* m = nullptr;    ///< kLd x kLd, row-major: the inverse in its leading n x n
  double* aux = nullptr;  ///< kLd x kLd: the matrix a refresh inverts in place, then swaps with m

  /// Appends k <= 3 rows and columns: b_col(j) = A[0..n, n + j] (column j at b + j * kLd), c_row(i) =
  /// A[n + i, 0..n] (row i at c + i * kLd), d = A[n.., n..] (k x k, row-major, ld 3). *info gets the smallest
  /// S_ii / d_ii of the Schur complement S = d - C M B (1: the rows are independent of the others; 0: repeated).
  /// Returns false, changing nothing, when S is not finite or singular to rounding (a pivot of d^-1/2 S d^-1/2,
  /// full-pivoting LU, at most 1e-12: new rows that repeat the others or each other).
  bool append(const double* b, const double* c, const double* d, int k, double* info) noexcept;

  /// Removes the k <= 3 distinct rows and columns rows[0..k); rows from the end are moved into their places. Fills
  /// moved_from[i] -> moved_to[i] and returns how many moved.
  int remove(const int* rows, int k, int* moved_from, int* moved_to) noexcept;

  /// y = M x (n entries).
  void apply(const double* x, double* y) const noexcept;

  /// Makes aux (filled by the caller with the n x n system) the inverse: inverts it in place and swaps it with m.
  /// False (m unchanged) when it is singular.
  bool refresh() noexcept;

  /// Becomes a copy of `o`: its leading n x n. Not for the RT thread (tests, replays).
  void assign(const Inverse& o);

 private:
  double* buf_ = nullptr;
  double* mb_ = nullptr;  // kLd x 3: M B, column j at mb_ + j * kLd
  double* cm_ = nullptr;  // 3 x kLd: C M, row i at cm_ + i * kLd
  double* u_ = nullptr;   // kLd x 3, row-major ld 3
  int* piv_ = nullptr;
  void move(int from, int to) noexcept;
};

}  // namespace tensorhap::rt::detail
