// 1 ... 64 contact points, adjacent and coincident, in rt/contact's small dense solve (rt/contact/src/dense.h,
// the regularization of ContactConfig, kIllConditioned):
//  - a sticky sphere of growing radius pressed 2 mm into the 6 x 6 x 2 cm block of the contact tests touches 1 to
//    64 adjacent grid nodes (4.6 mm apart; the 64-point cap then binds and says so, kCapReached). Forces stay
//    finite and are the exact multi-contact answer of the offline formula (builder::bank_response) for the
//    displacements the points have, within 1e-12; the points miss their sticky targets by at most 1e-8 of the
//    press (the regularization, 1e-10 of the mean diagonal, times the condition of C_SS, which is printed);
//  - a tool centred over a node makes its interpolated tip point coincide with the node point (two identical
//    constraint rows, an exactly singular system): the solve regularizes, reports kIllConditioned and a tiny
//    pivot ratio, and splits the force between the two (no NaN, the total equals the one-node answer); also on
//    ticks that reuse the factor of an earlier one (a steady press), which used to report a ratio of 1;
//  - the offline formula (builder::bank_response, no regularization) refuses the same node twice by name;
//  - the dense kernels on a system with duplicated rows: without a shift the Cholesky refuses (false, no NaN),
//    with the solver's shift it succeeds and its pivot ratio says how ill-conditioned the system is.
// Reproduce: ctest --test-dir build -R extremes_contact_nodes_test -V (docs/extremes.md).
#include "../unit/contact/contact_fixture.h"
#include "dense.h"
#include "extremes_common.h"

namespace tensorhap::extremes {
namespace {

using rt::testing::Block;
using V3 = Eigen::Vector3d;

Block& block() {
  static Block b("extremes-contact-nodes");
  return b;
}

TEST(Extremes, OneToSixtyFourAdjacentContactPointsStayExact) {
  Block& b = block();
  const builder::BankRef bank = builder::BankRef::of(*b.bank);
  const std::uint32_t k0 = b.top_node(0.03, 0.03);
  rt::ContactConfig cfg;
  cfg.law = rt::ContactLaw::kSticky;
  cfg.tip_points = false;
  cfg.max_points = rt::kMaxPoints;
  std::printf("\nSticky sphere pressed 2 mm at the block centre (nodes 4.6 mm apart), node points only, cap %d\n",
              cfg.max_points);
  std::printf("%10s %7s %12s %12s %12s %12s %12s %8s\n", "radius (m)", "points", "|F| (N)", "pivot ratio", "cond(C_SS)",
              "vs offline", "target miss", "status");
  int most = 0;
  bool capped = false;
  for (double radius : {1e-4, 4e-3, 8e-3, 0.015, 0.03, 0.06, 0.1, 0.15, 0.3}) {
    rt::ToolSpec tool;
    tool.radius_m = radius;
    const rt::ToolSpec tools[] = {tool};
    rt::ContactSolver solver(*b.contact, cfg, tools);
    auto st = std::make_unique<rt::ContactState>(*b.contact);
    const V3 touch = b.contact->rest(k0) + V3(0, 0, radius - 1e-7);
    rt::ToolPose pose{touch, true};
    for (int tick = 0; tick <= 20; ++tick) {  // a ramp, so points are taken as the tool reaches them
      pose.tip_m = touch - V3(0, 0, 2e-3 * tick / 20.0);
      solver.step(std::span(&pose, 1), st.get());
    }
    ASSERT_GT(st->num_points, 0);
    EXPECT_FALSE(st->status & rt::kSolveFailed) << "radius " << radius;
    ASSERT_TRUE(st->tools[0].force_N.allFinite()) << "radius " << radius;
    builder::ContactSet s;
    for (int p = 0; p < st->num_points; ++p) {
      const rt::ContactPoint& pt = st->points[static_cast<std::size_t>(p)];
      ASSERT_TRUE(pt.force_N.allFinite());
      ASSERT_EQ(pt.num_nodes, 1);
      s.nodes.push_back(b.bank->nodes()[pt.node[0]].mesh_index);
      s.disp_m.push_back(pt.disp_m);
    }
    const builder::Response ref = builder::bank_response(bank, s, false);
    // How far the points miss their sticky targets (tool tip + anchor): the regularization's price, ~ its 1e-10
    // times the condition of C_SS, relative to the 2 mm press.
    double miss = 0;
    for (int p = 0; p < st->num_points; ++p) {
      const rt::ContactPoint& pt = st->points[static_cast<std::size_t>(p)];
      miss = std::max(miss, (b.contact->rest(pt.node[0]) + pt.disp_m - (pose.tip_m + pt.anchor)).norm() / 2e-3);
    }
    double err = 0, fmax = 0;
    for (int p = 0; p < st->num_points; ++p) {
      err = std::max(
          err, (st->points[static_cast<std::size_t>(p)].force_N - ref.force_n[static_cast<std::size_t>(p)]).norm());
      fmax = std::max(fmax, ref.force_n[static_cast<std::size_t>(p)].norm());
    }
    // cond(C_SS) of these nodes, for the table (2-norm, from its eigenvalues).
    const std::size_t n = s.nodes.size();
    Eigen::MatrixXd css(3 * n, 3 * n);
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = 0; j < n; ++j)
        css.block<3, 3>(static_cast<Eigen::Index>(3 * i), static_cast<Eigen::Index>(3 * j)) =
            bank.c_kn(static_cast<std::uint32_t>(bank.candidate_of_mesh_node(s.nodes[j])), st->points[i].node[0]);
    const Eigen::VectorXd ev =
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (css + css.transpose())).eigenvalues();
    const double cond = ev.maxCoeff() / ev.minCoeff();
    std::printf("%10.3g %7d %12.5e %12.3e %12.3e %12.3e %12.3e %8u\n", radius, st->num_points,
                st->tools[0].force_N.norm(), st->min_pivot_ratio, cond, err / fmax, miss, st->status);
    EXPECT_LE(err, 1e-12 * fmax) << "radius " << radius << ", " << st->num_points << " points";
    EXPECT_LE(miss, 1e-8) << "radius " << radius << ": the regularization must not move the points visibly";
    most = std::max(most, st->num_points);
    capped = capped || (st->status & rt::kCapReached);
  }
  std::fflush(stdout);
  EXPECT_EQ(most, rt::kMaxPoints) << "the sweep must reach the 64-point ceiling";
  EXPECT_TRUE(capped) << "a tool touching more nodes than the cap must say kCapReached";
}

TEST(Extremes, CoincidentTipAndNodePointsSplitTheForce) {
  Block& b = block();
  const builder::BankRef bank = builder::BankRef::of(*b.bank);
  const std::uint32_t k0 = b.top_node(0.03, 0.03);
  std::printf("\nA tool centred over a node: tip point on the node's vertex (weights 1, 0, 0) + the node point\n");
  std::printf("%12s %7s %12s %12s %12s %12s %8s\n", "law", "points", "|F| (N)", "pivot ratio", "|f_tip|/|F|",
              "vs 1 node", "status");
  for (rt::ContactLaw law : {rt::ContactLaw::kSticky, rt::ContactLaw::kFrictionless}) {
    rt::ContactConfig cfg;
    cfg.law = law;
    cfg.tip_points = true;
    rt::ToolSpec tool;
    tool.radius_m = 1e-4;  // smaller than the grid: touches the one node only
    const rt::ToolSpec tools[] = {tool};
    rt::ContactSolver solver(*b.contact, cfg, tools);
    auto st = std::make_unique<rt::ContactState>(*b.contact);
    const V3 touch = b.contact->rest(k0) + V3(0, 0, tool.radius_m - 1e-7);
    rt::ToolPose pose{touch, true};
    for (int tick = 0; tick <= 10; ++tick) {
      pose.tip_m = touch - V3(0, 0, 1e-3 * tick / 10.0);
      solver.step(std::span(&pose, 1), st.get());
    }
    const V3 total = st->tools[0].force_N;
    ASSERT_TRUE(total.allFinite());
    EXPECT_FALSE(st->status & rt::kSolveFailed);
    const rt::ContactPoint* tip = nullptr;
    const rt::ContactPoint* node_pt = nullptr;
    for (int p = 0; p < st->num_points; ++p) {
      const rt::ContactPoint& pt = st->points[static_cast<std::size_t>(p)];
      ASSERT_TRUE(pt.force_N.allFinite());
      (pt.tip ? tip : node_pt) = &pt;
    }
    // The exact one-node answer for the node's displacement: the points share it.
    ASSERT_NE(node_pt, nullptr);
    builder::ContactSet s;
    s.nodes = {b.bank->nodes()[k0].mesh_index};
    s.disp_m = {node_pt->disp_m};
    const builder::Response ref = builder::bank_response(bank, s, false);
    const double share = tip ? tip->force_N.norm() / total.norm() : 0.0;
    const bool sticky = law == rt::ContactLaw::kSticky;
    // Sticky imposes the whole displacement; frictionless only its normal part, so compare the normal force.
    const double err = sticky ? (total + ref.force_n[0]).norm() / ref.force_n[0].norm()
                              : std::abs(total.z() + ref.force_n[0].z()) / std::abs(ref.force_n[0].z());
    std::printf("%12s %7d %12.5e %12.3e %12.3f %12.3e %8u\n", sticky ? "sticky" : "frictionless", st->num_points,
                total.norm(), st->min_pivot_ratio, share, err, st->status);
    if (sticky) {
      // Two identical 3-row constraints: exactly singular without the regularization. The last ticks reused the
      // factor (the points did not change); one more at the same pose must still report it.
      EXPECT_GT(st->reused_rows, 0u) << "the ramp should have reused the factor";
      solver.step(std::span(&pose, 1), st.get());
      EXPECT_TRUE(st->status & rt::kIllConditioned) << "a reused factor keeps its conditioning report";
      ASSERT_EQ(st->num_points, 2) << "the node point and the tip point";
      ASSERT_NE(tip, nullptr);
      EXPECT_TRUE(st->status & rt::kIllConditioned) << "two identical constraints must be reported";
      EXPECT_LT(st->min_pivot_ratio, 1e-8);
      EXPECT_NEAR(share, 0.5, 1e-3) << "the regularized solve splits the force between coincident points";
      EXPECT_LE(err, 1e-6) << "the pair carries the one-node force";
    } else {
      // One normal row each: the active set keeps one or both; either way the total is the one-node answer.
      if (st->num_points == 2) {
        EXPECT_TRUE(st->status & rt::kIllConditioned);
      }
      EXPECT_LE(err, 1e-2) << "the frictionless normal force (the node may slide: the reference does not)";
    }
  }
  std::fflush(stdout);
}

TEST(Extremes, OfflineResponseRefusesACoincidentNodeByName) {
  // The offline formula has no regularization: the same node twice would make C_SS exactly singular, so it is
  // refused in one line naming the node (tensorhap-build query refuses it the same way).
  Block& b = block();
  const builder::BankRef bank = builder::BankRef::of(*b.bank);
  const std::uint32_t n = b.bank->nodes()[b.top_node(0.03, 0.03)].mesh_index;
  builder::ContactSet s;
  s.nodes = {n, b.bank->nodes()[b.top_node(0.035, 0.03)].mesh_index, n};
  s.disp_m.assign(3, V3(0, 0, -1e-3));
  const std::string msg = error_of([&] { builder::bank_response(bank, s, true); });
  std::printf("\nbank_response with node %u twice: %s\n", n, msg.c_str());
  EXPECT_TRUE(contains(msg, "node " + std::to_string(n) + " is given twice")) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos);
}

TEST(Extremes, DenseKernelsRefuseOrRegularizeADuplicatedRow) {
  constexpr int kLd = 6;
  // [A A; A A] with A SPD: rank 3 of 6, the system two coincident points give.
  const double a[3][3] = {{2.0, 0.3, 0.1}, {0.3, 1.5, 0.2}, {0.1, 0.2, 1.0}};
  auto system = [&](double shift) {
    std::vector<double> w(kLd * kLd, 0.0);
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) w[static_cast<std::size_t>(i * kLd + j)] = a[i % 3][j % 3] + (i == j ? shift : 0.0);
    return w;
  };
  std::printf("\nDense kernels on [A A; A A] (two coincident points), diagonal shift eps * mean diagonal\n");
  std::printf("%10s %10s %12s %12s %14s %14s\n", "eps", "cholesky", "pivot ratio", "lu", "x1 - x2 (rel)",
              "x1 + x2 err");
  for (double eps : {0.0, 1e-16, 1e-10, 1e-6}) {
    const double shift = eps * 1.5;  // mean diagonal of A
    std::vector<double> w = system(shift);
    double ratio = -1;
    const bool ok = rt::detail::cholesky_factor(w.data(), 6, kLd, &ratio);
    std::vector<double> lu = system(shift);
    int piv[6];
    double lu_ratio = -1;
    const bool lu_ok = rt::detail::lu_factor(lu.data(), 6, kLd, piv, &lu_ratio);
    double split = -1, sum = -1;
    if (ok) {
      double x[6] = {1e-3, 0, -2e-3, 1e-3, 0, -2e-3};  // both points imposed the same displacement
      rt::detail::cholesky_solve(w.data(), 6, kLd, x);
      for (double v : x) EXPECT_TRUE(std::isfinite(v)) << "eps " << eps;
      // The pair's total x1 + x2 is determined (A (x1 + x2) = d, up to the shift); the split between them only by
      // the shift, so its rounding error is about 1e-16 / eps.
      const Eigen::Matrix3d am = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&a[0][0]);
      const Eigen::Vector3d want = am.inverse() * Eigen::Vector3d(1e-3, 0, -2e-3);
      const Eigen::Vector3d got(x[0] + x[3], x[1] + x[4], x[2] + x[5]);
      sum = (got - want).norm() / want.norm();
      double d = 0, m = 0;
      for (int i = 0; i < 3; ++i) d = std::max(d, std::abs(x[i] - x[i + 3])), m = std::max(m, std::abs(x[i]));
      split = d / m;
      EXPECT_LT(sum, 1e-6 + 10 * eps) << "eps " << eps << ": the pair's total";
      if (eps >= 1e-10) {
        EXPECT_LT(split, 1e-14 / eps) << "eps " << eps << ": equal shares";
      }
    }
    std::printf("%10.0e %10s %12.3e %12s %14.3e %14.3e\n", eps, ok ? "ok" : "refused", ok ? ratio : 0.0,
                lu_ok ? "ok" : "refused", split, sum);
    if (!ok) {
      EXPECT_EQ(eps, 0.0) << "a shifted system must factor";
    }
    // Whatever factors, the pivot ratio tells how ill-conditioned it was: below the solver's kIllConditioned limit
    // (1e-8) for every shift up to its default 1e-10.
    if (ok && eps <= 1e-10) {
      EXPECT_LT(ratio, 1e-8) << "eps " << eps;
    }
  }
  std::fflush(stdout);
}

}  // namespace
}  // namespace tensorhap::extremes
