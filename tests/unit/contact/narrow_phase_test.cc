// The narrow phase (narrow_phase.h: libccd's MPR) against the exact answer, distance(core, triangle) < r, for
// spheres and capsules in many random placements at two scales (away from the boundary by 1e-6 r, where MPR is
// approximate); and the exact geometry of geometry.h it is compared with, against brute force: the closest points
// point-triangle, segment-segment and segment-triangle (convex minimizations searched directly), the core's
// closest point, and exit_along, the ray's exit from the tool, against bisection.
#include "narrow_phase.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <iomanip>
#include <limits>
#include <random>

#include "geometry.h"

namespace tensorhap::rt::detail {
namespace {

// Minimum of a convex function on [lo, hi] (golden-section search to the resolution of doubles).
double convex_min(const std::function<double(double)>& f, double lo, double hi) {
  constexpr double g = 0.6180339887498949;
  double a = lo, b = hi, c = b - g * (b - a), d = a + g * (b - a);
  double fc = f(c), fd = f(d);
  for (int i = 0; i < 200 && b - a > 1e-15 * (1 + std::fabs(a)); ++i) {
    if (fc < fd) {
      b = d, d = c, fd = fc, c = b - g * (b - a), fc = f(c);
    } else {
      a = c, c = d, fc = fd, d = a + g * (b - a), fd = f(d);
    }
  }
  return std::min({f(lo), f(hi), fc, fd});
}

double point_triangle(const V3& p, const V3* t) {
  double w[3];
  return (closest_on_triangle(p, t[0], t[1], t[2], w) - p).norm();
}

double point_segment(const V3& p, const V3& a, const V3& b) { return (closest_on_segment(a, b, p) - p).norm(); }

struct Rng {
  std::mt19937_64 g;
  explicit Rng(std::uint64_t seed) : g(seed) {}
  double u(double lo = 0, double hi = 1) { return std::uniform_real_distribution<double>(lo, hi)(g); }
  V3 dir() {
    std::normal_distribution<double> n(0.0, 1.0);
    V3 v;
    do v = V3(n(g), n(g), n(g));
    while (v.norm() < 1e-3);
    return v.normalized();
  }
  V3 in_box(double s) { return V3(u(-s, s), u(-s, s), u(-s, s)); }
  // A triangle of size ~s around c: generic, or (one in five) thin: its third vertex `thin` s off the first edge.
  void triangle(const V3& c, double s, V3* t, double thin = 0) {
    for (int i = 0; i < 3; ++i) t[i] = c + in_box(s);
    if (thin > 0 && u() < 0.2) t[2] = t[0] + u(0.0, 1.0) * (t[1] - t[0]) + thin * s * dir();
  }
  // A point on triangle t (random barycentric weights).
  V3 on(const V3* t) {
    double a = u(), b = u();
    if (a + b > 1) a = 1 - a, b = 1 - b;
    return t[0] + a * (t[1] - t[0]) + b * (t[2] - t[0]);
  }
};

TEST(Geometry, ClosestOnTriangleIsTheMinimizer) {
  // y is the closest point of the convex triangle T to p iff (p - y) . (v - y) <= 0 for every vertex v.
  Rng rng(41);
  for (int i = 0; i < 20000; ++i) {
    V3 t[3];
    rng.triangle(V3::Zero(), 1.0, t, 1e-3);
    const V3 p = rng.in_box(2.0);
    double w[3];
    const V3 y = closest_on_triangle(p, t[0], t[1], t[2], w);
    ASSERT_NEAR(w[0] + w[1] + w[2], 1.0, 1e-12) << i;
    for (double wi : w) ASSERT_GE(wi, -1e-12) << i;
    ASSERT_LT((w[0] * t[0] + w[1] * t[1] + w[2] * t[2] - y).norm(), 1e-12) << i;
    for (int k = 0; k < 3; ++k) ASSERT_LE((p - y).dot(t[k] - y), 1e-10) << "sample " << i << ", vertex " << k;
  }
}

TEST(Geometry, ClosestSegmentSegmentMatchesBruteForce) {
  Rng rng(42);
  for (int i = 0; i < 5000; ++i) {
    const V3 p1 = rng.in_box(1), q1 = i % 10 == 0 ? p1 : V3(rng.in_box(1));  // some points
    const V3 p2 = rng.in_box(1);
    // Some parallel pairs.
    const V3 q2 = i % 7 == 0 ? V3(p2 + rng.u(-2, 2) * (q1 - p1)) : V3(rng.in_box(1));
    double s, t;
    closest_segment_segment(p1, q1, p2, q2, &s, &t);
    ASSERT_TRUE(s >= 0 && s <= 1 && t >= 0 && t <= 1) << i;
    const double got = (p1 + s * (q1 - p1) - (p2 + t * (q2 - p2))).norm();
    const double ref = convex_min([&](double x) { return point_segment(p1 + x * (q1 - p1), p2, q2); }, 0, 1);
    ASSERT_NEAR(got, ref, 1e-9) << "sample " << i;
  }
}

// The segment-triangle distance searched directly: the distance from a point of the segment to the triangle is
// convex along the segment.
double brute_segment_triangle(const V3& a, const V3& b, const V3* t) {
  return convex_min([&](double s) { return point_triangle(a + s * (b - a), t); }, 0, 1);
}

TEST(Geometry, ClosestSegmentTriangleMatchesBruteForce) {
  // Random segments against random (well-shaped) triangles, a fifth of them crossing (distance 0), a tenth points.
  Rng rng(43);
  int crossing = 0;
  for (int i = 0; i < 20000; ++i) {
    V3 t[3];
    rng.triangle(V3::Zero(), 1.0, t);
    V3 a = rng.in_box(1.5), b = i % 10 == 0 ? a : V3(rng.in_box(1.5));
    if (i % 5 == 1) {  // through the triangle
      const V3 x = rng.on(t), d = rng.dir();
      a = x - rng.u(0.01, 1) * d, b = x + rng.u(0.01, 1) * d;
    }
    V3 q;
    double w[3];
    const double d2 = closest_segment_triangle(a, b, t, &q, w);
    ASSERT_GE(d2, 0);
    // The points it reports: q on the segment, w a point of the triangle, at the distance it returns.
    ASSERT_LT((closest_on_segment(a, b, q) - q).norm(), 1e-12) << i;
    ASSERT_NEAR(w[0] + w[1] + w[2], 1.0, 1e-12) << i;
    for (double wi : w) ASSERT_GE(wi, -1e-12) << i;
    const V3 y = w[0] * t[0] + w[1] * t[1] + w[2] * t[2];
    ASSERT_NEAR((q - y).norm(), std::sqrt(d2), 1e-9) << i;
    const double ref = brute_segment_triangle(a, b, t);
    ASSERT_NEAR(std::sqrt(d2), ref, 1e-9) << "sample " << i << ": segment-triangle distance";
    crossing += ref < 1e-12;
  }
  EXPECT_GT(crossing, 3000);
}

TEST(Geometry, ClosestSegmentTriangleOfASegmentCrossingAThinTriangle) {
  // Segments through thin triangles (height 1/10 and 1/100 of the side, 5 mm, where the organs' meshes are):
  // the distance is 0. closest_segment_triangle accepts the plane-crossing point only when the triangle's closest
  // point to it is within an absolute 1e-12 (sqrt(1e-24 (1 + |n|^2))); on a thin triangle rounding puts it farther
  // than that even well inside, and the fallback (segment ends against the triangle, its edges against the
  // segment) cannot see an interior crossing.
  for (const double thin : {0.1, 0.01}) {
    Rng rng(thin > 0.05 ? 46 : 47);
    int wrong = 0;
    double worst = 0;
    for (int i = 0; i < 20000; ++i) {
      V3 t[3];
      for (int k = 0; k < 3; ++k) t[k] = V3(0.03, 0.03, 0.02) + rng.in_box(0.005);
      t[2] = t[0] + rng.u(0.0, 1.0) * (t[1] - t[0]) + thin * 0.005 * rng.dir();
      const V3 x = rng.on(t), d = rng.dir();
      const V3 a = x - rng.u(0.01, 1) * 0.005 * d, b = x + rng.u(0.01, 1) * 0.005 * d;
      V3 q;
      double w[3];
      const double dist = std::sqrt(closest_segment_triangle(a, b, t, &q, w));
      worst = std::max(worst, dist);
      if (dist > 1e-11 && ++wrong <= 2)
        ADD_FAILURE() << std::setprecision(17) << "thin " << thin << ", sample " << i << ": distance " << dist
                      << " m for a segment through the triangle at " << x.transpose() << " (brute force "
                      << brute_segment_triangle(a, b, t) << ")\n  tri " << t[0].transpose() << " | " << t[1].transpose()
                      << " | " << t[2].transpose() << "\n  a " << a.transpose() << "\n  b " << b.transpose();
    }
    EXPECT_EQ(wrong, 0) << "thin " << thin << ": of 20000 crossing segments, worst distance " << worst << " m";
  }
}

TEST(Geometry, CoreClosestAndDist2) {
  Rng rng(44);
  for (int i = 0; i < 5000; ++i) {
    const V3 tip = rng.in_box(1);
    const double len = i % 4 == 0 ? 0.0 : rng.u(0.01, 2);
    const Core c = make_core(tip, rng.u(0.01, 0.5), len, rng.dir());
    const V3 x = rng.in_box(2);
    double s = -1;
    const V3 q = c.closest(x, &s);
    const double ref = point_segment(x, c.a, c.b);
    ASSERT_NEAR((q - x).norm(), ref, 1e-12) << i;
    ASSERT_NEAR(std::sqrt(c.dist2(x)), ref, 1e-12) << i;
    ASSERT_NEAR((q - c.a).norm(), s, 1e-12) << i;
    ASSERT_TRUE(s >= 0 && s <= len + 1e-12) << i;
  }
}

// The exact test intersects() must agree with, and how far from its boundary the placement is (relative to r).
// The distance is the smaller of closest_segment_triangle's and the direct search's (both are distances between
// actual points, so upper bounds; the direct search is robust on thin triangles, see above).
double margin(const Core& c, const V3* t, bool* inside) {
  V3 q;
  double w[3];
  const double d =
      std::min(std::sqrt(closest_segment_triangle(c.a, c.b, t, &q, w)), brute_segment_triangle(c.a, c.b, t));
  *inside = d < c.r;
  return std::fabs(d - c.r) / c.r;
}

// Random placements of a core near a triangle at scale s (triangle size) around `centre`: anywhere near it, or
// (every other one) just off the boundary, 1e-6..1e-2 r inside or outside over the face (for a capsule, its axis
// parallel to the face).
void run_intersects(bool capsule, double s, const V3& centre, std::uint64_t seed, const char* what) {
  Rng rng(seed);
  int checked = 0, inside = 0, wrong = 0, near_boundary = 0, close = 0;
  for (int i = 0; i < 20000; ++i) {
    V3 t[3];
    rng.triangle(centre, s, t, 0.02);
    const double r = s * rng.u(0.02, 0.6);
    V3 tip = rng.on(t) + rng.u(0.0, 2.2) * r * rng.dir();
    V3 axis = rng.dir();
    if (i % 2 == 0) {
      const V3 n = (t[1] - t[0]).cross(t[2] - t[0]).normalized();
      const double delta = (rng.u() < 0.5 ? -1 : 1) * std::pow(10.0, rng.u(-6, -2));
      tip = rng.on(t) + (rng.u() < 0.5 ? -1 : 1) * (1 + delta) * r * n;
      axis = (axis - axis.dot(n) * n).normalized();
    }
    const double len = s * rng.u(0.05, 2.0);
    const Core c = capsule ? make_core(tip, r, len, axis) : make_core(tip, r, 0, V3::UnitZ());
    bool in;
    const double mg = margin(c, t, &in);
    close += mg < 1e-2;
    if (mg < 1e-6) {
      ++near_boundary;
      continue;
    }
    ++checked;
    inside += in;
    if (intersects(c, t) != in && ++wrong <= 5) {
      ADD_FAILURE() << what << " sample " << i << ": intersects " << !in << ", exact distance "
                    << brute_segment_triangle(c.a, c.b, t) << " vs r " << r << "\n  tri " << t[0].transpose() << " | "
                    << t[1].transpose() << " | " << t[2].transpose() << "\n  core " << c.a.transpose() << " -> "
                    << c.b.transpose();
    }
  }
  EXPECT_EQ(wrong, 0) << what << ": of " << checked;
  EXPECT_GT(inside, checked / 5) << what;
  EXPECT_LT(inside, checked * 4 / 5) << what;
  EXPECT_GT(close, 5000) << what << ": placements within 1e-2 r of the boundary";
  std::printf(
      "%s: %d placements (%d intersecting, %d within 1e-2 r of the boundary), %d wrong, %d skipped (within "
      "1e-6 r)\n",
      what, checked, inside, close, wrong, near_boundary);
}

TEST(NarrowPhase, SphereAgreesWithTheExactDistance) {
  run_intersects(false, 1.0, V3::Zero(), 51, "sphere, unit scale");
  run_intersects(false, 0.005, V3(0.03, 0.03, 0.02), 52, "sphere, 5 mm triangles");
}

TEST(NarrowPhase, CapsuleAgreesWithTheExactDistance) {
  run_intersects(true, 1.0, V3::Zero(), 53, "capsule, unit scale");
  run_intersects(true, 0.005, V3(0.03, 0.03, 0.02), 54, "capsule, 5 mm triangles");
}

TEST(NarrowPhase, ClearCases) {
  const V3 t[3] = {V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0)};
  EXPECT_TRUE(intersects(make_core(V3(0.2, 0.2, 0.05), 0.1, 0, V3::UnitZ()), t)) << "sphere over the face, touching";
  EXPECT_FALSE(intersects(make_core(V3(0.2, 0.2, 0.15), 0.1, 0, V3::UnitZ()), t)) << "sphere above the face";
  EXPECT_TRUE(intersects(make_core(V3(0.2, 0.2, -0.05), 0.1, 0, V3::UnitZ()), t)) << "below, touching";
  EXPECT_FALSE(intersects(make_core(V3(0.8, 0.8, 0), 0.1, 0, V3::UnitZ()), t)) << "in the plane, past the edge";
  EXPECT_TRUE(intersects(make_core(V3(0.2, 0.2, 0), 0.01, 0, V3::UnitZ()), t)) << "centre on the face";
  EXPECT_TRUE(intersects(make_core(V3(-0.05, -0.05, 0), 0.1, 0, V3::UnitZ()), t)) << "at a vertex";
  // A capsule lying parallel to the face above it, and one standing through it.
  EXPECT_TRUE(intersects(make_core(V3(-1, 0.3, 0.09), 0.1, 3, V3::UnitX()), t));
  EXPECT_FALSE(intersects(make_core(V3(-1, 0.3, 0.11), 0.1, 3, V3::UnitX()), t));
  EXPECT_TRUE(intersects(make_core(V3(0.2, 0.2, -1), 0.01, 2, V3::UnitZ()), t));
  EXPECT_FALSE(intersects(make_core(V3(0.7, 0.7, -1), 0.01, 2, V3::UnitZ()), t)) << "beside the hypotenuse";
}

// exit_along's reference: the line x + t d meets the (convex) tool in an interval; find a point of it (the line's
// point nearest the core segment) and bisect forward to where it leaves. -inf when the line misses by a margin.
double exit_reference(const Core& c, const V3& x, const V3& d, double* miss) {
  const double far = 10 * ((x - c.a).norm() + (c.b - c.a).norm() + c.r);
  double s, t;
  const V3 p = x - far * d, q = x + far * d;
  closest_segment_segment(p, q, c.a, c.b, &s, &t);
  const V3 on_line = p + s * (q - p);
  const double dist = std::sqrt(c.dist2(on_line));
  *miss = (dist - c.r) / c.r;
  if (dist >= c.r) return -std::numeric_limits<double>::infinity();
  double lo = -far + s * 2 * far, hi = lo + (c.b - c.a).norm() + 2 * c.r + 1e-9;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (c.dist2(x + mid * d) <= c.r * c.r ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

TEST(Geometry, ExitAlongMatchesBisection) {
  Rng rng(45);
  int hits = 0, misses = 0;
  double worst = 0;
  for (int i = 0; i < 20000; ++i) {
    const double r = rng.u(0.02, 0.5);
    const bool capsule = i % 2 == 1;
    const V3 axis = rng.dir();
    const Core c = make_core(rng.in_box(1), r, capsule ? rng.u(0.05, 2) : 0.0, axis);
    // Start points near the tool, inside it or not; directions random, some along the axis and across it.
    const V3 x = c.closest(rng.in_box(2)) + rng.u(0, 2.5) * r * rng.dir();
    V3 d = rng.dir();
    if (capsule && i % 10 == 1) d = (i % 20 == 1 ? 1.0 : -1.0) * axis;
    double miss;
    const double ref = exit_reference(c, x, d, &miss);
    if (std::fabs(miss) < 1e-6) continue;
    const double got = exit_along(c, x, d);
    if (std::isinf(ref)) {
      ++misses;
      ASSERT_TRUE(std::isinf(got) && got < 0) << "sample " << i << ": the line misses by " << miss << " r, got " << got;
      continue;
    }
    ++hits;
    // Grazing lines: the exit point is ill-determined (~sqrt(eps) r at the margin, less further in).
    const double tol = (miss < -0.01 ? 1e-10 : 1e-7) * r;
    ASSERT_NEAR(got, ref, tol) << "sample " << i << (capsule ? " capsule" : " sphere") << ", miss " << miss;
    worst = std::max(worst, std::fabs(got - ref) / r);
  }
  EXPECT_GT(hits, 5000);
  EXPECT_GT(misses, 2000);
  std::printf("exit_along: %d hits, %d misses, worst error %.3g r\n", hits, misses, worst);
}

TEST(Geometry, ExitAlongKnownValues) {
  const Core s = make_core(V3::Zero(), 1.0, 0, V3::UnitZ());
  EXPECT_DOUBLE_EQ(exit_along(s, V3::Zero(), V3::UnitX()), 1.0) << "from the centre";
  EXPECT_DOUBLE_EQ(exit_along(s, V3(-3, 0, 0), V3::UnitX()), 4.0) << "from outside, in front";
  EXPECT_DOUBLE_EQ(exit_along(s, V3(3, 0, 0), V3::UnitX()), -2.0) << "from outside, past it";
  EXPECT_TRUE(std::isinf(exit_along(s, V3(0, 1.5, 0), V3::UnitX()))) << "missing";
  const Core c = make_core(V3::Zero(), 0.5, 2.0, V3::UnitZ());
  EXPECT_DOUBLE_EQ(exit_along(c, V3(0, 0, 1), V3::UnitX()), 0.5) << "across the shaft";
  EXPECT_DOUBLE_EQ(exit_along(c, V3(0, 0, 1), V3::UnitZ()), 1.5) << "up the axis, out of the top sphere";
  EXPECT_DOUBLE_EQ(exit_along(c, V3(0, 0, 1), -V3::UnitZ()), 1.5) << "down the axis";
  EXPECT_NEAR(exit_along(c, V3(0.3, 0, -5), V3::UnitZ()), 5 + 2 + 0.4, 1e-12) << "parallel to the axis, off it";
}

}  // namespace
}  // namespace tensorhap::rt::detail
