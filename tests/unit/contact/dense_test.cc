// The contact solver's small dense solves (rt/contact/src/dense.h): the row-wise Cholesky that resumes at a row
// gives the factor of a full factorization, whether the system grew by rows or lost rows after its first k.
#include "dense.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace {

constexpr int kLd = 24;

// A random SPD matrix (B B^T + n I) in row-major storage with leading dimension kLd.
std::vector<double> spd(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> b(static_cast<std::size_t>(n) * n), a(static_cast<std::size_t>(kLd) * kLd, 0.0);
  for (double& x : b) x = u(rng);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double s = i == j ? n : 0.0;
      for (int k = 0; k < n; ++k) s += b[static_cast<std::size_t>(i * n + k)] * b[static_cast<std::size_t>(j * n + k)];
      a[static_cast<std::size_t>(i * kLd + j)] = s;
    }
  return a;
}

double max_lower_diff(const std::vector<double>& x, const std::vector<double>& y, int n) {
  double d = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j)
      d = std::fmax(d, std::fabs(x[static_cast<std::size_t>(i * kLd + j)] - y[static_cast<std::size_t>(i * kLd + j)]));
  return d;
}

}  // namespace

TEST(Dense, ResumedCholeskyEqualsAFullOne) {
  for (int n : {1, 2, 5, 12, 24}) {
    const std::vector<double> a = spd(n, 7u + static_cast<unsigned>(n));
    std::vector<double> full = a;
    double ratio_full = 0;
    ASSERT_TRUE(tensorhap::rt::detail::cholesky_factor(full.data(), n, kLd, &ratio_full));
    for (int from = 0; from <= n; ++from) {
      // The leading block factored on its own (what the last solve left), then the rest resumed.
      std::vector<double> part = a;
      double r = 0;
      ASSERT_TRUE(tensorhap::rt::detail::cholesky_factor_from(part.data(), from, kLd, 0, &r));
      ASSERT_TRUE(tensorhap::rt::detail::cholesky_factor_from(part.data(), n, kLd, from, &r));
      EXPECT_LT(max_lower_diff(part, full, n), 1e-12 * n) << "n " << n << " from " << from;
    }
    // And it solves: L L^T x = a x0 gives x0.
    std::vector<double> x(static_cast<std::size_t>(n)), x0(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) x0[static_cast<std::size_t>(i)] = std::sin(1.0 + i);
    for (int i = 0; i < n; ++i) {
      double s = 0;
      for (int j = 0; j < n; ++j)
        s += a[static_cast<std::size_t>((i >= j ? i : j) * kLd + (i >= j ? j : i))] * x0[static_cast<std::size_t>(j)];
      x[static_cast<std::size_t>(i)] = s;
    }
    tensorhap::rt::detail::cholesky_solve(full.data(), n, kLd, x.data());
    for (int i = 0; i < n; ++i) EXPECT_NEAR(x[static_cast<std::size_t>(i)], x0[static_cast<std::size_t>(i)], 1e-10);
  }
}

TEST(Dense, ResumedCholeskyRejectsAnIndefiniteRow) {
  // A new row that makes the system indefinite is refused (pivot <= 0), not factored into NaNs.
  std::vector<double> a = spd(4, 3u);
  double r = 0;
  ASSERT_TRUE(tensorhap::rt::detail::cholesky_factor_from(a.data(), 3, kLd, 0, &r));
  for (int j = 0; j < 3; ++j) a[static_cast<std::size_t>(3 * kLd + j)] = 1e3;
  a[static_cast<std::size_t>(3 * kLd + 3)] = 1;
  EXPECT_FALSE(tensorhap::rt::detail::cholesky_factor_from(a.data(), 4, kLd, 3, &r));
}
