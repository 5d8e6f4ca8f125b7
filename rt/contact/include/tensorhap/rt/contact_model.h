// The loaded organ as the contact solver sees it: rest geometry of the stored nodes, the surface triangles and the
// compliance blocks C_kn of the tensor bank (u_k = sum_n C_kn f_n for forces f_n on contact candidates n).
// Built once before the loop starts (allocates, throws); const afterwards, every accessor RT-safe.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "tensorhap/bank/bank.h"

namespace tensorhap::rt {

class ContactModel {
 public:
  /// Keeps a reference to `bank`, which must outlive the model. Throws std::invalid_argument when the bank has no
  /// candidates or no surface ("liver.bank: no contact candidates: nothing is touchable").
  explicit ContactModel(const bank::Bank& bank);

  const bank::Bank& bank() const noexcept { return bank_; }
  std::size_t num_stored() const noexcept { return rest_.size(); }
  std::size_t num_triangles() const noexcept { return bank_.triangles().size(); }
  const Eigen::Vector3d& rest(std::uint32_t k) const noexcept { return rest_[k]; }
  const Eigen::Vector3d& normal(std::uint32_t k) const noexcept { return normal_[k]; }
  /// Candidate index of stored node k, or -1 when k cannot be constrained (not touchable, fixed, interior).
  std::int32_t candidate(std::uint32_t k) const noexcept { return bank_.nodes()[k].candidate; }
  std::uint32_t stored_of_candidate(std::uint32_t c) const noexcept { return bank_.candidates()[c].stored_index; }
  const bank::Triangle& triangle(std::uint32_t t) const noexcept { return bank_.triangles()[t]; }
  /// The triangle across edge e (from vertex e to vertex (e + 1) % 3) of triangle t, or -1 on a boundary edge (or
  /// an edge shared by more than two triangles).
  std::int32_t neighbor(std::uint32_t t, int e) const noexcept {
    return neighbor_[3 * static_cast<std::size_t>(t) + static_cast<std::size_t>(e)];
  }
  /// Longest rest edge of triangle t (m).
  double triangle_size(std::uint32_t t) const noexcept { return tri_size_[t]; }
  /// Outward unit normal of triangle t at rest.
  const Eigen::Vector3d& triangle_normal(std::uint32_t t) const noexcept { return tri_normal_[t]; }
  /// Bounding sphere of triangle t at rest (centroid and the distance to its farthest vertex), for quick culls.
  const Eigen::Vector3d& triangle_center(std::uint32_t t) const noexcept { return tri_center_[t]; }
  double triangle_radius(std::uint32_t t) const noexcept { return tri_radius_[t]; }
  double length_scale_m() const noexcept { return bank_.header().length_scale_m; }
  /// Shortest rest surface edge at stored node k (m), 0 when k is on no triangle: the local element size against
  /// which a displacement is judged large (kOutsideLinear).
  double local_edge_m(std::uint32_t k) const noexcept { return local_edge_[k]; }

  /// C_kn (m/N) for stored node k and candidate c into `out`; false (and zero) when the block was pruned.
  /// O(log blocks of c). RT-safe.
  bool block(std::uint32_t k, std::uint32_t c, Eigen::Matrix3d* out) const noexcept;

  /// Triangles near the segment [a, b] (a == b: a sphere) within `radius`, from the bank's surface BVH (leaf boxes:
  /// a superset of the triangles within `radius`), written to `out`; returns their number, or out.size() + 1 when
  /// there were more than fit. RT-safe, O(log triangles + results).
  std::size_t triangles_near(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius,
                             std::span<std::uint32_t> out) const noexcept;

 private:
  const bank::Bank& bank_;
  std::vector<Eigen::Vector3d> rest_, normal_, tri_normal_, tri_center_;
  std::vector<double> tri_radius_, local_edge_, tri_size_;
  std::vector<std::int32_t> neighbor_;
};

}  // namespace tensorhap::rt
