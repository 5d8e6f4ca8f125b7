#include "tensorhap/rt/contact_model.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <utility>

#include "tensorhap/bank/bvh.h"

namespace tensorhap::rt {

ContactModel::ContactModel(const bank::Bank& bank) : bank_(bank) {
  if (bank.candidates().empty())
    throw std::invalid_argument(bank.name() + ": no contact candidates: nothing is touchable");
  if (bank.triangles().empty()) throw std::invalid_argument(bank.name() + ": no surface triangles");
  const auto nodes = bank.nodes();
  rest_.resize(nodes.size());
  normal_.resize(nodes.size());
  for (std::size_t k = 0; k < nodes.size(); ++k) {
    rest_[k] = Eigen::Vector3d(nodes[k].position[0], nodes[k].position[1], nodes[k].position[2]);
    normal_[k] = Eigen::Vector3d(nodes[k].normal[0], nodes[k].normal[1], nodes[k].normal[2]);
  }
  const auto tris = bank.triangles();
  tri_normal_.resize(tris.size());
  tri_center_.resize(tris.size());
  tri_radius_.resize(tris.size());
  local_edge_.assign(nodes.size(), 0.0);
  tri_size_.assign(tris.size(), 0.0);
  neighbor_.assign(3 * tris.size(), -1);
  // Each edge's triangles (with the edge's index in each); two of them are neighbours.
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<std::pair<std::uint32_t, int>>> edges;
  for (std::size_t t = 0; t < tris.size(); ++t) {
    const Eigen::Vector3d& a = rest_[tris[t].v[0]];
    const Eigen::Vector3d& b = rest_[tris[t].v[1]];
    const Eigen::Vector3d& c = rest_[tris[t].v[2]];
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const double len = n.norm();
    tri_normal_[t] = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
    tri_center_[t] = (a + b + c) / 3;
    tri_radius_[t] = std::max({(a - tri_center_[t]).norm(), (b - tri_center_[t]).norm(), (c - tri_center_[t]).norm()});
    for (int i = 0; i < 3; ++i) {
      const std::uint32_t v = tris[t].v[i], w = tris[t].v[(i + 1) % 3];
      const double e = (rest_[v] - rest_[w]).norm();
      tri_size_[t] = std::max(tri_size_[t], e);
      for (std::uint32_t x : {v, w})
        if (e > 0 && (local_edge_[x] == 0 || e < local_edge_[x])) local_edge_[x] = e;
      edges[{std::min(v, w), std::max(v, w)}].emplace_back(static_cast<std::uint32_t>(t), i);
    }
  }
  for (const auto& [edge, ts] : edges)
    if (ts.size() == 2)
      for (int k = 0; k < 2; ++k)
        neighbor_[3 * static_cast<std::size_t>(ts[k].first) + static_cast<std::size_t>(ts[k].second)] =
            static_cast<std::int32_t>(ts[1 - k].first);
}

bool ContactModel::block(std::uint32_t k, std::uint32_t c, Eigen::Matrix3d* out) const noexcept {
  const std::int64_t b = bank_.find_block(c, k);
  if (b < 0) {
    out->setZero();
    return false;
  }
  double m[9];
  bank_.block(static_cast<std::uint64_t>(b), m);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) (*out)(i, j) = m[3 * i + j];
  return true;
}

std::size_t ContactModel::triangles_near(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius,
                                         std::span<std::uint32_t> out) const noexcept {
  // The bank's surface BVH; its leaves are boxes, so the result may include triangles a little farther away.
  // When the buffer is too small the count says so (callers flag kNearTruncated).
  bool truncated = false;
  const std::size_t n = bank::query_capsule(bank_, a.data(), b.data(), radius, out.data(), out.size(), &truncated);
  return truncated ? out.size() + 1 : n;
}

}  // namespace tensorhap::rt
