// The volume mesh as read from a file: P1 tetrahedra, optional boundary triangles with tags.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace tensorhap::mesh {

/// A triangle given in the file (Gmsh/MEDIT/VTK boundary elements), used only as a boundary tag.
struct TaggedTriangle {
  std::array<std::uint32_t, 3> v{};  ///< 0-based node positions
  std::int32_t tag = 0;              ///< physical/region tag from the file (0 when the file has none)
};

/// A mesh exactly as the file describes it. Node i is the i-th node of the file's node list (0-based position);
/// that position is how the whole project names a node. The file's own ids are kept in node_ids for display.
struct Mesh {
  std::vector<Eigen::Vector3d> nodes;              ///< coordinates, in the file's unit (no scaling applied)
  std::vector<std::int64_t> node_ids;              ///< the file's id of each node (same size as nodes)
  std::vector<std::array<std::uint32_t, 4>> tets;  ///< 0-based node positions
  std::vector<std::int64_t> tet_ids;               ///< the file's id of each tet (same size as tets)
  std::vector<std::int32_t> tet_tags;              ///< region tag per tet (0 when the file has none)
  std::vector<TaggedTriangle> triangles;           ///< boundary triangles given in the file, if any
  std::map<std::int32_t, std::string> tag_names;   ///< names of tags when the file gives them ($PhysicalNames)
  std::string source;                              ///< path or name the mesh was read from, for messages
  std::string format;                              ///< "gmsh-v1", "gmsh-v2.2", "vtk", "vtu", "tetgen", "vega", "medit"

  std::size_t num_nodes() const { return nodes.size(); }
  std::size_t num_tets() const { return tets.size(); }
  /// "node 12 (id 13)": how messages name a node.
  std::string node_name(std::size_t i) const;
  /// "element 7 (id 1201)": how messages name a tet.
  std::string tet_name(std::size_t e) const;
};

}  // namespace tensorhap::mesh
