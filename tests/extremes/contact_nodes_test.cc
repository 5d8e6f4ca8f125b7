// 1 ... 128 contact points, adjacent and coincident, in rt/contact's solve (its explicit inverse, rt/contact/src/
// inverse.h; the regularization and face_compliance of ContactConfig; kIllConditioned):
//  - a sticky sphere of growing radius pressed 2 mm into the 6 x 6 x 2 cm block of the contact tests touches 1 to
//    128 adjacent grid nodes (4.6 mm apart; the 128-point cap then binds and says so, kCapReached). Forces stay
//    finite and are the exact multi-contact answer of the offline formula (builder::bank_response) for the
//    displacements the points have, within 1e-10; the points miss their sticky targets by at most 1e-8 of the
//    press (the regularization, 1e-10 of each row's own compliance, times the condition of C_SS, which is printed);
//  - the offline formula (builder::bank_response, no regularization) refuses the same node twice by name;
//  - the inverse's bordering on a duplicated row (two coincident points): without a shift it refuses (false,
//    nothing changed, no NaN), with a shift it succeeds and its information ratio says how ill-conditioned the
//    system is. That ratio is what face_compliance (1e-3) keeps a footprint sample next to a node point from
//    falling below.
// Reproduce: ctest --test-dir build -R extremes_contact_nodes_test -V (docs/extremes.md).
#include "../unit/contact/contact_fixture.h"
#include "extremes_common.h"
#include "inverse.h"

namespace tensorhap::extremes {
namespace {

using rt::testing::Block;
using V3 = Eigen::Vector3d;

Block& block() {
  static Block b("extremes-contact-nodes");
  return b;
}

TEST(Extremes, OneToAHundredTwentyEightAdjacentContactPointsStayExact) {
  Block& b = block();
  const builder::BankRef bank = builder::BankRef::of(*b.bank);
  const std::uint32_t k0 = b.top_node(0.03, 0.03);
  rt::ContactConfig cfg;
  cfg.law = rt::ContactLaw::kSticky;
  cfg.footprint_samples = false;
  cfg.max_points = rt::kMaxPoints;
  cfg.entry_ticks = 0;  // every point put on the tool's surface at once: the exact sticky answer each tick
  cfg.budget_us = 1e6;  // this is about exactness at 128 points, not time (tick_bench measures that)
  std::printf("\nSticky sphere pressed 2 mm at the block centre (nodes 4.6 mm apart), node points only, cap %d\n",
              cfg.max_points);
  std::printf("%10s %7s %12s %12s %12s %12s %12s %8s\n", "radius (m)", "points", "|F| (N)", "info ratio", "cond(C_SS)",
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
    EXPECT_LE(err, 1e-10 * fmax) << "radius " << radius << ", " << st->num_points << " points";
    EXPECT_LE(miss, 1e-8) << "radius " << radius << ": the regularization must not move the points visibly";
    most = std::max(most, st->num_points);
    capped = capped || (st->status & rt::kCapReached);
  }
  std::fflush(stdout);
  EXPECT_EQ(most, rt::kMaxPoints) << "the sweep must reach the 128-point ceiling";
  EXPECT_TRUE(capped) << "a tool touching more nodes than the cap must say kCapReached";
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

TEST(Extremes, BorderingRefusesOrRegularizesADuplicatedRow) {
  // [A A; A A] with A SPD: rank 3 of 6, the system two coincident points give. The inverse holds A's three rows;
  // the second point's three rows are bordered on with a diagonal shift eps * mean diagonal.
  const double a[3][3] = {{2.0, 0.3, 0.1}, {0.3, 1.5, 0.2}, {0.1, 0.2, 1.0}};
  constexpr int kLd = rt::detail::Inverse::kLd;
  std::printf("\nBordering [A A; A A] (two coincident points), diagonal shift eps * mean diagonal\n");
  std::printf("%10s %10s %14s %14s %14s\n", "eps", "append", "info ratio", "x1 - x2 (rel)", "x1 + x2 err");
  for (double eps : {0.0, 1e-16, 1e-10, 1e-6, 1e-3}) {
    const double shift = eps * 1.5;  // mean diagonal of A
    auto inv = std::make_unique<rt::detail::Inverse>();
    // First point: three rows, one at a time from an empty inverse.
    for (int r = 0; r < 3; ++r) {
      std::vector<double> bc(3 * kLd, 0.0), cr(3 * kLd, 0.0);
      for (int q = 0; q < r; ++q) bc[static_cast<std::size_t>(q)] = cr[static_cast<std::size_t>(q)] = a[q][r];
      double d[9] = {a[r][r] + shift};
      double info = 0;
      ASSERT_TRUE(inv->append(bc.data(), cr.data(), d, 1, &info));
    }
    // Second point: the same three rows, as one block of 3.
    std::vector<double> bc(3 * kLd, 0.0), cr(3 * kLd, 0.0);
    for (int j = 0; j < 3; ++j)
      for (int q = 0; q < 3; ++q) {
        bc[static_cast<std::size_t>(j * kLd + q)] = a[q][j];
        cr[static_cast<std::size_t>(j * kLd + q)] = a[j][q];
      }
    double d[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) d[3 * i + j] = a[i][j] + (i == j ? shift : 0.0);
    double info = -1;
    const bool ok = inv->append(bc.data(), cr.data(), d, 3, &info);
    double split = -1, sum = -1;
    if (ok) {
      ASSERT_EQ(inv->n, 6);
      const double rhs[6] = {1e-3, 0, -2e-3, 1e-3, 0, -2e-3};  // both points imposed the same displacement
      double x[6];
      inv->apply(rhs, x);
      for (double v : x) EXPECT_TRUE(std::isfinite(v)) << "eps " << eps;
      // The pair's total x1 + x2 is determined (A (x1 + x2) = d, up to the shift); the split only by the shift.
      const Eigen::Matrix3d am = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&a[0][0]);
      const Eigen::Vector3d want = am.inverse() * Eigen::Vector3d(1e-3, 0, -2e-3);
      const Eigen::Vector3d got(x[0] + x[3], x[1] + x[4], x[2] + x[5]);
      sum = (got - want).norm() / want.norm();
      double dd = 0, m = 0;
      for (int i = 0; i < 3; ++i) dd = std::max(dd, std::abs(x[i] - x[i + 3])), m = std::max(m, std::abs(x[i]));
      split = dd / m;
      // Below the solver's regularization (1e-10) the bordering may succeed on rounding alone: then only finite
      // values and an information ratio below kIllConditioned's 1e-8 (the solver reports it) are promised.
      if (eps >= 1e-10) {
        EXPECT_LT(sum, 1e-6 + 10 * eps) << "eps " << eps << ": the pair's total";
      }
      if (eps >= 1e-10) {
        EXPECT_LT(split, 1e-13 / eps) << "eps " << eps << ": equal shares";
      }
      // The information ratio tells how ill-conditioned it was: about the shift.
      EXPECT_LT(info, 10 * eps + 1e-12) << "eps " << eps;
    } else {
      EXPECT_EQ(inv->n, 3) << "a refused append changes nothing";
      EXPECT_LE(eps, 1e-16) << "a shifted system must border";
    }
    std::printf("%10.0e %10s %14.3e %14.3e %14.3e\n", eps, ok ? "ok" : "refused", ok ? info : 0.0, split, sum);
  }
  std::fflush(stdout);
}

}  // namespace
}  // namespace tensorhap::extremes
