// Shared by the mesh reader fuzz targets: runs a reader on the input, lets its InputError pass, and aborts when
// a mesh it returns breaks what every reader promises (sizes agree, indices in range, finite coordinates).
// Any other exception escapes and fails the run.
#pragma once

#include <cstdlib>
#include <string_view>

#include "tensorhap/mesh/io.h"
#include "tensorhap/util/error.h"

namespace mesh_fuzz {

inline void check(const tensorhap::mesh::Mesh& m) {
  const std::size_t n = m.nodes.size();
  bool ok = m.node_ids.size() == n && m.tet_ids.size() == m.tets.size() && m.tet_tags.size() == m.tets.size() &&
            !m.tets.empty() && !m.format.empty();
  for (const auto& x : m.nodes) ok = ok && x.allFinite();
  for (const auto& t : m.tets)
    for (auto v : t) ok = ok && v < n;
  for (const auto& t : m.triangles)
    for (auto v : t.v) ok = ok && v < n;
  if (!ok) std::abort();
}

template <class Read>
int run(Read&& read) {
  try {
    check(read());
  } catch (const tensorhap::InputError&) {
  }
  return 0;
}

inline std::string_view text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace mesh_fuzz
