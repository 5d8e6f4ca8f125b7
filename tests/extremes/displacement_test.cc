// Huge imposed displacements, up to 1e6 times the local element size h, on the 6 x 6 x 2 cm soft block of the
// contact tests (h = 6 cm / 13 = 4.6 mm). Linear elasticity has no limit of its own, so the answer must stay finite and
// exactly linear (force / displacement constant within 1e-12), and something must say it is outside the linear regime:
//  - offline, builder::bank_response (what `tensorhap-build query` prints) returns one warning line per contact
//    node whose |d| exceeds builder::kLinearDispLimit = 1 local element size, naming the node, and none below;
//  - at run time, ContactSolver::step sets rt::kOutsideLinear when a contact point moved more than
//    rt::kLinearDispLimit local element sizes, and only then; forces stay finite, the solve does not break down.
// Reproduce: ctest --test-dir build -R extremes_displacement_test -V (docs/extremes.md).
#include "../unit/contact/contact_fixture.h"
#include "extremes_common.h"

namespace tensorhap::extremes {
namespace {

using rt::testing::Block;
using V3 = Eigen::Vector3d;

TEST(Extremes, HugeDisplacementsStayFiniteLinearAndAreFlagged) {
  Block b("extremes-displacement");
  const builder::BankRef bank = builder::BankRef::of(*b.bank);
  const std::uint32_t k0 = b.top_node(0.03, 0.03);
  const double h = builder::local_edge_m(bank, k0);
  ASSERT_NEAR(h, rt::testing::kLx / rt::testing::kNx, 1e-12) << "the block's top grid spacing";
  // A 5-node patch: the centre and its four grid neighbours, pushed the same way.
  std::vector<std::uint32_t> patch = {k0, b.top_node(0.035, 0.03), b.top_node(0.025, 0.03), b.top_node(0.03, 0.035),
                                      b.top_node(0.03, 0.025)};
  const V3 dir = V3(0.3, -0.2, -1.0).normalized();

  std::printf("\nOffline: bank_response for |d| = ratio * h (h = %g m local edge), 1 and 5 nodes\n", h);
  std::printf("%10s %6s %14s %14s %9s  %s\n", "ratio", "nodes", "|sum f| (N)", "|f|/|d| (N/m)", "warnings",
              "first warning");
  double stiffness[2] = {0, 0};
  for (double ratio : {1e-6, 1e-2, 0.5, 0.99, 1.01, 2.0, 10.0, 1e3, 1e6})
    for (std::size_t n : {std::size_t{1}, std::size_t{5}}) {
      builder::ContactSet s;
      for (std::size_t i = 0; i < n; ++i) {
        s.nodes.push_back(b.bank->nodes()[patch[i]].mesh_index);
        s.disp_m.push_back(ratio * h * dir);
      }
      const builder::Response r = builder::bank_response(bank, s, true);
      ASSERT_EQ(nonfinite_in(r), 0u) << "ratio " << ratio;
      V3 total = V3::Zero();
      for (const auto& f : r.force_n) total += f;
      const double k = total.norm() / (ratio * h);
      double& k_ref = stiffness[n == 1 ? 0 : 1];
      if (k_ref == 0) k_ref = k;
      EXPECT_NEAR(k, k_ref, 1e-12 * k_ref) << "ratio " << ratio << ": the response must stay exactly linear";
      std::printf("%10.3g %6zu %14.6e %14.8e %9zu  %s\n", ratio, n, total.norm(), k, r.warnings.size(),
                  r.warnings.empty() ? "-" : r.warnings.front().c_str());
      EXPECT_EQ(r.warnings.size(), ratio > builder::kLinearDispLimit ? n : 0u) << "ratio " << ratio;
      for (std::size_t i = 0; i < r.warnings.size(); ++i) {
        EXPECT_TRUE(contains(r.warnings[i], "node " + std::to_string(s.nodes[i]) + ":") &&
                    contains(r.warnings[i], "outside the linear"))
            << r.warnings[i];
        EXPECT_EQ(r.warnings[i].find('\n'), std::string::npos);
      }
    }

  // Run time: a sticky 5 mm sphere touches the block centre, then is pushed to a depth from a graze to 1000 block
  // thicknesses in one jump (sticky points follow the tool once touched; a frictionless tool that jumps through
  // the surface in one tick would simply leave it).
  rt::ContactConfig cfg;
  cfg.law = rt::ContactLaw::kSticky;
  rt::ToolSpec tool;
  tool.radius_m = 0.005;
  const rt::ToolSpec tools[] = {tool};
  rt::ContactSolver solver(*b.contact, cfg, tools);
  auto st = std::make_unique<rt::ContactState>(*b.contact);
  const V3 top = b.contact->rest(k0);
  std::printf("\nRun time: sticky sphere r = 5 mm touched at the block centre, then pushed to depth (h = %g m)\n", h);
  std::printf("%12s %7s %14s %14s %12s %8s  %s\n", "depth (m)", "points", "|F| (N)", "max |u| (m)", "max |u|/h",
              "status", "outside linear");
  bool saw_inside = false, saw_outside = false;
  for (double depth : {1e-4, 1e-3, 4e-3, 6e-3, 2e-2, 1e-1, 1.0, 20.0}) {
    rt::ContactSolver::reset(st.get());
    rt::ToolPose pose{top + V3(0, 0, tool.radius_m - 1e-5), true};
    for (int tick = 0; tick < 3; ++tick) solver.step(std::span(&pose, 1), st.get());
    ASSERT_GT(st->num_points, 0) << "touched";
    pose.tip_m = top + V3(0, 0, tool.radius_m - depth);
    for (int tick = 0; tick < 3; ++tick) solver.step(std::span(&pose, 1), st.get());
    const V3 f = st->tools[0].force_N;
    ASSERT_TRUE(f.allFinite()) << "depth " << depth;
    EXPECT_FALSE(st->status & rt::kSolveFailed) << "depth " << depth;
    EXPECT_GT(st->num_points, 0) << "depth " << depth;
    double worst = 0;  // the largest |u| / local edge over the points, as the solver judges it
    double umax = 0;
    for (int p = 0; p < st->num_points; ++p) {
      const rt::ContactPoint& pt = st->points[static_cast<std::size_t>(p)];
      ASSERT_TRUE(pt.force_N.allFinite() && pt.disp_m.allFinite());
      double hp = 0;
      for (int i = 0; i < pt.num_nodes; ++i)
        if (const double e = b.contact->local_edge_m(pt.node[i]); pt.w[i] > 0 && e > 0 && (hp == 0 || e < hp)) hp = e;
      worst = std::max(worst, pt.disp_m.norm() / hp);
      umax = std::max(umax, pt.disp_m.norm());
    }
    const bool outside = (st->status & rt::kOutsideLinear) != 0;
    std::printf("%12.3g %7d %14.6e %14.6e %12.3g %8u  %s\n", depth, st->num_points, f.norm(), umax, worst, st->status,
                outside ? "flagged" : "-");
    EXPECT_EQ(outside, worst > rt::kLinearDispLimit) << "depth " << depth;
    saw_inside = saw_inside || !outside;
    saw_outside = saw_outside || outside;
  }
  EXPECT_TRUE(saw_inside && saw_outside) << "the sweep must cross the limit";
  std::fflush(stdout);
}

}  // namespace
}  // namespace tensorhap::extremes
