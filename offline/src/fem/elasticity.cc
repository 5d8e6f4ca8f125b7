#include "tensorhap/fem/elasticity.h"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>

namespace tensorhap::fem {

Lame lame_from_young(double youngs_pa, double poisson) {
  Lame l;
  l.mu = youngs_pa / (2.0 * (1.0 + poisson));
  l.lambda = youngs_pa * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
  return l;
}

double shape_gradients(const std::array<Eigen::Vector3d, 4>& x, Eigen::Matrix<double, 3, 4>* grads) {
  Eigen::Matrix3d d;
  d.col(0) = x[1] - x[0];
  d.col(1) = x[2] - x[0];
  d.col(2) = x[3] - x[0];
  const double det = d.determinant();
  const double volume = det / 6.0;
  if (det == 0.0) return 0.0;
  // Rows of D^-1 are the gradients of the barycentric coordinates 1..3; the first is minus their sum.
  const Eigen::Matrix3d inv = d.inverse();
  grads->col(1) = inv.row(0).transpose();
  grads->col(2) = inv.row(1).transpose();
  grads->col(3) = inv.row(2).transpose();
  grads->col(0) = -(grads->col(1) + grads->col(2) + grads->col(3));
  return volume;
}

Eigen::Matrix<double, 12, 12> tet_stiffness(const std::array<Eigen::Vector3d, 4>& x, Lame lame) {
  Eigen::Matrix<double, 3, 4> g;
  const double v = std::abs(shape_gradients(x, &g));
  Eigen::Matrix<double, 12, 12> k;
  for (int a = 0; a < 4; ++a) {
    for (int b = 0; b < 4; ++b) {
      const Eigen::Vector3d ga = g.col(a), gb = g.col(b);
      k.block<3, 3>(3 * a, 3 * b) = v * (lame.lambda * ga * gb.transpose() + lame.mu * gb * ga.transpose() +
                                         lame.mu * ga.dot(gb) * Eigen::Matrix3d::Identity());
    }
  }
  return k;
}

Eigen::SparseMatrix<double> assemble_stiffness(const mesh::Mesh& m, const std::vector<Lame>& lame_per_tet,
                                               const std::vector<NodeSpring>& springs,
                                               const std::vector<std::int32_t>& dof_of, std::int32_t num_dofs,
                                               bool upper_only) {
  if (lame_per_tet.size() != m.tets.size()) throw std::invalid_argument("assemble_stiffness: one Lame per tet");
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(m.tets.size() * (upper_only ? 78 : 144) + springs.size() * 9);
  std::array<Eigen::Vector3d, 4> x;
  for (std::size_t e = 0; e < m.tets.size(); ++e) {
    const auto& t = m.tets[e];
    for (int a = 0; a < 4; ++a) x[a] = m.nodes[t[a]];
    const Eigen::Matrix<double, 12, 12> k = tet_stiffness(x, lame_per_tet[e]);
    for (int a = 0; a < 4; ++a) {
      const std::int32_t ra = dof_of[t[a]];
      if (ra < 0) continue;
      for (int b = 0; b < 4; ++b) {
        const std::int32_t cb = dof_of[t[b]];
        if (cb < 0) continue;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) {
            const std::int32_t r = ra + i, c = cb + j;
            if (upper_only && r > c) continue;
            trip.emplace_back(r, c, k(3 * a + i, 3 * b + j));
          }
      }
    }
  }
  for (const auto& s : springs) {
    const std::int32_t d = dof_of[s.node];
    if (d < 0) continue;  // a spring on a fixed node does nothing
    const Eigen::Matrix3d kn = s.k_n_per_m * s.direction * s.direction.transpose();
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (!upper_only || i <= j) trip.emplace_back(d + i, d + j, kn(i, j));
  }
  Eigen::SparseMatrix<double> k(num_dofs, num_dofs);
  k.setFromTriplets(trip.begin(), trip.end());
  k.makeCompressed();
  return k;
}

}  // namespace tensorhap::fem
