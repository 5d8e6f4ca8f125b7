// The contact system's kept inverse (inverse.h) against Eigen: bordering appends of 1..3 rows, Schur downdates
// removing 1..3 rows (with the row moves it reports), apply() and refresh(), for symmetric positive definite and
// non-symmetric systems; the new-information ratio *info, and the refusal of a singular Schur complement.
#include "inverse.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>
#include <vector>

namespace tensorhap::rt::detail {
namespace {

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
constexpr int kLd = Inverse::kLd;
constexpr int kN = 60;

// A random symmetric positive definite system: a compliance-like matrix with a dominant but not overwhelming
// diagonal (condition number in the tens).
Mat random_spd(int n, std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Mat r(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) r(i, j) = g(rng);
  return r * r.transpose() / n + 0.5 * Mat::Identity(n, n);
}

Mat random_general(int n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Mat a(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = u(rng);
  a += 0.6 * std::sqrt(static_cast<double>(n)) * Mat::Identity(n, n);
  return a;
}

// The inverse's leading n x n.
Mat leading(const Inverse& inv) {
  Mat m(inv.n, inv.n);
  for (int i = 0; i < inv.n; ++i)
    for (int j = 0; j < inv.n; ++j) m(i, j) = inv.m[static_cast<std::ptrdiff_t>(i) * kLd + j];
  return m;
}

Mat sub(const Mat& a, const std::vector<int>& rows) {
  const auto n = static_cast<int>(rows.size());
  Mat s(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) s(i, j) = a(rows[static_cast<std::size_t>(i)], rows[static_cast<std::size_t>(j)]);
  return s;
}

double rel_err(const Mat& got, const Mat& ref) {
  return (got - ref).cwiseAbs().maxCoeff() / std::max(ref.cwiseAbs().maxCoeff(), 1e-300);
}

// Builds the bordering arguments for appending original rows `add` of `a` to the system `rows` (in the inverse's
// order), exactly as inverse.h lays them out.
struct Border {
  std::vector<double> b, c;
  double d[9];
  Border(const Mat& a, const std::vector<int>& rows, const std::vector<int>& add)
      : b(3 * static_cast<std::size_t>(kLd), 0.0), c(3 * static_cast<std::size_t>(kLd), 0.0) {
    std::fill(d, d + 9, 0.0);
    for (std::size_t j = 0; j < add.size(); ++j) {
      for (std::size_t r = 0; r < rows.size(); ++r) {
        b[j * kLd + r] = a(rows[r], add[j]);
        c[j * kLd + r] = a(add[j], rows[r]);
      }
      for (std::size_t i = 0; i < add.size(); ++i) d[3 * j + i] = a(add[j], add[i]);
    }
  }
};

// min_i S_ii / d_ii for the Schur complement of appending `add` to `rows`.
double reference_info(const Mat& a, const std::vector<int>& rows, const std::vector<int>& add) {
  std::vector<int> all = rows;
  all.insert(all.end(), add.begin(), add.end());
  const Mat full = sub(a, all);
  const auto n = static_cast<int>(rows.size()), k = static_cast<int>(add.size());
  Mat s = full.bottomRightCorner(k, k);
  if (n > 0) s -= full.bottomLeftCorner(k, n) * full.topLeftCorner(n, n).inverse() * full.topRightCorner(n, k);
  double ratio = 1;
  for (int i = 0; i < k; ++i) ratio = std::min(ratio, s(i, i) / full(n + i, n + i));
  return ratio;
}

// Keeps an Inverse and the original rows it holds, checking every change against Eigen.
struct Tracked {
  const Mat& a;
  std::unique_ptr<Inverse> inv = std::make_unique<Inverse>();
  std::vector<int> rows;  // rows[p]: the original row at position p
  double worst = 0;
  explicit Tracked(const Mat& sys) : a(sys) {}

  void check(const char* what) {
    ASSERT_EQ(inv->n, static_cast<int>(rows.size())) << what;
    if (rows.empty()) return;
    const double e = rel_err(leading(*inv), sub(a, rows).inverse());
    worst = std::max(worst, e);
    ASSERT_LT(e, 1e-10) << what << " with n = " << inv->n;
  }
  double append(const std::vector<int>& add) {
    const Border br(a, rows, add);
    double info = -1;
    const double ref = reference_info(a, rows, add);
    EXPECT_TRUE(inv->append(br.b.data(), br.c.data(), br.d, static_cast<int>(add.size()), &info))
        << "appending " << add.size() << " rows to " << rows.size();
    EXPECT_NEAR(info, ref, 1e-9 * std::max(1.0, std::fabs(ref))) << "info, appending to " << rows.size();
    rows.insert(rows.end(), add.begin(), add.end());
    check("append");
    return info;
  }
  void remove(const std::vector<int>& pos) {
    const int k = static_cast<int>(pos.size());
    const int n = inv->n, keep = n - k;
    int from[3] = {-1, -1, -1}, to[3] = {-1, -1, -1};
    const int moved = inv->remove(pos.data(), k, from, to);
    // The report: each hole below `keep` filled from a kept row at or above it, each once.
    int holes = 0;
    for (int p : pos) holes += p < keep;
    ASSERT_EQ(moved, holes);
    for (int i = 0; i < moved; ++i) {
      ASSERT_GE(from[i], keep);
      ASSERT_LT(from[i], n);
      ASSERT_EQ(std::count(pos.begin(), pos.end(), from[i]), 0) << "moved a removed row";
      ASSERT_EQ(std::count(pos.begin(), pos.end(), to[i]), 1) << "moved into a row not removed";
      ASSERT_LT(to[i], keep);
      for (int j = 0; j < i; ++j) ASSERT_TRUE(from[j] != from[i] && to[j] != to[i]);
    }
    std::vector<int> next = rows;
    for (int i = 0; i < moved; ++i) next[static_cast<std::size_t>(to[i])] = rows[static_cast<std::size_t>(from[i])];
    next.resize(static_cast<std::size_t>(keep));
    rows = next;
    check("remove");
  }
};

// The last k entries of *pool, removed from it.
std::vector<int> take(std::vector<int>* pool, int k) {
  std::vector<int> out(pool->end() - k, pool->end());
  pool->resize(pool->size() - static_cast<std::size_t>(k));
  return out;
}

TEST(Inverse, AppendInBlocksMatchesEigen) {
  std::mt19937_64 rng(21);
  const Mat a = random_spd(kN, rng);
  Tracked t(a);
  std::vector<int> pool(kN);
  for (int i = 0; i < kN; ++i) pool[static_cast<std::size_t>(i)] = kN - 1 - i;
  std::uniform_int_distribution<int> kd(1, 3);
  double min_info = 1;
  while (!pool.empty()) {
    const int k = std::min<int>(kd(rng), static_cast<int>(pool.size()));
    min_info = std::min(min_info, t.append(take(&pool, k)));
    if (::testing::Test::HasFatalFailure()) return;
  }
  EXPECT_EQ(t.inv->n, kN);
  EXPECT_GT(min_info, 0.1) << "independent rows of a well-conditioned system carry most of their diagonal";
  EXPECT_LE(min_info, 1.0);
  std::printf("append: worst relative error %.3g, smallest info %.3g\n", t.worst, min_info);
}

TEST(Inverse, RemoveRandomSetsMatchesEigen) {
  std::mt19937_64 rng(22);
  const Mat a = random_spd(kN, rng);
  Tracked t(a);
  std::vector<int> pool(kN);
  for (int i = 0; i < kN; ++i) pool[static_cast<std::size_t>(i)] = i;
  std::shuffle(pool.begin(), pool.end(), rng);
  while (!pool.empty()) {
    t.append(take(&pool, std::min<int>(3, static_cast<int>(pool.size()))));
    if (::testing::Test::HasFatalFailure()) return;
  }
  // Churn: remove 1..3 random positions, sometimes append absent rows back, down to empty.
  std::uniform_int_distribution<int> kd(1, 3);
  int removes = 0, appends = 0;
  for (int round = 0; round < 400 && t.inv->n > 0; ++round) {
    if (round % 3 == 2 && t.inv->n < kN - 3 && round < 300) {
      std::vector<int> absent;
      for (int r = 0; r < kN; ++r)
        if (std::find(t.rows.begin(), t.rows.end(), r) == t.rows.end()) absent.push_back(r);
      std::shuffle(absent.begin(), absent.end(), rng);
      absent.resize(static_cast<std::size_t>(std::min<int>(kd(rng), static_cast<int>(absent.size()))));
      t.append(absent);
      ++appends;
    } else {
      const int k = std::min(kd(rng), t.inv->n);
      std::vector<int> pos(static_cast<std::size_t>(t.inv->n));
      for (int i = 0; i < t.inv->n; ++i) pos[static_cast<std::size_t>(i)] = i;
      std::shuffle(pos.begin(), pos.end(), rng);
      pos.resize(static_cast<std::size_t>(k));
      t.remove(pos);
      ++removes;
    }
    if (::testing::Test::HasFatalFailure()) return;
  }
  EXPECT_GT(removes, 30);
  EXPECT_GT(appends, 10);
  std::printf("churn: %d removes, %d appends, worst relative error %.3g\n", removes, appends, t.worst);
}

TEST(Inverse, RemoveTheLastRowsAndAHoleAboveAnother) {
  // Removed rows that are themselves at the end move nothing; a hole is filled from the highest kept row.
  std::mt19937_64 rng(23);
  const Mat a = random_spd(12, rng);
  Tracked t(a);
  for (int i = 0; i < 12; i += 3) t.append({i, i + 1, i + 2});
  t.remove({11, 10});  // the two last: no move
  t.remove({9, 0});    // 9 is the last: 0 is filled from 8
  ASSERT_EQ(t.rows[0], 8);
  t.remove({2, 1, 7});  // 7 is the last; 1 and 2 are filled from 6 and 5 (in some order)
  EXPECT_EQ(t.inv->n, 5);
  std::vector<int> sorted = t.rows;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(sorted, (std::vector<int>{3, 4, 5, 6, 8}));
}

TEST(Inverse, NonSymmetricAppendAndRemove) {
  // C != B^T: the bordering and the downdate must not assume symmetry.
  std::mt19937_64 rng(24);
  const Mat a = random_general(kN, rng);
  ASSERT_GT((a - a.transpose()).cwiseAbs().maxCoeff(), 0.5);
  Tracked t(a);
  std::vector<int> pool(kN);
  for (int i = 0; i < kN; ++i) pool[static_cast<std::size_t>(i)] = i;
  std::shuffle(pool.begin(), pool.end(), rng);
  std::uniform_int_distribution<int> kd(1, 3);
  while (!pool.empty()) {
    t.append(take(&pool, std::min<int>(kd(rng), static_cast<int>(pool.size()))));
    if (::testing::Test::HasFatalFailure()) return;
  }
  for (int round = 0; round < 20; ++round) {
    std::vector<int> pos(static_cast<std::size_t>(t.inv->n));
    for (int i = 0; i < t.inv->n; ++i) pos[static_cast<std::size_t>(i)] = i;
    std::shuffle(pos.begin(), pos.end(), rng);
    pos.resize(static_cast<std::size_t>(kd(rng)));
    t.remove(pos);
    if (::testing::Test::HasFatalFailure()) return;
  }
  std::printf("non-symmetric: worst relative error %.3g\n", t.worst);
}

TEST(Inverse, InfoIsNearZeroForARepeatedRow) {
  // A Gram matrix A = X X^T (SPD while the rows of X are independent): row kN of X repeats row 5 exactly, row
  // kN + 1 repeats it up to a 1e-3 perturbation (a little new information, ~1e-6 of its diagonal).
  std::mt19937_64 rng(25);
  std::normal_distribution<double> g(0.0, 1.0);
  const int w = 3 * (kN + 2);
  Mat x(kN + 2, w);
  for (int i = 0; i < kN + 2; ++i)
    for (int j = 0; j < w; ++j) x(i, j) = g(rng) / std::sqrt(static_cast<double>(w));
  x.row(kN) = x.row(5);
  x.row(kN + 1) = x.row(5) + 1e-3 * x.row(kN + 1);
  Mat a = x * x.transpose();
  a = 0.5 * (a + a.transpose()).eval();
  a.row(kN) = a.row(5);
  a.col(kN) = a.col(5);
  a(kN, kN) = a(5, 5);
  std::vector<int> base(kN);
  for (int i = 0; i < kN; ++i) base[static_cast<std::size_t>(i)] = i;
  {
    Tracked t(a);
    for (int i = 0; i < kN; i += 3) t.append({i, i + 1, i + 2});
    const double ref = reference_info(a, base, {kN + 1});
    ASSERT_GT(ref, 0);
    ASSERT_LT(ref, 1e-5);
    const Border br(a, base, {kN + 1});
    double info = -1;
    ASSERT_TRUE(t.inv->append(br.b.data(), br.c.data(), br.d, 1, &info));
    EXPECT_NEAR(info, ref, 1e-3 * ref) << "a nearly repeated row";
  }
  {
    Tracked t(a);
    for (int i = 0; i < kN; i += 3) t.append({i, i + 1, i + 2});
    const Border br(a, base, {kN});
    double info = -1;
    // Exactly repeated: S is rounding noise, so append may or may not refuse it; if it takes it, info says so.
    const bool ok = t.inv->append(br.b.data(), br.c.data(), br.d, 1, &info);
    std::printf("exactly repeated row: append %s, info %.3g\n", ok ? "took it" : "refused", info);
    if (ok) {
      EXPECT_LT(std::fabs(info), 1e-10) << "an exactly repeated row";
    }
  }
}

// The first `rows` rows of m's buffer (every column), for bitwise comparisons.
std::vector<double> snapshot(const Inverse& inv, int rows) {
  std::vector<double> s(inv.m, inv.m + static_cast<std::ptrdiff_t>(rows) * kLd);
  return s;
}

TEST(Inverse, AppendRefusesASingularSchurComplementAndChangesNothing) {
  std::mt19937_64 rng(26);
  const int n0 = 30;
  const Mat a = random_spd(n0 + 1, rng);
  Tracked t(a);
  for (int i = 0; i < n0; i += 3) t.append({i, i + 1, i + 2});
  const std::vector<int> rows = t.rows;
  const std::vector<double> before = snapshot(*t.inv, n0 + 3);
  {  // exact arithmetic: a diagonal system of powers of two, and a row repeating one of its rows
    Inverse inv;
    double d[9] = {};
    std::vector<double> b(3 * static_cast<std::size_t>(kLd), 0.0), c(3 * static_cast<std::size_t>(kLd), 0.0);
    double info = 0;
    for (int i = 0; i < 4; ++i) {
      d[0] = std::ldexp(1.0, i);
      ASSERT_TRUE(inv.append(b.data(), c.data(), d, 1, &info));
      EXPECT_EQ(info, 1.0);
    }
    b[2] = c[2] = 4.0;
    d[0] = 4.0;  // = row 2 of diag(1, 2, 4, 8)
    const std::vector<double> snap = snapshot(inv, 5);
    EXPECT_FALSE(inv.append(b.data(), c.data(), d, 1, &info)) << "S = 4 - 4 * (1/4) * 4 = 0 exactly";
    EXPECT_EQ(inv.n, 4);
    EXPECT_TRUE(snapshot(inv, 5) == snap);
  }
  {  // a non-finite row
    const Border br(a, rows, {n0});
    std::vector<double> b = br.b;
    b[3] = std::numeric_limits<double>::quiet_NaN();
    double info = 12345;
    EXPECT_FALSE(t.inv->append(b.data(), br.c.data(), br.d, 1, &info)) << "NaN in B";
    EXPECT_EQ(t.inv->n, n0);
    EXPECT_TRUE(snapshot(*t.inv, n0 + 3) == before);
  }
  // And the inverse still takes a good row afterwards.
  t.append({n0});
}

TEST(Inverse, AppendRefusesTwoEqualNewRows) {
  // Two new rows equal to each other (bitwise, and so are their columns): S = d - C M B has two equal rows, it is
  // singular whatever M is. append must refuse it (changing nothing), or at least say through *info that the
  // rows repeat. Over 40 random systems.
  int accepted = 0;
  for (int seed = 0; seed < 40; ++seed) {
    std::mt19937_64 rng(static_cast<std::uint64_t>(1000 + seed));
    const int n0 = 10 + seed % 20;
    Mat a = random_spd(n0 + 2, rng);
    for (int j = 0; j < n0 + 2; ++j) a(n0 + 1, j) = a(j, n0 + 1) = a(n0, j);
    a(n0 + 1, n0 + 1) = a(n0, n0);
    Tracked t(a);
    for (int i = 0; i < n0; ++i) t.append({i});
    const std::vector<double> before = snapshot(*t.inv, n0 + 2);
    const Border br(a, t.rows, {n0, n0 + 1});
    double info = 12345;
    if (!t.inv->append(br.b.data(), br.c.data(), br.d, 2, &info)) {
      EXPECT_EQ(t.inv->n, n0);
      EXPECT_TRUE(snapshot(*t.inv, n0 + 2) == before) << "m changed on refusal";
      continue;
    }
    if (info < 1e-8) continue;  // taken, but flagged as repeating
    double big = 0;
    for (int i = 0; i < t.inv->n; ++i)
      for (int j = 0; j < t.inv->n; ++j)
        big = std::max(big, std::fabs(t.inv->m[static_cast<std::ptrdiff_t>(i) * kLd + j]));
    if (accepted++ < 3)
      ADD_FAILURE() << "seed " << 1000 + seed << ", n0 " << n0 << ": two equal rows appended (true), info " << info
                    << ", largest |m| " << big << " (|A^-1| ~ 2)";
  }
  EXPECT_EQ(accepted, 0) << "of 40 systems, accepted with info >= 1e-8";
}

TEST(Inverse, ApplyIsMTimesX) {
  std::mt19937_64 rng(27);
  const Mat a = random_general(kN, rng);
  Tracked t(a);
  for (int i = 0; i < kN; i += 3) t.append({i, i + 1, i + 2});
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int rep = 0; rep < 5; ++rep) {
    Vec x(kN);
    for (int i = 0; i < kN; ++i) x[i] = u(rng);
    std::vector<double> y(kN + 1, 777.0);
    t.inv->apply(x.data(), y.data());
    const Mat m = leading(*t.inv);
    const Vec ref = m * x;
    const Vec bound = m.cwiseAbs() * x.cwiseAbs();
    for (int i = 0; i < kN; ++i) EXPECT_NEAR(y[static_cast<std::size_t>(i)], ref[i], 1e-14 * kN * bound[i]);
    EXPECT_EQ(y[kN], 777.0) << "wrote past n";
    // And it solves the system: A (M x) = x.
    const Vec ym = Eigen::Map<const Vec>(y.data(), kN);
    EXPECT_LT((sub(a, t.rows) * ym - x).cwiseAbs().maxCoeff(), 1e-10);
  }
}

TEST(Inverse, RefreshInvertsAuxAndRefusesASingularSystem) {
  std::mt19937_64 rng(28);
  const Mat a = random_spd(kN, rng);
  Tracked t(a);
  for (int i = 0; i < kN; i += 3) t.append({i, i + 1, i + 2});
  // A drifted system: refresh with a different matrix of the same size; m becomes its inverse.
  const Mat a2 = random_general(kN, rng);
  for (int i = 0; i < kN; ++i)
    for (int j = 0; j < kN; ++j) t.inv->aux[static_cast<std::ptrdiff_t>(i) * kLd + j] = a2(i, j);
  ASSERT_TRUE(t.inv->refresh());
  EXPECT_EQ(t.inv->n, kN);
  EXPECT_LT(rel_err(leading(*t.inv), a2.inverse()), 1e-10);
  // Back to A's rows: refresh with A itself.
  const Mat as = sub(a, t.rows);
  for (int i = 0; i < kN; ++i)
    for (int j = 0; j < kN; ++j) t.inv->aux[static_cast<std::ptrdiff_t>(i) * kLd + j] = as(i, j);
  ASSERT_TRUE(t.inv->refresh());
  t.check("refresh");
  // Singular: a zero column; m must stay as it was (bitwise) and keep working.
  const std::vector<double> before = snapshot(*t.inv, kN);
  for (int i = 0; i < kN; ++i)
    for (int j = 0; j < kN; ++j) t.inv->aux[static_cast<std::ptrdiff_t>(i) * kLd + j] = j == 7 ? 0.0 : as(i, j);
  EXPECT_FALSE(t.inv->refresh());
  EXPECT_EQ(t.inv->n, kN);
  EXPECT_TRUE(snapshot(*t.inv, kN) == before) << "m changed by a refused refresh";
  // Singular by a NaN.
  for (int i = 0; i < kN; ++i)
    for (int j = 0; j < kN; ++j) t.inv->aux[static_cast<std::ptrdiff_t>(i) * kLd + j] = as(i, j);
  t.inv->aux[3 * kLd + 4] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(t.inv->refresh());
  EXPECT_TRUE(snapshot(*t.inv, kN) == before);
  // The kept inverse goes on being updated correctly (rows[p] == p: they were appended in order).
  t.remove({0, 17, 59});
  t.append({17, 0});
}

TEST(Inverse, EmptyAndFirstRow) {
  Inverse inv;
  EXPECT_EQ(inv.n, 0);
  std::vector<double> b(3 * static_cast<std::size_t>(kLd), 0.0), c = b;
  const double d[9] = {4, 1, 0, 2, 3, 0, 0, 0, 0};  // non-symmetric 2 x 2
  double info = 0;
  ASSERT_TRUE(inv.append(b.data(), c.data(), d, 2, &info));
  EXPECT_EQ(info, 1.0) << "nothing to repeat: all of the diagonal is new";
  ASSERT_EQ(inv.n, 2);
  Mat ref(2, 2);
  ref << 4, 1, 2, 3;
  EXPECT_LT(rel_err(leading(inv), ref.inverse()), 1e-15);
  int from[3], to[3];
  const int rows[] = {0, 1};
  EXPECT_EQ(inv.remove(rows, 2, from, to), 0);
  EXPECT_EQ(inv.n, 0);
}

}  // namespace
}  // namespace tensorhap::rt::detail
