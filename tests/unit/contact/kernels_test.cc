// The dense kernels of the contact solve (kernels.h) against Eigen: gemv, gemv_t, rank_sub and invert on random
// matrices stored with a leading dimension larger than their width (the padding is NaN: a kernel that reads or
// writes it fails), and invert's refusal of singular and non-finite matrices.
#include "kernels.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <vector>

namespace tensorhap::rt::detail {
namespace {

using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kSizes[] = {1, 7, 64, 191};

// A random m x n matrix in a buffer of leading dimension ld >= n whose padding is NaN.
struct Strided {
  int m, n;
  std::ptrdiff_t ld;
  std::vector<double> buf;
  Strided(int rows, int cols, std::ptrdiff_t lead, std::mt19937_64& rng) : m(rows), n(cols), ld(lead) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    buf.assign(static_cast<std::size_t>(m * ld), kNaN);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) at(i, j) = u(rng);
  }
  double& at(int i, int j) { return buf[static_cast<std::size_t>(i * ld + j)]; }
  double at(int i, int j) const { return buf[static_cast<std::size_t>(i * ld + j)]; }
  Mat dense() const {
    Mat a(m, n);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) a(i, j) = at(i, j);
    return a;
  }
  bool padding_is_nan() const {
    for (int i = 0; i < m; ++i)
      for (std::ptrdiff_t j = n; j < ld; ++j)
        if (!std::isnan(buf[static_cast<std::size_t>(i * ld + j)])) return false;
    return true;
  }
};

Vec random_vec(int n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vec v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

TEST(Kernels, GemvMatchesEigen) {
  std::mt19937_64 rng(11);
  for (int m : kSizes)
    for (int n : kSizes) {
      const Strided a(m, n, n + 5, rng);
      const Vec x = random_vec(n, rng);
      std::vector<double> y(static_cast<std::size_t>(m) + 1, kNaN);
      y.back() = 12345.0;  // one past the end: must stay
      gemv(a.buf.data(), a.ld, m, n, x.data(), y.data());
      const Mat ad = a.dense();
      const Vec ref = ad * x;
      const Vec bound = ad.cwiseAbs() * x.cwiseAbs();
      for (int i = 0; i < m; ++i)
        ASSERT_NEAR(y[static_cast<std::size_t>(i)], ref[i], 1e-14 * n * bound[i] + 1e-300)
            << "m " << m << " n " << n << " row " << i;
      EXPECT_EQ(y.back(), 12345.0) << "m " << m << " n " << n << ": wrote past y[m)";
    }
}

TEST(Kernels, GemvTransposedMatchesEigen) {
  std::mt19937_64 rng(12);
  for (int m : kSizes)
    for (int n : kSizes) {
      const Strided a(m, n, n + 5, rng);
      Vec x = random_vec(m, rng);
      if (m > 2) x[1] = 0;  // the kernel skips zero entries of x: the result must not depend on it
      std::vector<double> y(static_cast<std::size_t>(n) + 1, kNaN);  // garbage in: y is overwritten, not added to
      y.back() = 12345.0;
      gemv_t(a.buf.data(), a.ld, m, n, x.data(), y.data());
      const Mat ad = a.dense();
      const Vec ref = ad.transpose() * x;
      const Vec bound = ad.cwiseAbs().transpose() * x.cwiseAbs();
      for (int j = 0; j < n; ++j)
        ASSERT_NEAR(y[static_cast<std::size_t>(j)], ref[j], 1e-14 * m * bound[j] + 1e-300)
            << "m " << m << " n " << n << " column " << j;
      EXPECT_EQ(y.back(), 12345.0) << "m " << m << " n " << n << ": wrote past y[n)";
    }
}

TEST(Kernels, RankSubMatchesEigenForRanksOneToThree) {
  std::mt19937_64 rng(13);
  for (int k = 1; k <= 3; ++k)
    for (int m : kSizes)
      for (int n : kSizes) {
        Strided a(m, n, n + 5, rng);
        const Strided u(m, k, 3 + 2, rng);  // ld of U larger than k, as the solver's (ld 3 for k < 3)
        const Strided v(k, n, n + 3, rng);
        const Mat a0 = a.dense();
        rank_sub(a.buf.data(), a.ld, m, n, u.buf.data(), u.ld, v.buf.data(), v.ld, k);
        const Mat ref = a0 - u.dense() * v.dense();
        const Mat got = a.dense();
        const double err = (got - ref).cwiseAbs().maxCoeff();
        EXPECT_LE(err, 1e-14 * (1 + k)) << "k " << k << " m " << m << " n " << n;
        EXPECT_TRUE(a.padding_is_nan()) << "k " << k << " m " << m << " n " << n << ": wrote into the padding";
      }
}

TEST(Kernels, RankSubWithZeroRowsLeavesAUnchanged) {
  // m = 0 or n = 0 is a no-op (the solver calls it with n = 0 on its first append).
  std::mt19937_64 rng(14);
  Strided a(4, 4, 9, rng);
  const Strided u(4, 3, 3, rng), v(3, 4, 4, rng);
  const std::vector<double> before = a.buf;
  rank_sub(a.buf.data(), a.ld, 0, 4, u.buf.data(), u.ld, v.buf.data(), v.ld, 3);
  rank_sub(a.buf.data(), a.ld, 4, 0, u.buf.data(), u.ld, v.buf.data(), v.ld, 3);
  for (std::size_t i = 0; i < before.size(); ++i)
    if (!std::isnan(before[i])) {
      EXPECT_EQ(a.buf[i], before[i]) << "entry " << i;
    }
}

// ||A X - I||_max and the relative distance of X from Eigen's inverse.
void expect_inverse(const Mat& a, const Strided& x, const char* what) {
  const int n = static_cast<int>(a.rows());
  const Mat xd = x.dense();
  const Mat ref = a.partialPivLu().inverse();
  const double resid = (a * xd - Mat::Identity(n, n)).cwiseAbs().maxCoeff();
  const double rel = (xd - ref).cwiseAbs().maxCoeff() / ref.cwiseAbs().maxCoeff();
  EXPECT_LE(resid, 1e-11 * n) << what << " n " << n;
  EXPECT_LE(rel, 1e-10) << what << " n " << n;
  EXPECT_TRUE(x.padding_is_nan()) << what << " n " << n << ": wrote into the padding";
}

TEST(Kernels, InvertMatchesEigenOnRandomMatrices) {
  std::mt19937_64 rng(15);
  for (int n : kSizes) {
    // General random matrices (partial pivoting needed), shifted off singularity so the condition stays modest.
    Strided a(n, n, n + 5, rng);
    for (int i = 0; i < n; ++i) a.at(i, i) += (i % 2 ? 1 : -1) * 0.5 * std::sqrt(static_cast<double>(n));
    const Mat ad = a.dense();
    std::vector<int> piv(static_cast<std::size_t>(n), -7);
    ASSERT_TRUE(invert(a.buf.data(), a.ld, n, piv.data())) << "n " << n;
    expect_inverse(ad, a, "random");
  }
}

TEST(Kernels, InvertPivotsPastAZeroDiagonal) {
  // A permutation-like matrix: every diagonal entry is zero, so no step can go without a row swap.
  std::mt19937_64 rng(16);
  for (int n : {2, 7, 64, 191}) {
    Strided a(n, n, n + 5, rng);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) a.at(i, j) *= 1e-3;
    for (int i = 0; i < n; ++i) {
      a.at(i, i) = 0;
      a.at(i, (i + 1) % n) = 1 + 0.1 * i / n;
    }
    const Mat ad = a.dense();
    std::vector<int> piv(static_cast<std::size_t>(n));
    ASSERT_TRUE(invert(a.buf.data(), a.ld, n, piv.data())) << "n " << n;
    expect_inverse(ad, a, "zero diagonal");
  }
}

TEST(Kernels, InvertOfSymmetricPositiveDefiniteIsSymmetric) {
  std::mt19937_64 rng(17);
  const int n = 64;
  const Strided r(n, n, n, rng);
  const Mat rd = r.dense();
  const Mat spd = rd * rd.transpose() + n * Mat::Identity(n, n);
  Strided a(n, n, n + 5, rng);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a.at(i, j) = spd(i, j);
  std::vector<int> piv(static_cast<std::size_t>(n));
  ASSERT_TRUE(invert(a.buf.data(), a.ld, n, piv.data()));
  expect_inverse(spd, a, "spd");
  const Mat x = a.dense();
  EXPECT_LE((x - x.transpose()).cwiseAbs().maxCoeff(), 1e-14 * x.cwiseAbs().maxCoeff());
}

TEST(Kernels, InvertRefusesSingularMatrices) {
  std::mt19937_64 rng(18);
  std::vector<int> piv(200);
  for (int n : {1, 7, 64, 191}) {
    {  // a zero column: its pivot is exactly zero whatever the elimination did before
      Strided a(n, n, n + 5, rng);
      for (int i = 0; i < n; ++i) a.at(i, n / 2) = 0;
      EXPECT_FALSE(invert(a.buf.data(), a.ld, n, piv.data())) << "zero column, n " << n;
    }
    {  // a zero row
      Strided a(n, n, n + 5, rng);
      for (int j = 0; j < n; ++j) a.at(n / 3, j) = 0;
      EXPECT_FALSE(invert(a.buf.data(), a.ld, n, piv.data())) << "zero row, n " << n;
    }
  }
  {  // rank one, exactly representable: the elimination cancels exactly
    double a[2 * 3] = {1, 2, kNaN, 2, 4, kNaN};
    EXPECT_FALSE(invert(a, 3, 2, piv.data()));
  }
  {  // two equal rows of small integers (exact arithmetic all the way)
    double a[3 * 4] = {2, 1, 4, kNaN, 1, 3, 1, kNaN, 2, 1, 4, kNaN};
    EXPECT_FALSE(invert(a, 4, 3, piv.data()));
  }
  {  // the zero matrix, and 1 x 1 zero
    double a[9] = {};
    EXPECT_FALSE(invert(a, 3, 3, piv.data()));
    double z = 0;
    EXPECT_FALSE(invert(&z, 1, 1, piv.data()));
  }
}

TEST(Kernels, InvertRefusesNonFiniteEntries) {
  std::mt19937_64 rng(19);
  std::vector<int> piv(200);
  for (int n : {1, 7, 64, 191}) {
    const int positions[][2] = {{0, 0}, {n - 1, n - 1}, {0, n - 1}, {n - 1, 0}, {n / 2, n / 3}};
    for (const auto& p : positions)
      for (double bad : {kNaN, std::numeric_limits<double>::infinity()}) {
        Strided a(n, n, n + 5, rng);
        for (int i = 0; i < n; ++i) a.at(i, i) += 2.0 * std::sqrt(static_cast<double>(n));  // regular otherwise
        a.at(p[0], p[1]) = bad;
        EXPECT_FALSE(invert(a.buf.data(), a.ld, n, piv.data()))
            << (std::isnan(bad) ? "NaN" : "inf") << " at (" << p[0] << ", " << p[1] << "), n " << n;
      }
  }
}

TEST(Kernels, OneByOne) {
  double a[2] = {-4.0, kNaN};
  int piv = -1;
  ASSERT_TRUE(invert(a, 2, 1, &piv));
  EXPECT_EQ(a[0], -0.25);
  EXPECT_TRUE(std::isnan(a[1]));
  double x = 3, y = 0;
  gemv(a, 2, 1, 1, &x, &y);
  EXPECT_EQ(y, -0.75);
  gemv_t(a, 2, 1, 1, &x, &y);
  EXPECT_EQ(y, -0.75);
}

}  // namespace
}  // namespace tensorhap::rt::detail
