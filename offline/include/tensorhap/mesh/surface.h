// The boundary surface of a tet mesh.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::mesh {

struct Surface {
  /// Faces that belong to exactly one tet, wound so that the normal (b-a)x(c-a) points out of the body,
  /// in mesh node positions. Sorted deterministically (by the owning tet, then local face).
  std::vector<std::array<std::uint32_t, 3>> triangles;
  std::vector<std::int32_t> triangle_tags;  ///< tag of the matching file triangle, or 0 when none matches
  std::vector<std::uint32_t> nodes;         ///< surface nodes, ascending mesh positions
  std::vector<Eigen::Vector3d> normals;     ///< unit area-weighted vertex normals, one per entry of nodes
  std::vector<std::int32_t> node_of;        ///< per mesh node: index into nodes, or -1 when interior/orphan
};

/// Extracts the boundary. Requires positively oriented tets for outward normals (fix_orientation first).
Surface extract_surface(const Mesh& m);

}  // namespace tensorhap::mesh
