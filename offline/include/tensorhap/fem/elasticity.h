// Linear elasticity on P1 tetrahedra: element stiffness and global assembly.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <array>
#include <cstdint>
#include <vector>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::fem {

struct Lame {
  double lambda = 0;  ///< Pa
  double mu = 0;      ///< Pa (shear modulus)
};

/// Lamé parameters from Young's modulus E [Pa] and Poisson ratio nu (-1 < nu < 0.5).
Lame lame_from_young(double youngs_pa, double poisson);

/// Gradients of the four P1 shape functions (columns) and the signed volume of the tet x0..x3.
/// Returns the volume; grads is undefined when the volume is zero.
double shape_gradients(const std::array<Eigen::Vector3d, 4>& x, Eigen::Matrix<double, 3, 4>* grads);

/// 12x12 element stiffness, DOF order (node a, axis i) -> 3a+i:
/// K_ab = V [ lambda g_a g_b^T + mu g_b g_a^T + mu (g_a . g_b) I ], g = shape-function gradients.
Eigen::Matrix<double, 12, 12> tet_stiffness(const std::array<Eigen::Vector3d, 4>& x, Lame lame);

/// A spring of infinite length at a node: adds k n n^T to the node's 3x3 diagonal block (force -k (v.n) n).
struct NodeSpring {
  std::uint32_t node = 0;
  double k_n_per_m = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  ///< unit
};

/// Assembles the stiffness over free DOFs. dof_of[node] is the node's first DOF (3 consecutive) or -1 for a node
/// that is fixed or not part of the body. Returns the upper triangle only (CHOLMOD stype = 1) when upper_only,
/// else the full symmetric matrix. Coordinates in m, Lamé per element in Pa.
Eigen::SparseMatrix<double> assemble_stiffness(const mesh::Mesh& m, const std::vector<Lame>& lame_per_tet,
                                               const std::vector<NodeSpring>& springs,
                                               const std::vector<std::int32_t>& dof_of, std::int32_t num_dofs,
                                               bool upper_only);

}  // namespace tensorhap::fem
