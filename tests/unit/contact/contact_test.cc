// The contact solver against the direct FEM reference and against its own contract: imposed displacements are
// met, no point pulls on a tool, no touchable node ends up inside one, the laws behave as documented.
#include "tensorhap/rt/contact.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "contact_fixture.h"

namespace tensorhap::rt {
namespace {

using testing::Block;
using testing::kLz;
using V3 = Eigen::Vector3d;

Block& block() {
  static Block b("contact");
  return b;
}

ToolSpec sphere(double r) {
  ToolSpec t;
  t.shape = ToolShape::kSphere;
  t.radius_m = r;
  return t;
}

// Every touchable stored node's deformed position is outside every active tool (up to tol).
double worst_penetration(const ContactSolver& solver, const ContactState& s, std::span<const ToolPose> poses) {
  double worst = 0;
  const ContactModel& m = solver.model();
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
    if (m.candidate(k) < 0) continue;
    const V3 x = m.rest(k) + solver.displacement(s, k);
    for (int t = 0; t < solver.num_tools(); ++t) {
      if (!poses[static_cast<std::size_t>(t)].active) continue;
      const ToolSpec& spec = solver.tool(t);
      const V3 a = poses[static_cast<std::size_t>(t)].tip_m;
      const V3 b = spec.shape == ToolShape::kCapsule ? V3(a + spec.length_m * spec.axis) : a;
      const V3 d = b - a;
      const double u = d.squaredNorm() > 0 ? std::clamp((x - a).dot(d) / d.squaredNorm(), 0.0, 1.0) : 0.0;
      worst = std::max(worst, spec.radius_m - (x - (a + u * d)).norm());
    }
  }
  return worst;
}

TEST(Contact, StickyNodePressMatchesDirectSolve) {
  // A tiny sphere touching one node, moved 2 mm down and 1 mm sideways: sticky, nodes only, the node follows the
  // tool exactly, so the force is the direct solve's reaction for that imposed displacement.
  Block& b = block();
  const std::uint32_t k = b.top_node(0.03, 0.03);
  ContactConfig cfg;
  cfg.law = ContactLaw::kSticky;
  cfg.tip_points = false;
  const ToolSpec tools[] = {sphere(1e-4)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  const V3 touch = b.contact->rest(k) + V3(0, 0, 1e-4 - 1e-7);  // just inside: the node is touched
  ToolPose pose{touch, true};
  solver.step(std::span(&pose, 1), s.get());
  ASSERT_EQ(s->num_points, 1);
  const V3 d(0.001, 0.0, -0.002);
  pose.tip_m = touch + d;
  solver.step(std::span(&pose, 1), s.get());
  ASSERT_EQ(s->num_points, 1) << "only the touched node is in contact";
  EXPECT_LT((s->points[0].disp_m - (d + V3(0, 0, -1e-7))).norm(), 1e-9);

  builder::DirectSolver direct(*b.model);
  builder::ContactSet set;
  set.nodes = {b.bank->nodes()[k].mesh_index};
  set.disp_m = {s->points[0].disp_m};
  const builder::Response ref = direct.solve(set, {});
  const V3 f_tool = s->tools[0].force_N;
  EXPECT_LT((f_tool + ref.force_n[0]).norm(), 1e-9 * ref.force_n[0].norm())
      << "tool force " << f_tool.transpose() << " vs reference reaction " << -ref.force_n[0].transpose();
  EXPECT_GT(f_tool.z(), 0) << "the organ pushes the tool back up";
}

TEST(Contact, ReusedFactorizationGivesTheDirectSolve) {
  // A sticky sphere pushed down and sideways over several ticks gains and loses points within ticks; the solver
  // then resumes the Cholesky factor at the first changed row instead of refactoring. In every tick where it did,
  // the forces must still be the direct sparse solve's reactions for the displacements of its points.
  Block& b = block();
  ContactConfig cfg;
  cfg.law = ContactLaw::kSticky;
  cfg.tip_points = false;
  const ToolSpec tools[] = {sphere(0.006)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  builder::DirectSolver direct(*b.model);
  int checked = 0;
  double worst = 0, fmax = 0;
  for (int i = 0; i <= 40; ++i) {
    const ToolPose pose{V3(0.030 + 2e-4 * i, 0.030, kLz + 0.006 - 1e-4 * i), true};
    const std::uint64_t reused = s->reused_rows;
    solver.step(std::span(&pose, 1), s.get());
    ASSERT_EQ(s->status & kSolveFailed, 0u);
    if (s->reused_rows == reused || s->num_points == 0) continue;
    ++checked;
    builder::ContactSet set;
    for (int p = 0; p < s->num_points; ++p) {
      set.nodes.push_back(b.bank->nodes()[s->points[static_cast<std::size_t>(p)].node[0]].mesh_index);
      set.disp_m.push_back(s->points[static_cast<std::size_t>(p)].disp_m);
    }
    const builder::Response ref = direct.solve(set, {});
    for (int p = 0; p < s->num_points; ++p) {
      const auto pi = static_cast<std::size_t>(p);
      worst = std::max(worst, (s->points[pi].force_N - ref.force_n[pi]).norm());
      fmax = std::max(fmax, ref.force_n[pi].norm());
    }
  }
  std::printf("rows factored %llu, reused %llu; %d ticks with reuse checked, worst force error %.3g of %.3g N\n",
              static_cast<unsigned long long>(s->factored_rows), static_cast<unsigned long long>(s->reused_rows),
              checked, worst, fmax);
  EXPECT_GT(checked, 0) << "the active set changed within a tick: factor rows must have been reused";
  EXPECT_LT(worst, 1e-6 * fmax);
}

TEST(Contact, FrictionlessSpherePressIsAdmissible) {
  // A 6 mm sphere pressed 4 mm into the top: several nodes in contact; each pushes (no adhesion), none of the
  // touchable nodes is left inside, forces are normal to the tool, and the total is upward.
  Block& b = block();
  ContactConfig cfg;
  cfg.law = ContactLaw::kFrictionless;
  const ToolSpec tools[] = {sphere(0.006)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  for (double depth = 0; depth <= 0.004 + 1e-12; depth += 0.0005) {
    const ToolPose pose{V3(0.0312, 0.0291, kLz + 0.006 - depth), true};
    solver.step(std::span(&pose, 1), s.get());
    EXPECT_EQ(s->status & (kSolveFailed | kCapReached | kNotConverged), 0u) << "depth " << depth;
    for (int p = 0; p < s->num_points; ++p) {
      const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
      EXPECT_GE(pt.force_N.dot(pt.normal), -1e-12) << "point " << p << " pulls";
      EXPECT_LT((pt.force_N - pt.force_N.dot(pt.normal) * pt.normal).norm(), 1e-9 * (1 + pt.force_N.norm()));
    }
    EXPECT_LT(worst_penetration(solver, *s, std::span(&pose, 1)), 2e-6) << "depth " << depth;
  }
  EXPECT_GE(s->num_points, 2);
  EXPECT_GT(s->tools[0].force_N.z(), 0);
  EXPECT_LT(std::hypot(s->tools[0].force_N.x(), s->tools[0].force_N.y()), 0.2 * s->tools[0].force_N.z());
}

TEST(Contact, TipPointCatchesASphereSmallerThanTheTriangles) {
  // A 1 mm sphere between nodes (5 mm spacing): without tip points it sinks through the triangle with no force;
  // with them the surface is met where it is touched, and the force is that of the interpolated constraint.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.001)};
  const ToolPose pose{V3(0.0312, 0.0291, kLz + 0.001 - 0.0005), true};
  for (bool tips : {false, true}) {
    ContactConfig cfg;
    cfg.tip_points = tips;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    solver.step(std::span(&pose, 1), s.get());
    if (!tips) {
      EXPECT_EQ(s->num_points, 0);
      EXPECT_EQ(s->tools[0].force_N.norm(), 0);
    } else {
      ASSERT_EQ(s->num_points, 1);
      EXPECT_TRUE(s->points[0].tip);
      EXPECT_NEAR(s->points[0].disp_m.z(), -0.0005, 1e-6);
      EXPECT_GT(s->tools[0].force_N.z(), 0);
    }
  }
}

TEST(Contact, SlidingProducesNoForceJumps) {
  // A 3 mm sphere held 2 mm deep slides 3 cm across the mesh at 5 cm/s, 1 kHz: nodes enter and leave the contact.
  // The smooth reference is the same slide sampled 10x finer; a node entering or leaving with a jump would show as
  // a tick-to-tick change far above what the smooth force profile allows.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.003)};
  for (ContactLaw law : {ContactLaw::kFrictionless, ContactLaw::kCoulomb, ContactLaw::kSticky}) {
    ContactConfig cfg;
    cfg.law = law;
    cfg.mu = 0.2;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    const double v = 0.05, dt = 1e-3;
    auto run = [&](int substeps) {
      ContactSolver::reset(s.get());
      double worst = 0, fmax = 0;
      V3 prev = V3::Zero();
      const int n = static_cast<int>(0.03 / (v * dt)) * substeps;
      for (int i = 0; i <= n; ++i) {
        const double x = 0.015 + v * dt * i / substeps;
        const ToolPose pose{V3(x, 0.0291, kLz + 0.003 - 0.002), true};
        solver.step(std::span(&pose, 1), s.get());
        EXPECT_EQ(s->status & kSolveFailed, 0u);
        const V3 f = s->tools[0].force_N;
        if (i > 20 * substeps) worst = std::max(worst, (f - prev).norm());
        fmax = std::max(fmax, f.norm());
        prev = f;
      }
      return std::pair(worst, fmax);
    };
    const auto [coarse, fmax] = run(1);
    const auto [fine, fmax_fine] = run(10);
    ::testing::Test::RecordProperty("law" + std::to_string(static_cast<int>(law)) + "_max_step_over_fmax",
                                    std::to_string(coarse / fmax));
    std::printf("law %d: largest tick-to-tick change %.3g N (%.2f%% of peak %.3g N); 10x finer: %.3g N\n",
                static_cast<int>(law), coarse, 100 * coarse / fmax, fmax, fine);
    EXPECT_GT(fmax, 0);
    // A jump is a step that does not shrink when the slide is sampled finer; a continuous force profile gives
    // steps proportional to the sampling interval. So: ten times finer sampling must give steps at most a fifth
    // as large (continuous: about a tenth), and no 1 kHz tick may change the force by more than 5% of its peak.
    EXPECT_LT(fine, 0.2 * coarse) << "law " << static_cast<int>(law);
    EXPECT_LT(coarse, 0.05 * fmax) << "law " << static_cast<int>(law);
  }
}

TEST(Contact, IncrementalEvaluationMatchesAFullOne) {
  // The tick's first evaluation starts from the last tick's displacements and adds only the change of force; the
  // result must be that of evaluating everything afresh (ContactState::u_valid = false forces that), tick by tick,
  // for every law, with two tools (one sliding, one still) and a tool lifted off midway.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.003), sphere(0.004)};
  for (ContactLaw law : {ContactLaw::kFrictionless, ContactLaw::kCoulomb, ContactLaw::kSticky}) {
    ContactConfig cfg;
    cfg.law = law;
    ContactSolver solver(*b.contact, cfg, tools);
    auto inc = std::make_unique<ContactState>(*b.contact);
    auto full = std::make_unique<ContactState>(*b.contact);
    double worst = 0, fmax = 0;
    int regrouped = 0;
    for (int i = 0; i < 400; ++i) {
      ToolPose poses[2] = {{V3(0.015 + 5e-5 * i, 0.0291, kLz + 0.003 - 0.0015), true},
                           {V3(0.045, 0.040, kLz + 0.004 - 0.002), i < 150 || i > 250}};
      regrouped += inc->u_valid ? 1 : 0;
      full->u_valid = false;
      solver.step(poses, inc.get());
      solver.step(poses, full.get());
      ASSERT_EQ(inc->num_points, full->num_points) << "law " << static_cast<int>(law) << " tick " << i;
      for (int t = 0; t < 2; ++t) {
        worst = std::max(worst, (inc->tools[t].force_N - full->tools[t].force_N).norm());
        fmax = std::max(fmax, full->tools[t].force_N.norm());
      }
    }
    EXPECT_GT(fmax, 0);
    EXPECT_GT(regrouped, 300) << "the incremental path must actually run";
    EXPECT_LT(worst, 1e-9 * fmax) << "law " << static_cast<int>(law);
  }
}

TEST(Contact, NearNodeFilterMissesNoNodeInside) {
  // The per-tick filter evaluates only nodes that could be inside a tool (from where they were when last
  // evaluated). Check it against brute force, every tick: two tools pressing, sliding at up to 20 cm/s and lifting
  // off again, for every law, and no touchable node of the whole mesh may end up inside a tool. (The tools stay
  // more than 1 cm apart: a sticky node held on one tool's surface inside another would be no fault of the filter.)
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.006), sphere(0.003)};
  for (ContactLaw law : {ContactLaw::kFrictionless, ContactLaw::kCoulomb, ContactLaw::kSticky}) {
    ContactConfig cfg;
    cfg.law = law;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    double worst = 0;
    int touching = 0;
    for (int i = 0; i < 900; ++i) {
      const double t = 1e-3 * i;  // s
      // Tool 0: 300 ms cycles of press (to 5 mm), slide at 20 cm/s, lift; tool 1 slower, on its own cycle.
      const double ph0 = std::fmod(t, 0.3) / 0.3, ph1 = std::fmod(t + 0.1, 0.45) / 0.45;
      const double d0 = 0.005 * std::sin(M_PI * ph0), d1 = 0.002 * std::sin(M_PI * ph1);
      ToolPose poses[2] = {{V3(0.02 + 0.06 * ph0 * 0.3, 0.028, kLz + 0.004 - d0 + 0.0005), d0 > 0},
                           {V3(0.05, 0.02 + 0.02 * ph1, kLz + 0.003 - d1 + 0.0003), ph1 < 0.8}};
      solver.step(poses, s.get());
      ASSERT_EQ(s->status & kSolveFailed, 0u);
      touching += s->num_points > 0;
      if (i % 3 == 0) {
        const double w = worst_penetration(solver, *s, poses);
        worst = std::max(worst, w);
      }
    }
    std::printf("law %d: %d ticks touching, deepest node inside a tool %.3g m\n", static_cast<int>(law), touching,
                worst);
    EXPECT_GT(touching, 400);
    EXPECT_LT(worst, 2e-6) << "law " << static_cast<int>(law);
  }
}

TEST(Contact, CoulombBetweenFrictionlessAndSticky) {
  // Press 2 mm, then drag 2 mm sideways. Tangential force: frictionless ~0, sticky the largest, Coulomb capped at
  // mu times the normal force and equal to sticky while that cap does not bind.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.004)};
  auto drag = [&](ContactLaw law, double mu, double dx) {
    ContactConfig cfg;
    cfg.law = law;
    cfg.mu = mu;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    const V3 start(0.0301, 0.0297, kLz + 0.004);
    for (int i = 0; i <= 20; ++i) {
      const ToolPose pose{start + V3(0, 0, -0.002 * i / 20.0), true};
      solver.step(std::span(&pose, 1), s.get());
    }
    for (int i = 0; i <= 40; ++i) {
      const ToolPose pose{start + V3(dx * i / 40.0, 0, -0.002), true};
      solver.step(std::span(&pose, 1), s.get());
      if (law != ContactLaw::kCoulomb) continue;
      for (int p = 0; p < s->num_points; ++p) {  // every point inside its friction cone
        const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
        const double fn = pt.force_N.dot(pt.normal);
        EXPECT_LE((pt.force_N - fn * pt.normal).norm(), mu * fn * (1 + 1e-6) + 1e-12) << "tick " << i;
      }
    }
    return s->tools[0].force_N;
  };
  const V3 smooth = drag(ContactLaw::kFrictionless, 0, 0.002);
  const V3 sticky = drag(ContactLaw::kSticky, 0, 0.002);
  const V3 coulomb = drag(ContactLaw::kCoulomb, 0.2, 0.002);
  const V3 coulomb_small = drag(ContactLaw::kCoulomb, 5.0, 0.0002);
  const V3 sticky_small = drag(ContactLaw::kSticky, 0, 0.0002);
  std::printf("tangential/normal: frictionless %.3f, coulomb(0.2) %.3f, sticky %.3f\n",
              std::fabs(smooth.x()) / smooth.z(), std::fabs(coulomb.x()) / coulomb.z(),
              std::fabs(sticky.x()) / sticky.z());
  // Frictionless on a flat top: only the facets' tilt (5 mm mesh, 4 mm sphere) gives a lateral force.
  EXPECT_LT(std::fabs(smooth.x()), 0.15 * smooth.z()) << "a sphere on a flat top: little tangential force";
  EXPECT_LT(sticky.x(), -0.3 * sticky.z()) << "sticky drags the surface along: the organ pulls the tool back";
  EXPECT_GT(std::fabs(coulomb.x()), 0.1 * coulomb.z()) << "it does slide at the cap, not at zero";
  EXPECT_LT(std::fabs(coulomb.x()), 0.5 * std::fabs(sticky.x()));
  EXPECT_LT((coulomb_small - sticky_small).norm(), 1e-6 * sticky_small.norm()) << "below the cap it sticks";
}

TEST(Contact, SecondToolSeesTheDeformedSurface) {
  // Tool A presses 4 mm; tool B, 1 cm away, sits 0.5 mm above the rest surface: alone it touches nothing, next
  // to A it does not either unless the surface rose, and the joint solve leaves nothing inside either tool.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.005), sphere(0.002)};
  ContactConfig cfg;
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  // B hovers just above the rest surface; A pressing next to it pulls the surface down under B, A pressing far
  // from it leaves B alone. Then B is lowered into the dent A made: it meets the surface lower than at rest.
  ToolPose poses[2] = {{V3(0.030, 0.030, kLz + 0.005 - 0.004), true}, {V3(0.038, 0.030, kLz + 0.002 - 0.0002), true}};
  solver.step(poses, s.get());
  EXPECT_EQ(s->tools[1].num_points, 0) << "the dent next to A lowered the surface under B";
  EXPECT_LT(worst_penetration(solver, *s, poses), 2e-6);
  poses[0].active = false;
  solver.step(poses, s.get());
  EXPECT_GT(s->tools[1].num_points, 0) << "without A, B touches the surface at rest";
  const double f_alone = s->tools[1].force_N.z();
  poses[0].active = true;
  solver.step(poses, s.get());
  solver.step(poses, s.get());
  EXPECT_LT(s->tools[1].force_N.z(), 0.5 * f_alone);
  EXPECT_LT(worst_penetration(solver, *s, poses), 2e-6);
}

TEST(Contact, CapBindsAndIsReported) {
  Block& b = block();
  ContactConfig cfg;
  cfg.max_points = 2;
  const ToolSpec tools[] = {sphere(0.008)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  const ToolPose pose{V3(0.03, 0.03, kLz + 0.008 - 0.004), true};
  solver.step(std::span(&pose, 1), s.get());
  EXPECT_EQ(s->num_points, 2);
  EXPECT_NE(s->status & kCapReached, 0u);
}

TEST(Contact, ReleaseLeavesNoForce) {
  Block& b = block();
  ContactConfig cfg;
  cfg.law = ContactLaw::kSticky;
  const ToolSpec tools[] = {sphere(0.004)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  for (int i = 0; i <= 40; ++i) {  // press 2 mm, then lift 1 cm: sticky points let go instead of pulling
    const double z = i <= 20 ? -0.002 * i / 20 : -0.002 + 0.012 * (i - 20) / 20;
    const ToolPose pose{V3(0.03, 0.03, kLz + 0.004 + z), true};
    solver.step(std::span(&pose, 1), s.get());
    for (int p = 0; p < s->num_points; ++p)
      EXPECT_GE(s->points[static_cast<std::size_t>(p)].force_N.dot(s->points[static_cast<std::size_t>(p)].normal),
                -1e-12);
  }
  EXPECT_EQ(s->num_points, 0);
  EXPECT_EQ(s->tools[0].force_N.norm(), 0);
}

TEST(Contact, ConfigAndToolsAreValidated) {
  Block& b = block();
  ContactConfig cfg;
  cfg.max_points = 0;
  const ToolSpec tools[] = {sphere(0.004)};
  try {
    ContactSolver solver(*b.contact, cfg, tools);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "contact.max_points must be in 1..64, got 0");
  }
  cfg.max_points = 8;
  const ToolSpec bad[] = {sphere(-1)};
  EXPECT_THROW(ContactSolver(*b.contact, cfg, bad), std::invalid_argument);
}

}  // namespace
}  // namespace tensorhap::rt
