#include "narrow_phase.h"

#include <ccd/ccd.h>

namespace tensorhap::rt::detail {
namespace {

// libccd support functions: a capsule (sphere when a == b) and a triangle.
struct CcdCapsule {
  V3 a, b;
  double r;
};
struct CcdTriangle {
  V3 v[3];
};
void support_capsule(const void* obj, const ccd_vec3_t* dir, ccd_vec3_t* out) {
  const auto* c = static_cast<const CcdCapsule*>(obj);
  const V3 d(dir->v[0], dir->v[1], dir->v[2]);
  const double len = d.norm();
  const V3 u = len > 0 ? V3(d / len) : V3::UnitZ();
  const V3 p = (c->b - c->a).dot(u) > 0 ? c->b : c->a;
  const V3 s = p + c->r * u;
  ccdVec3Set(out, s.x(), s.y(), s.z());
}
void support_triangle(const void* obj, const ccd_vec3_t* dir, ccd_vec3_t* out) {
  const auto* t = static_cast<const CcdTriangle*>(obj);
  const V3 d(dir->v[0], dir->v[1], dir->v[2]);
  int best = 0;
  for (int i = 1; i < 3; ++i)
    if (t->v[i].dot(d) > t->v[best].dot(d)) best = i;
  ccdVec3Set(out, t->v[best].x(), t->v[best].y(), t->v[best].z());
}
void center_capsule(const void* obj, ccd_vec3_t* out) {
  const auto* c = static_cast<const CcdCapsule*>(obj);
  const V3 m = 0.5 * (c->a + c->b);
  ccdVec3Set(out, m.x(), m.y(), m.z());
}
void center_triangle(const void* obj, ccd_vec3_t* out) {
  const auto* t = static_cast<const CcdTriangle*>(obj);
  const V3 m = (t->v[0] + t->v[1] + t->v[2]) / 3;
  ccdVec3Set(out, m.x(), m.y(), m.z());
}

}  // namespace

bool intersects(const Core& c, const V3* tri) noexcept {
  ccd_t ccd;
  CCD_INIT(&ccd);
  ccd.support1 = support_capsule;
  ccd.support2 = support_triangle;
  ccd.center1 = center_capsule;
  ccd.center2 = center_triangle;
  ccd.max_iterations = 100;
  ccd.mpr_tolerance = 1e-12 * c.r;
  const CcdCapsule cap{c.a, c.b, c.r};
  const CcdTriangle t{{tri[0], tri[1], tri[2]}};
  return ccdMPRIntersect(&cap, &t, &ccd) != 0;
}

}  // namespace tensorhap::rt::detail
