// Closest-point queries for the contact solver (after Ericson, "Real-Time Collision Detection", ch. 5) and the
// tool's core. Private to rt/contact; every function RT-safe.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

namespace tensorhap::rt::detail {

using V3 = Eigen::Vector3d;

/// Closest point on segment [a, b] to p, as a + t (b - a).
inline V3 closest_on_segment(const V3& a, const V3& b, const V3& p, double* t_out = nullptr) noexcept {
  const V3 d = b - a;
  const double dd = d.squaredNorm();
  const double t = dd > 0 ? std::clamp((p - a).dot(d) / dd, 0.0, 1.0) : 0.0;
  if (t_out) *t_out = t;
  return a + t * d;
}

/// Closest point on triangle abc to p; bary gets its barycentric weights (sum 1, all >= 0).
inline V3 closest_on_triangle(const V3& p, const V3& a, const V3& b, const V3& c, double bary[3]) noexcept {
  const V3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return bary[0] = 1, bary[1] = 0, bary[2] = 0, a;
  const V3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bary[0] = 0, bary[1] = 1, bary[2] = 0, b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    bary[0] = 1 - v, bary[1] = v, bary[2] = 0;
    return a + v * ab;
  }
  const V3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return bary[0] = 0, bary[1] = 0, bary[2] = 1, c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    bary[0] = 1 - w, bary[1] = 0, bary[2] = w;
    return a + w * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    bary[0] = 0, bary[1] = 1 - w, bary[2] = w;
    return b + w * (c - b);
  }
  const double denom = 1 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  bary[0] = 1 - v - w, bary[1] = v, bary[2] = w;
  return a + ab * v + ac * w;
}

/// Closest points between segments [p1, q1] and [p2, q2]: c1 = p1 + s d1, c2 = p2 + t d2.
inline void closest_segment_segment(const V3& p1, const V3& q1, const V3& p2, const V3& q2, double* s_out,
                                    double* t_out) noexcept {
  const V3 d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  if (a <= 1e-300 && e <= 1e-300) {
  } else if (a <= 1e-300) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= 1e-300) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > 0 ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0, s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1, s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  *s_out = s, *t_out = t;
}

/// Closest points between segment [a, b] (a == b: a point) and triangle tri[0..2]. Returns the squared distance;
/// q_seg is the point on the segment, bary the weights of the point on the triangle.
inline double closest_segment_triangle(const V3& a, const V3& b, const V3* tri, V3* q_seg, double bary[3]) noexcept {
  double best = 0;
  // The segment crossing the triangle: distance zero at the crossing.
  const V3 n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
  const double da = n.dot(a - tri[0]), db = n.dot(b - tri[0]);
  if ((da <= 0 && db >= 0) || (da >= 0 && db <= 0)) {
    if (da != db) {
      const V3 x = a + (da / (da - db)) * (b - a);
      double w[3];
      const V3 y = closest_on_triangle(x, tri[0], tri[1], tri[2], w);
      // Off the triangle by no more than the crossing's rounding (relative to the sizes involved): it crosses.
      const double scale2 = (tri[1] - tri[0]).squaredNorm() + (tri[2] - tri[0]).squaredNorm() + (b - a).squaredNorm();
      if ((y - x).squaredNorm() <= 1e-18 * scale2) {
        *q_seg = x;
        std::copy(w, w + 3, bary);
        return 0;
      }
    }
  }
  // Otherwise the minimum is at a segment end against the triangle or at a triangle edge against the segment.
  double w[3];
  V3 y = closest_on_triangle(a, tri[0], tri[1], tri[2], w);
  best = (y - a).squaredNorm();
  *q_seg = a;
  std::copy(w, w + 3, bary);
  if ((b - a).squaredNorm() == 0) return best;
  y = closest_on_triangle(b, tri[0], tri[1], tri[2], w);
  if (const double d = (y - b).squaredNorm(); d < best) {
    best = d, *q_seg = b;
    std::copy(w, w + 3, bary);
  }
  for (int e = 0; e < 3; ++e) {
    const V3& p = tri[e];
    const V3& q = tri[(e + 1) % 3];
    double s, t;
    closest_segment_segment(a, b, p, q, &s, &t);
    const V3 c1 = a + s * (b - a), c2 = p + t * (q - p);
    if (const double d = (c1 - c2).squaredNorm(); d < best) {
      best = d, *q_seg = c1;
      bary[0] = bary[1] = bary[2] = 0;
      bary[e] = 1 - t;
      bary[(e + 1) % 3] = t;
    }
  }
  return best;
}

/// A tool's core: the segment [a, b] (a == b: a sphere) and the radius around it.
struct Core {
  V3 a = V3::Zero(), b = V3::Zero();  // the tool's core segment (a == b: sphere)
  double r = 0;
  V3 d = V3::Zero();  // b - a
  double inv_dd = 0;  // 1 / |b - a|^2, 0 for a sphere
  /// Squared distance from x to the core segment (the hot test of the near-node loops: kept inline).
  double dist2(const V3& x) const noexcept {
    const V3 ax = x - a;
    const double t = std::clamp(ax.dot(d) * inv_dd, 0.0, 1.0);
    return (ax - t * d).squaredNorm();
  }
  /// The closest core point to x, and its parameter along the segment (m from a).
  V3 closest(const V3& x, double* s_m = nullptr) const noexcept {
    const double t = std::clamp((x - a).dot(d) * inv_dd, 0.0, 1.0);
    if (s_m) *s_m = t * std::sqrt(d.squaredNorm());
    return a + t * d;
  }
};

/// The core of a tool of radius r whose tip is at `tip`, shaft (length_m along axis) if it is a capsule.
inline Core make_core(const V3& tip, double r, double length_m, const V3& axis) noexcept {
  Core c;
  c.a = c.b = tip;
  c.r = r;
  if (length_m > 0) {
    c.b = tip + length_m * axis;
    c.d = c.b - c.a;
    c.inv_dd = 1 / c.d.squaredNorm();
  }
  return c;
}

/// How far point x must move along the unit direction d to leave the tool on the far side (> 0: x is inside the
/// tool's shadow along d and this deep; the line x + t d leaves the tool at t = the result). -infinity when the
/// line misses the tool. Exact for a capsule: the latest exit of the line from its two end spheres and its cylinder.
inline double exit_along(const Core& c, const V3& x, const V3& d) noexcept {
  double best = -std::numeric_limits<double>::infinity();
  auto sphere = [&](const V3& p) {
    const V3 m = x - p;
    const double b = m.dot(d), cc = m.squaredNorm() - c.r * c.r, disc = b * b - cc;
    if (disc >= 0) best = std::max(best, -b + std::sqrt(disc));
  };
  sphere(c.a);
  if (c.inv_dd == 0) return best;
  sphere(c.b);
  // The cylinder of axis u through a: |(x + t d - a) x u| = r.
  const V3 u = c.d * std::sqrt(c.inv_dd);
  const V3 m = x - c.a;
  const V3 dp = d - d.dot(u) * u, mp = m - m.dot(u) * u;
  const double A = dp.squaredNorm(), B = mp.dot(dp), C = mp.squaredNorm() - c.r * c.r;
  if (A > 1e-300) {
    const double disc = B * B - A * C;
    if (disc >= 0) {
      const double t = (-B + std::sqrt(disc)) / A;
      const double s = (m + t * d).dot(u);
      if (s >= 0 && s * s <= c.d.squaredNorm()) best = std::max(best, t);
    }
  }
  return best;
}

/// Where the tool surface is relative to surface point x with outward organ normal `out`: `n` is the direction the
/// tool pushes the organ (from the core towards x; -out when the core has passed x's tangent plane), `depth` how far
/// x is inside the tool along n (> 0: inside), q the closest core point.
inline void probe(const Core& c, const V3& x, const V3& out, V3* n, double* depth, V3* q) noexcept {
  *q = c.closest(x);
  const V3 dx = x - *q;
  const double dist = dx.norm();
  if (dist > 1e-9 * c.r && dx.dot(out) < 0) {
    *n = dx / dist;
    *depth = c.r - dist;
  } else {
    *n = -out;
    *depth = c.r + dx.dot(out);
  }
}

}  // namespace tensorhap::rt::detail
