#include "tensorhap/mesh/mesh.h"

namespace tensorhap::mesh {

std::string Mesh::node_name(std::size_t i) const {
  std::string s = "node " + std::to_string(i);
  if (i < node_ids.size()) s += " (id " + std::to_string(node_ids[i]) + ")";
  return s;
}

std::string Mesh::tet_name(std::size_t e) const {
  std::string s = "element " + std::to_string(e);
  if (e < tet_ids.size()) s += " (id " + std::to_string(tet_ids[e]) + ")";
  return s;
}

}  // namespace tensorhap::mesh
