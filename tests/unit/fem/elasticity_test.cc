// P1 element stiffness and assembly: symmetry, rigid modes, and the patch test on distorted meshes for any nu < 0.5.
#include "tensorhap/fem/elasticity.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>

#include "../common/test_meshes.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/mesh/surface.h"

using namespace tensorhap;

namespace {

std::array<Eigen::Vector3d, 4> some_tet() {
  return {Eigen::Vector3d(0.1, 0.0, 0.02), Eigen::Vector3d(1.0, 0.1, 0.0), Eigen::Vector3d(0.2, 0.9, 0.1),
          Eigen::Vector3d(0.3, 0.2, 1.1)};
}

// Uniaxial stress sigma along x: the exact solution is linear.
Eigen::Vector3d uniaxial(const Eigen::Vector3d& p, double sigma, double e, double nu) {
  return sigma / e * Eigen::Vector3d(p.x(), -nu * p.y(), -nu * p.z());
}

}  // namespace

TEST(Elasticity, LameFromYoung) {
  const fem::Lame l = fem::lame_from_young(3000.0, 0.3);
  EXPECT_NEAR(l.mu, 3000.0 / 2.6, 1e-9);
  EXPECT_NEAR(l.lambda, 3000.0 * 0.3 / (1.3 * 0.4), 1e-9);
}

TEST(Elasticity, ElementStiffnessIsSymmetricWithSixRigidModes) {
  const auto x = some_tet();
  const auto k = fem::tet_stiffness(x, fem::lame_from_young(1e4, 0.3));
  EXPECT_LT((k - k.transpose()).norm(), 1e-12 * k.norm());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 12, 12>> es(k);
  int zeros = 0;
  for (int i = 0; i < 12; ++i) {
    EXPECT_GT(es.eigenvalues()[i], -1e-9 * es.eigenvalues()[11]);
    zeros += std::abs(es.eigenvalues()[i]) < 1e-9 * es.eigenvalues()[11];
  }
  EXPECT_EQ(zeros, 6);
  // A rigid rotation produces no force.
  const Eigen::Vector3d w(0.3, -0.5, 0.8);
  Eigen::Matrix<double, 12, 1> u;
  for (int a = 0; a < 4; ++a) u.segment<3>(3 * a) = w.cross(x[static_cast<std::size_t>(a)]);
  EXPECT_LT((k * u).norm(), 1e-12 * k.norm() * u.norm());
}

TEST(Elasticity, OrientationDoesNotChangeStiffness) {
  auto x = some_tet();
  const auto k1 = fem::tet_stiffness(x, fem::lame_from_young(1e4, 0.3));
  std::swap(x[2], x[3]);
  auto k2 = fem::tet_stiffness(x, fem::lame_from_young(1e4, 0.3));
  // Undo the node swap in DOF order.
  Eigen::Matrix<double, 12, 12> p = Eigen::Matrix<double, 12, 12>::Identity();
  p.block<3, 3>(6, 6).setZero();
  p.block<3, 3>(9, 9).setZero();
  p.block<3, 3>(6, 9).setIdentity();
  p.block<3, 3>(9, 6).setIdentity();
  EXPECT_LT((p * k2 * p - k1).norm(), 1e-12 * k1.norm());
}

// Patch test: impose the exact uniaxial-stress field on the boundary of a distorted box; the interior must
// reproduce it to 1e-9 relative, for every nu < 0.5.
class PatchTest : public ::testing::TestWithParam<double> {};

TEST_P(PatchTest, BarUnderUniaxialStressIsExact) {
  const double nu = GetParam(), e = 5e3, sigma = 100.0;
  const mesh::Mesh m = fixtures::box_mesh(6, 3, 3, 0.12, 0.04, 0.05, 0.3, 42);
  std::vector<std::uint8_t> boundary(m.num_nodes(), 0);
  for (std::size_t i = 0; i < m.num_nodes(); ++i) {
    const auto& p = m.nodes[i];
    boundary[i] = p.x() < 1e-12 || p.y() < 1e-12 || p.z() < 1e-12 || p.x() > 0.12 - 1e-12 || p.y() > 0.04 - 1e-12 ||
                  p.z() > 0.05 - 1e-12;
  }
  // All nodes free: check the interior rows of K u* (equilibrium), then solve for the interior.
  std::vector<std::int32_t> all(m.num_nodes());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<std::int32_t>(3 * i);
  const auto n = static_cast<std::int32_t>(3 * m.num_nodes());
  const std::vector<fem::Lame> lame(m.num_tets(), fem::lame_from_young(e, nu));
  const Eigen::SparseMatrix<double> k = fem::assemble_stiffness(m, lame, {}, all, n, false);
  Eigen::VectorXd u(n);
  for (std::size_t i = 0; i < m.num_nodes(); ++i)
    u.segment<3>(static_cast<Eigen::Index>(3 * i)) = uniaxial(m.nodes[i], sigma, e, nu);
  const Eigen::VectorXd f = k * u;
  double fmax = 0, finterior = 0;
  for (std::size_t i = 0; i < m.num_nodes(); ++i) {
    const double fi = f.segment<3>(static_cast<Eigen::Index>(3 * i)).norm();
    fmax = std::max(fmax, fi);
    if (!boundary[i]) finterior = std::max(finterior, fi);
  }
  EXPECT_LT(finterior, 1e-9 * fmax) << "nu = " << nu;

  // Solve with the boundary imposed: interior DOFs only.
  std::vector<std::int32_t> dof(m.num_nodes(), -1);
  std::int32_t ni = 0;
  for (std::size_t i = 0; i < m.num_nodes(); ++i)
    if (!boundary[i]) {
      dof[i] = ni;
      ni += 3;
    }
  const Eigen::SparseMatrix<double> kii = fem::assemble_stiffness(m, lame, {}, dof, ni, false);
  // rhs = -K_ib u_b = -(K u_b-only) restricted to the interior
  Eigen::VectorXd ub = u;
  for (std::size_t i = 0; i < m.num_nodes(); ++i)
    if (!boundary[i]) ub.segment<3>(static_cast<Eigen::Index>(3 * i)).setZero();
  const Eigen::VectorXd kub = k * ub;
  Eigen::VectorXd rhs(ni);
  for (std::size_t i = 0; i < m.num_nodes(); ++i)
    if (dof[i] >= 0) rhs.segment<3>(dof[i]) = -kub.segment<3>(static_cast<Eigen::Index>(3 * i));
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(kii);
  ASSERT_EQ(ldlt.info(), Eigen::Success);
  const Eigen::VectorXd ui = ldlt.solve(rhs);
  double err = 0, umax = 0;
  for (std::size_t i = 0; i < m.num_nodes(); ++i) {
    const Eigen::Vector3d exact = u.segment<3>(static_cast<Eigen::Index>(3 * i));
    umax = std::max(umax, exact.norm());
    if (dof[i] >= 0) err = std::max(err, (ui.segment<3>(dof[i]) - exact).norm());
  }
  EXPECT_LT(err, 1e-9 * umax) << "nu = " << nu;
}

// The same on the real meshes: impose the linear field on the surface, solve for the interior.
TEST(PatchTestRealMeshes, LiversReproduceUniaxialStress) {
  // (beam3_tet.veg has no interior node: every node is on its surface, so it cannot take part.)
  for (const std::string& name :
       {std::string(TENSORHAP_TEST_DATA) + "/meshes/liver.msh", std::string(TENSORHAP_TEST_DATA) + "/meshes/liver2.msh",
        std::string(TENSORHAP_SOURCE_DIR) + "/config/meshes/liver_fine.node"}) {
    const mesh::Mesh m = mesh::read_mesh(name);
    const mesh::Surface surf = mesh::extract_surface(m);
    for (double nu : {0.0, 0.3, 0.49, 0.4999}) {
      const double e = 3e3, sigma = 10.0;
      std::vector<std::int32_t> dof(m.num_nodes(), -1), all(m.num_nodes());
      std::int32_t ni = 0;
      for (std::size_t i = 0; i < m.num_nodes(); ++i) {
        all[i] = static_cast<std::int32_t>(3 * i);
        if (surf.node_of[i] < 0) {
          dof[i] = ni;
          ni += 3;
        }
      }
      ASSERT_GT(ni, 0) << name;
      const std::vector<fem::Lame> lame(m.num_tets(), fem::lame_from_young(e, nu));
      const Eigen::SparseMatrix<double> k =
          fem::assemble_stiffness(m, lame, {}, all, static_cast<std::int32_t>(3 * m.num_nodes()), false);
      const Eigen::SparseMatrix<double> kii = fem::assemble_stiffness(m, lame, {}, dof, ni, false);
      Eigen::VectorXd ub = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(3 * m.num_nodes()));
      for (std::size_t i = 0; i < m.num_nodes(); ++i)
        if (surf.node_of[i] >= 0) ub.segment<3>(static_cast<Eigen::Index>(3 * i)) = uniaxial(m.nodes[i], sigma, e, nu);
      const Eigen::VectorXd kub = k * ub;
      Eigen::VectorXd rhs(ni);
      for (std::size_t i = 0; i < m.num_nodes(); ++i)
        if (dof[i] >= 0) rhs.segment<3>(dof[i]) = -kub.segment<3>(static_cast<Eigen::Index>(3 * i));
      Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(kii);
      ASSERT_EQ(ldlt.info(), Eigen::Success) << name;
      const Eigen::VectorXd ui = ldlt.solve(rhs);
      double err = 0, umax = 0;
      for (std::size_t i = 0; i < m.num_nodes(); ++i) {
        const Eigen::Vector3d exact = uniaxial(m.nodes[i], sigma, e, nu);
        umax = std::max(umax, exact.norm());
        if (dof[i] >= 0) err = std::max(err, (ui.segment<3>(dof[i]) - exact).norm());
      }
      EXPECT_LT(err, 1e-9 * umax) << name << " nu = " << nu;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(PoissonRatios, PatchTest, ::testing::Values(0.0, 0.3, 0.45, 0.49, 0.499, 0.4999));

TEST(Elasticity, SpringAddsKnnToTheDiagonalBlock) {
  const mesh::Mesh m = fixtures::box_mesh(1, 1, 1, 1, 1, 1);
  std::vector<std::int32_t> dof(m.num_nodes());
  for (std::size_t i = 0; i < dof.size(); ++i) dof[i] = static_cast<std::int32_t>(3 * i);
  const std::vector<fem::Lame> lame(m.num_tets(), fem::lame_from_young(1e3, 0.3));
  const auto n = static_cast<std::int32_t>(3 * m.num_nodes());
  const Eigen::SparseMatrix<double> k0 = fem::assemble_stiffness(m, lame, {}, dof, n, false);
  const Eigen::Vector3d dir = Eigen::Vector3d(1, 2, 2).normalized();
  const Eigen::SparseMatrix<double> k1 = fem::assemble_stiffness(m, lame, {{3, 50.0, dir}}, dof, n, false);
  const Eigen::MatrixXd diff = Eigen::MatrixXd(k1 - k0);
  EXPECT_LT((diff.block<3, 3>(9, 9) - 50.0 * dir * dir.transpose()).norm(), 1e-12);
  EXPECT_NEAR(diff.norm(), (50.0 * dir * dir.transpose()).norm(), 1e-12);
  // Upper-only assembly holds the same upper triangle.
  const Eigen::SparseMatrix<double> ku = fem::assemble_stiffness(m, lame, {{3, 50.0, dir}}, dof, n, true);
  const Eigen::MatrixXd full(k1), up(ku);
  EXPECT_LT((Eigen::MatrixXd(full.triangularView<Eigen::Upper>()) - up).norm(), 1e-12 * full.norm());
}
