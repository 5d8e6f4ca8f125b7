#include "tensorhap/mesh/surface.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <utility>

namespace tensorhap::mesh {
namespace {

using Key = std::array<std::uint32_t, 3>;

Key sorted(Key k) {
  std::sort(k.begin(), k.end());
  return k;
}

struct FaceRec {
  Key key;
  std::uint32_t tet;
  std::uint8_t local;
  auto operator<=>(const FaceRec&) const = default;
};

}  // namespace

Surface extract_surface(const Mesh& m) {
  Surface s;
  const std::size_t n = m.num_nodes(), nt = m.num_tets();

  std::vector<FaceRec> faces;
  faces.reserve(4 * nt);
  for (std::size_t e = 0; e < nt; ++e) {
    const auto& t = m.tets[e];
    if (!std::all_of(t.begin(), t.end(), [n](std::uint32_t v) { return v < n; })) continue;
    if (t[0] == t[1] || t[0] == t[2] || t[0] == t[3] || t[1] == t[2] || t[1] == t[3] || t[2] == t[3]) continue;
    for (std::uint8_t k = 0; k < 4; ++k)
      faces.push_back(
          {sorted({t[kTetFaces[k][0]], t[kTetFaces[k][1]], t[kTetFaces[k][2]]}), static_cast<std::uint32_t>(e), k});
  }
  std::sort(faces.begin(), faces.end());

  // A face in exactly one tet is boundary; the (tet, local face) pairs then give the documented order.
  std::vector<std::pair<std::uint32_t, std::uint8_t>> owners;
  for (std::size_t i = 0; i < faces.size();) {
    std::size_t j = i + 1;
    while (j < faces.size() && faces[j].key == faces[i].key) ++j;
    if (j - i == 1) owners.emplace_back(faces[i].tet, faces[i].local);
    i = j;
  }
  faces = {};
  std::sort(owners.begin(), owners.end());

  // File triangles by node set; stable so that the first in file order wins among equal sets.
  std::vector<std::pair<Key, std::int32_t>> tagged;
  tagged.reserve(m.triangles.size());
  for (const TaggedTriangle& tri : m.triangles) tagged.emplace_back(sorted(tri.v), tri.tag);
  std::stable_sort(tagged.begin(), tagged.end(), [](const auto& a, const auto& b) { return a.first < b.first; });

  const std::size_t nb = owners.size();
  s.triangles.reserve(nb);
  s.triangle_tags.reserve(nb);
  s.triangle_tet.reserve(nb);
  s.triangle_face.reserve(nb);
  for (const auto& [e, k] : owners) {
    const auto& t = m.tets[e];
    const Key tri{t[kTetFaces[k][0]], t[kTetFaces[k][1]], t[kTetFaces[k][2]]};
    const Key key = sorted(tri);
    auto it = std::lower_bound(tagged.begin(), tagged.end(), key,
                               [](const std::pair<Key, std::int32_t>& a, const Key& b) { return a.first < b; });
    s.triangles.push_back(tri);
    s.triangle_tags.push_back(it != tagged.end() && it->first == key ? it->second : 0);
    s.triangle_tet.push_back(e);
    s.triangle_face.push_back(k);
  }

  s.node_of.assign(n, -1);
  for (const Key& tri : s.triangles)
    for (std::uint32_t v : tri) s.node_of[v] = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (s.node_of[i] == 0) {
      s.node_of[i] = static_cast<std::int32_t>(s.nodes.size());
      s.nodes.push_back(static_cast<std::uint32_t>(i));
    }

  // The cross product's length is twice the triangle's area, which is exactly the weight wanted.
  s.normals.assign(s.nodes.size(), Eigen::Vector3d::Zero());
  for (const Key& tri : s.triangles) {
    const Eigen::Vector3d& a = m.nodes[tri[0]];
    const Eigen::Vector3d w = (m.nodes[tri[1]] - a).cross(m.nodes[tri[2]] - a);
    for (std::uint32_t v : tri) s.normals[static_cast<std::size_t>(s.node_of[v])] += w;
  }
  for (Eigen::Vector3d& nv : s.normals) {
    const double len = nv.norm();
    nv = len > 0 && std::isfinite(len) ? Eigen::Vector3d(nv / len) : Eigen::Vector3d::Zero();
  }
  return s;
}

}  // namespace tensorhap::mesh
