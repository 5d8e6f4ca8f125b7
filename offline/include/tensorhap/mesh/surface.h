// The boundary surface of a tet mesh.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::mesh {

/// Local faces of a tet (v0,v1,v2,v3): face k is opposite vertex k and, for a positively oriented tet, wound so
/// that (b-a)x(c-a) points out of the tet.
inline constexpr std::array<std::array<int, 3>, 4> kTetFaces{{{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}}};

struct Surface {
  /// Faces that belong to exactly one tet, wound so that the normal (b-a)x(c-a) points out of the body,
  /// in mesh node positions. Sorted deterministically (by the owning tet, then local face).
  std::vector<std::array<std::uint32_t, 3>> triangles;
  std::vector<std::int32_t> triangle_tags;  ///< tag of the matching file triangle, or 0 when none matches
  std::vector<std::uint32_t> triangle_tet;  ///< the tet each triangle is a face of
  std::vector<std::uint8_t> triangle_face;  ///< which local face (kTetFaces index) of that tet
  std::vector<std::uint32_t> nodes;         ///< surface nodes, ascending mesh positions
  std::vector<Eigen::Vector3d> normals;     ///< unit area-weighted vertex normals, one per entry of nodes
  std::vector<std::int32_t> node_of;        ///< per mesh node: index into nodes, or -1 when interior/orphan
};

/// Extracts the boundary. Requires positively oriented tets for outward normals (fix_orientation first): the
/// winding follows each tet's own orientation, so an inverted tet gives an inward triangle.
/// A file triangle matches a surface triangle with the same node set in any order; when several file triangles
/// match, the first in file order gives the tag. Tets with out-of-range or repeated nodes are skipped (check_mesh
/// reports them). A vertex whose incident triangles have zero total area gets a zero normal. Never throws except
/// std::bad_alloc.
Surface extract_surface(const Mesh& m);

}  // namespace tensorhap::mesh
