// The narrow phase: does a tool intersect a (deformed) surface triangle? libccd's MPR, which works for any convex
// tool shape; the contact geometry itself (closest points, normals) is computed exactly in geometry.h, because the
// constraints must be continuous in the tool's pose. Private to rt/contact; RT-safe.
#pragma once

#include "geometry.h"

namespace tensorhap::rt::detail {

/// True when the tool (core c, radius c.r) and the triangle tri[0..2] intersect.
bool intersects(const Core& c, const V3* tri) noexcept;

}  // namespace tensorhap::rt::detail
