// The contact solver (rt/contact/src/step.cc) against the direct FEM reference and against its own contract:
// imposed displacements are met, no point pulls on a tool, no touchable node ends up inside one, the laws behave as
// documented, the tangent stiffness is the derivative of the force, the per-tick budget is kept, a virtual
// coupling bounds the stiffness, points that let go do it linearly. The solver's bookkeeping is checked after
// every step (detail::check_invariants).
#include "tensorhap/rt/contact.h"

#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <memory>

#include "contact_fixture.h"
#include "scratch.h"

namespace tensorhap::rt {
namespace {

using testing::Block;
using testing::kLz;
using V3 = Eigen::Vector3d;

Block& block() {
  static Block b("contact");
  return b;
}

ToolSpec sphere(double r, double coupling = 0) {
  ToolSpec t;
  t.shape = ToolShape::kSphere;
  t.radius_m = r;
  t.coupling_N_per_m = coupling;
  return t;
}

// One step and the invariants of the solver's bookkeeping.
void step(const ContactSolver& solver, std::span<const ToolPose> poses, ContactState* s) {
  solver.step(poses, s);
  const char* why = detail::check_invariants(*s, solver.model());
  ASSERT_STREQ(why, "");
}
void step(const ContactSolver& solver, const ToolPose& pose, ContactState* s) { step(solver, std::span(&pose, 1), s); }

// How deep the deepest touchable stored node is inside an active tool, in that tool's radii.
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
      worst = std::max(worst, (spec.radius_m - (x - (a + u * d)).norm()) / spec.radius_m);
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
  cfg.footprint_samples = false;
  cfg.entry_ticks = 0;
  const ToolSpec tools[] = {sphere(1e-4)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  const V3 touch = b.contact->rest(k) + V3(0, 0, 1e-4 - 1e-7);  // just inside: the node is touched
  ToolPose pose{touch, true};
  step(solver, pose, s.get());
  ASSERT_EQ(s->num_points, 1);
  const V3 d(0.001, 0.0, -0.002);
  pose.tip_m = touch + d;
  step(solver, pose, s.get());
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

TEST(Contact, IncrementalInverseGivesTheDirectSolve) {
  // A sticky sphere pushed down and sideways over several ticks gains and loses points; the solver keeps its
  // inverse from tick to tick by rank updates (points joining border it, points leaving downdate it) and refines
  // against the exact operator. Every tick, the forces must be the direct sparse solve's reactions for the
  // displacements of its points.
  Block& b = block();
  ContactConfig cfg;
  cfg.law = ContactLaw::kSticky;
  cfg.footprint_samples = false;
  cfg.entry_ticks = 0;
  const ToolSpec tools[] = {sphere(0.006)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  builder::DirectSolver direct(*b.model);
  int checked = 0;
  double worst = 0, fmax = 0;
  for (int i = 0; i <= 40; ++i) {
    const ToolPose pose{V3(0.030 + 2e-4 * i, 0.030, kLz + 0.006 - 1e-4 * i), true};
    step(solver, pose, s.get());
    ASSERT_EQ(s->status & (kSolveFailed | kNotConverged | kOverBudget), 0u) << "tick " << i;
    if (s->num_points == 0) continue;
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
  std::printf(
      "rank updates %llu, refreshes %llu, refinement steps %llu; %d ticks checked, worst force error %.3g of "
      "%.3g N\n",
      static_cast<unsigned long long>(s->rank_updates), static_cast<unsigned long long>(s->refreshes),
      static_cast<unsigned long long>(s->refine_steps), checked, worst, fmax);
  EXPECT_GT(checked, 30);
  EXPECT_GE(s->rank_updates, 3u) << "points joined: the inverse must have been bordered, not rebuilt";
  EXPECT_LT(s->refreshes, s->rank_updates);
  EXPECT_LT(worst, 1e-8 * fmax);
}

TEST(Contact, FrictionlessSpherePressIsAdmissible) {
  // A 6 mm sphere pressed 4 mm into the top: several nodes in contact; each pushes (no adhesion), none of the
  // touchable nodes is left inside, forces are normal to the tool, and the total is upward.
  Block& b = block();
  ContactConfig cfg;
  cfg.law = ContactLaw::kFrictionless;
  cfg.entry_ticks = 0;
  const ToolSpec tools[] = {sphere(0.006)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  for (double depth = 0; depth <= 0.004 + 1e-12; depth += 0.0005) {
    const ToolPose pose{V3(0.0312, 0.0291, kLz + 0.006 - depth), true};
    step(solver, pose, s.get());
    EXPECT_EQ(s->status & (kSolveFailed | kCapReached | kNotConverged), 0u) << "depth " << depth;
    for (int p = 0; p < s->num_points; ++p) {
      const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
      EXPECT_GE(pt.force_N.dot(pt.normal), -1e-12) << "point " << p << " pulls";
      EXPECT_LT((pt.force_N - pt.force_N.dot(pt.normal) * pt.normal).norm(), 1e-9 * (1 + pt.force_N.norm()));
    }
    EXPECT_LT(worst_penetration(solver, *s, std::span(&pose, 1)), 1e-3) << "depth " << depth;
  }
  EXPECT_GE(s->num_points, 2);
  EXPECT_GT(s->tools[0].force_N.z(), 0);
  EXPECT_LT(std::hypot(s->tools[0].force_N.x(), s->tools[0].force_N.y()), 0.2 * s->tools[0].force_N.z());
}

TEST(Contact, FootprintSampleCatchesASphereSmallerThanTheTriangles) {
  // A 1 mm sphere between nodes (5 mm spacing): without footprint samples it sinks through the triangle with no
  // force; with them the surface is met where it is touched, and the force is that of the interpolated constraint.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.001)};
  const ToolPose pose{V3(0.0312, 0.0291, kLz + 0.001 - 0.0005), true};
  for (bool samples : {false, true}) {
    ContactConfig cfg;
    cfg.footprint_samples = samples;
    cfg.entry_ticks = 0;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    step(solver, pose, s.get());
    if (!samples) {
      EXPECT_EQ(s->num_points, 0);
      EXPECT_EQ(s->tools[0].force_N.norm(), 0);
    } else {
      ASSERT_EQ(s->num_points, 1);
      EXPECT_TRUE(s->points[0].face);
      EXPECT_EQ(s->points[0].num_nodes, 3);
      // Met to the sample's extra compliance (face_compliance of its own: 1e-3 of 0.5 mm).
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
        step(solver, pose, s.get());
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
    // Not for sticky: its trailing points, lifted by the tool's back while their cone (sticky_mu 3) holds a large
    // tangential force, shed it at the slip rate limit (kSlipLimited: a rate per tick, so finer sampling does not
    // shrink it); the 5% bound holds.
    if (law != ContactLaw::kSticky) {
      EXPECT_LT(fine, 0.2 * coarse) << "law " << static_cast<int>(law);
    }
    EXPECT_LT(coarse, 0.05 * fmax) << "law " << static_cast<int>(law);
  }
}

TEST(Contact, NearNodeBoundSkipsWhatCannotHaveMoved) {
  // While a press holds still, no node near it can have moved: the near-node bound (docs/contact.md) must skip
  // nearly every evaluation; while it slides, it evaluates again. (That it never skips a node that did reach a tool
  // is NearNodeFilterMissesNoNodeInside.)
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.004)};
  ContactConfig cfg;
  cfg.law = ContactLaw::kCoulomb;
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  for (int i = 0; i <= 100; ++i) step(solver, ToolPose{V3(0.030, 0.030, kLz + 0.004 - 2e-5 * i), true}, s.get());
  const std::uint64_t e0 = s->evaluations, k0 = s->evaluations_skipped;
  for (int i = 0; i < 200; ++i) step(solver, ToolPose{V3(0.030, 0.030, kLz + 0.002), true}, s.get());
  const std::uint64_t e1 = s->evaluations, k1 = s->evaluations_skipped;
  for (int i = 0; i < 200; ++i) step(solver, ToolPose{V3(0.030 + 5e-5 * i, 0.030, kLz + 0.002), true}, s.get());
  const std::uint64_t e2 = s->evaluations, k2 = s->evaluations_skipped;
  std::printf("hold: %llu evaluated, %llu skipped; slide: %llu evaluated, %llu skipped\n",
              static_cast<unsigned long long>(e1 - e0), static_cast<unsigned long long>(k1 - k0),
              static_cast<unsigned long long>(e2 - e1), static_cast<unsigned long long>(k2 - k1));
  EXPECT_GT(s->num_near, 0);
  EXPECT_GT(k1 - k0, 20 * (e1 - e0 + 1)) << "a still press evaluates (almost) nothing";
  EXPECT_GT(e2 - e1, 10 * (e1 - e0 + 1)) << "a slide evaluates";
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
    cfg.entry_ticks = 0;  // no entry layer: every node found inside is put on the surface in its tick
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    double worst = 0;
    int touching = 0, unheld = 0;
    for (int i = 0; i < 900; ++i) {
      const double t = 1e-3 * i;  // s
      // Tool 0: 300 ms cycles of press (to 5 mm), slide at 20 cm/s, lift; tool 1 slower, on its own cycle.
      const double ph0 = std::fmod(t, 0.3) / 0.3, ph1 = std::fmod(t + 0.1, 0.45) / 0.45;
      const double d0 = 0.005 * std::sin(M_PI * ph0), d1 = 0.002 * std::sin(M_PI * ph1);
      ToolPose poses[2] = {{V3(0.02 + 0.06 * ph0 * 0.3, 0.028, kLz + 0.004 - d0 + 0.0005), d0 > 0},
                           {V3(0.05, 0.02 + 0.02 * ph1, kLz + 0.003 - d1 + 0.0003), ph1 < 0.8}};
      step(solver, poses, s.get());
      ASSERT_EQ(s->status & kSolveFailed, 0u);
      touching += s->num_points > 0;
      if (i % 3 == 0) {
        // Nodes the solver leaves inside on purpose (ContactState::unheld_inside: they would pull if held) only
        // beyond the linear regime; there the check does not apply. A node the bound missed is not counted there.
        if (s->unheld_inside > 0) {
          EXPECT_TRUE(s->status & kOutsideLinear) << "tick " << i;
          ++unheld;
          continue;
        }
        worst = std::max(worst, worst_penetration(solver, *s, poses));
      }
    }
    std::printf(
        "law %d: %d ticks touching, deepest node inside a tool %.3g of its radius (%d sampled ticks with "
        "nodes left inside on purpose)\n",
        static_cast<int>(law), touching, worst, unheld);
    EXPECT_LT(unheld, 30) << "law " << static_cast<int>(law);
    EXPECT_GT(touching, 400);
    // Frictionless rows are linearized on the curved tool and re-linearized at most three times a pass; held points
    // that let go fade out as loads: both leave a node a little inside (the fidelity sessions' tolerance, 5% of the
    // radius). A node the filter missed would be inside by what the tool moved since (tens of percent).
    EXPECT_LT(worst, 0.05) << "law " << static_cast<int>(law);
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
    cfg.entry_ticks = 0;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    const V3 start(0.0301, 0.0297, kLz + 0.004);
    for (int i = 0; i <= 20; ++i) {
      const ToolPose pose{start + V3(0, 0, -0.002 * i / 20.0), true};
      step(solver, pose, s.get());
    }
    for (int i = 0; i <= 40; ++i) {
      const ToolPose pose{start + V3(dx * i / 40.0, 0, -0.002), true};
      step(solver, pose, s.get());
      if (law != ContactLaw::kCoulomb) continue;
      for (int p = 0; p < s->num_points; ++p) {  // every point inside its friction cone
        const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
        const double fn = pt.force_N.dot(pt.normal);
        // To the solver's cone tolerance (1e-6 of the largest point force).
        EXPECT_LE((pt.force_N - fn * pt.normal).norm(), mu * fn + 2e-6 * s->tools[0].force_N.norm()) << "tick " << i;
      }
    }
    return s->tools[0].force_N;
  };
  const V3 smooth = drag(ContactLaw::kFrictionless, 0, 0.002);
  const V3 sticky = drag(ContactLaw::kSticky, 0, 0.002);
  const V3 coulomb = drag(ContactLaw::kCoulomb, 0.2, 0.002);
  const V3 coulomb_small = drag(ContactLaw::kCoulomb, 5.0, 0.0002);
  const V3 sticky_small = drag(ContactLaw::kSticky, 0, 0.0002);  // sticky's cone (sticky_mu 3) does not bind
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
  cfg.entry_ticks = 0;
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  // B hovers just above the rest surface; A pressing next to it pulls the surface down under B, A pressing far
  // from it leaves B alone. Then B is lowered into the dent A made: it meets the surface lower than at rest.
  ToolPose poses[2] = {{V3(0.030, 0.030, kLz + 0.005 - 0.004), true}, {V3(0.038, 0.030, kLz + 0.002 - 0.0002), true}};
  step(solver, poses, s.get());
  EXPECT_EQ(s->tools[1].num_points, 0) << "the dent next to A lowered the surface under B";
  EXPECT_LT(worst_penetration(solver, *s, poses), 1e-3);
  poses[0].active = false;
  step(solver, poses, s.get());
  EXPECT_GT(s->tools[1].num_points, 0) << "without A, B touches the surface at rest";
  const double f_alone = s->tools[1].force_N.z();
  poses[0].active = true;
  step(solver, poses, s.get());
  step(solver, poses, s.get());
  EXPECT_LT(s->tools[1].force_N.z(), 0.5 * f_alone);
  EXPECT_LT(worst_penetration(solver, *s, poses), 1e-3);
}

TEST(Contact, CapBindsAndIsReported) {
  Block& b = block();
  ContactConfig cfg;
  cfg.max_points = 2;
  const ToolSpec tools[] = {sphere(0.008)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  const ToolPose pose{V3(0.03, 0.03, kLz + 0.008 - 0.004), true};
  step(solver, pose, s.get());
  EXPECT_EQ(s->num_points, 2);
  EXPECT_NE(s->status & kCapReached, 0u);
}

TEST(Contact, ReleaseLeavesNoForceAndNoAdhesion) {
  // Press 2 mm, drag 1 mm, then lift 1 cm: held points never pull; sticky and Coulomb points that still hold a
  // tangential force as they would start pulling let go of it linearly over fade_ticks (2 x entry_ticks), so the
  // force falls without a step; at the end nothing is left.
  Block& b = block();
  for (ContactLaw law : {ContactLaw::kSticky, ContactLaw::kCoulomb, ContactLaw::kFrictionless}) {
    ContactConfig cfg;
    cfg.law = law;
    const ToolSpec tools[] = {sphere(0.004)};
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    double fmax = 0, jump = 0;
    V3 prev = V3::Zero(), prev_x = V3::Zero();
    double lipschitz = 0;
    const double mu = law == ContactLaw::kCoulomb ? cfg.mu : law == ContactLaw::kSticky ? cfg.sticky_mu : 0.0;
    for (int i = 0; i <= 300; ++i) {
      const double z = i <= 100 ? -0.002 * i / 100 : i <= 150 ? -0.002 : -0.002 + 0.012 * std::min(i - 150, 100) / 100;
      const double x = i <= 100 ? 0 : 0.001 * std::min(i - 100, 50) / 50;
      const ToolPose pose{V3(0.03 + x, 0.03, kLz + 0.004 + z), true};
      step(solver, pose, s.get());
      for (int p = 0; p < s->num_points; ++p) {
        const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
        EXPECT_GE(pt.force_N.dot(pt.normal), -1e-9 * (1 + fmax)) << "law " << static_cast<int>(law) << " pulls";
      }
      // What the tool's own motion explains, as in the fidelity sessions (tests/fidelity/sessions_test.cc): a
      // continuous force changes by at most (sqrt(1 + mu^2) ||K|| + |F| / r) |dx| a tick.
      const V3 f = s->tools[0].force_N;
      fmax = std::max(fmax, f.norm());
      if (i > 150) jump = std::max(jump, (f - prev).norm() - lipschitz * (pose.tip_m - prev_x).norm());
      const Eigen::Matrix3d k = solver.tangent_stiffness(*s, 0);
      lipschitz = std::sqrt(1 + mu * mu) * Eigen::JacobiSVD<Eigen::Matrix3d>(k).singularValues()(0) +
                  f.norm() / tools[0].radius_m;
      prev = f, prev_x = pose.tip_m;
    }
    std::printf("law %d: peak %.4f N, largest change while lifting beyond the tool's motion %.2f%% of it\n",
                static_cast<int>(law), fmax, 100 * jump / fmax);
    EXPECT_EQ(s->num_points, 0);
    EXPECT_EQ(s->tools[0].force_N.norm(), 0);
    EXPECT_LT(jump, 0.02 * fmax) << "law " << static_cast<int>(law);
  }
}

TEST(Contact, TangentStiffnessIsTheForceDerivative) {
  // With the contact set held, the force on the tool is affine in its pose: F(x + dx) = F(x) - K dx. Check K
  // (tangent_stiffness) against central differences of fresh solves, with and without a virtual coupling, and
  // that the coupling bounds it: ||K|| <= k_c.
  Block& b = block();
  for (double kc : {0.0, 200.0}) {
    ContactConfig cfg;
    cfg.law = ContactLaw::kSticky;
    cfg.footprint_samples = false;
    cfg.entry_ticks = 0;
    const ToolSpec tools[] = {sphere(0.004, kc)};
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    const V3 x0(0.0302, 0.0297, kLz + 0.004 - 0.002);
    for (int i = 0; i <= 50; ++i)
      step(solver, ToolPose{V3(x0.x(), x0.y(), kLz + 0.004 - 0.002 * i / 50), true}, s.get());
    for (int i = 0; i < 20; ++i) step(solver, ToolPose{x0, true}, s.get());
    const int n0 = s->num_points;
    ASSERT_GT(n0, 1);
    const Eigen::Matrix3d k = solver.tangent_stiffness(*s, 0);
    Eigen::Matrix3d fd;
    const double h = 1e-7;
    for (int j = 0; j < 3; ++j) {
      V3 f[2];
      for (int sgn = 0; sgn < 2; ++sgn) {
        auto c = std::make_unique<ContactState>(*s);  // the same set, stepped once at the moved pose
        step(solver, ToolPose{x0 + (sgn ? h : -h) * V3::Unit(j), true}, c.get());
        ASSERT_EQ(c->num_points, n0);
        f[sgn] = c->tools[0].force_N;
      }
      fd.col(j) = -(f[1] - f[0]) / (2 * h);
    }
    const double norm = Eigen::JacobiSVD<Eigen::Matrix3d>(k).singularValues()(0);
    std::printf("coupling %.0f N/m: ||K|| %.2f N/m, |K - finite difference| %.3g\n", kc, norm, (k - fd).norm());
    EXPECT_LT((k - fd).norm(), 1e-4 * fd.norm()) << "coupling " << kc;
    if (kc > 0) {
      EXPECT_LE(norm, kc * (1 + 1e-9));
    }
  }
}

TEST(Contact, VirtualCouplingSharesTheDisplacement) {
  // A tool on a coupling k_c: the handle's press is shared between the spring and the organ; the force is
  // k_c times the spring's stretch (handle minus proxy), and a stiffer organ takes a smaller share.
  Block& b = block();
  const double kc = 100.0;
  ContactConfig cfg;
  cfg.law = ContactLaw::kSticky;
  cfg.footprint_samples = false;
  cfg.entry_ticks = 0;
  const ToolSpec tools[] = {sphere(0.004, kc)};
  ContactSolver solver(*b.contact, cfg, tools);
  auto s = std::make_unique<ContactState>(*b.contact);
  const V3 top(0.0302, 0.0297, kLz + 0.004);
  for (int i = 0; i <= 100; ++i) step(solver, ToolPose{top - V3(0, 0, 0.003 * i / 100), true}, s.get());
  const V3 hand = top - V3(0, 0, 0.003);
  const V3 stretch = hand - s->tools[0].proxy_tip_m;
  std::printf("coupling %.0f N/m: force %.4f N, spring stretch %.3f mm of the 3 mm press\n", kc,
              s->tools[0].force_N.norm(), 1e3 * stretch.norm());
  EXPECT_LT((s->tools[0].force_N - kc * (s->tools[0].proxy_tip_m - hand)).norm(), 1e-6 * s->tools[0].force_N.norm());
  EXPECT_GT(stretch.norm(), 0);
  EXPECT_LT(stretch.norm(), 0.003);
}

TEST(Contact, BudgetIsKeptAndFlagged) {
  // A budget too small for the press: the step stops where it runs out, flags kOverBudget, keeps its work within
  // the budget (plus one bounded unit of work), and the force stays finite and pushing; with the default budget
  // the same press is not flagged.
  Block& b = block();
  const ToolSpec tools[] = {sphere(0.012)};
  for (double budget : {2.0, 250.0}) {
    ContactConfig cfg;
    cfg.law = ContactLaw::kCoulomb;
    cfg.budget_us = budget;
    ContactSolver solver(*b.contact, cfg, tools);
    auto s = std::make_unique<ContactState>(*b.contact);
    std::uint32_t seen = 0;
    double most = 0;
    for (int i = 0; i <= 200; ++i) {
      step(solver, ToolPose{V3(0.03, 0.03, kLz + 0.012 - 0.004 * std::min(i, 100) / 100), true}, s.get());
      seen |= s->status;
      most = std::max(most, s->work);
      ASSERT_TRUE(s->tools[0].force_N.allFinite());
      EXPECT_GE(s->tools[0].force_N.z(), 0);
    }
    std::printf("budget %.0f us (%.0f work units): largest tick %.0f units, %d points, status seen %x\n", budget,
                budget * kWorkPerUs, most, s->num_points, seen);
    if (budget < 10) {
      EXPECT_TRUE(seen & kOverBudget);
      EXPECT_LT(most, 3 * budget * kWorkPerUs + 5e4);
    } else {
      EXPECT_FALSE(seen & kOverBudget);
      EXPECT_GT(s->num_points, 4);
    }
  }
}

TEST(Contact, ConfigAndToolsAreValidated) {
  Block& b = block();
  ContactConfig cfg;
  cfg.max_points = -1;
  const ToolSpec tools[] = {sphere(0.004)};
  try {
    ContactSolver solver(*b.contact, cfg, tools);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "contact.max_points must be in 0..128 (0: sized from the scene), got -1");
  }
  cfg.max_points = 0;  // sized from the scene: points_cap_for
  ContactSolver sized(*b.contact, cfg, tools);
  EXPECT_GE(sized.config().max_points, 1);
  EXPECT_LE(sized.config().max_points, kMaxPoints);
  cfg.max_points = 8;
  const ToolSpec bad[] = {sphere(-1)};
  EXPECT_THROW(ContactSolver(*b.contact, cfg, bad), std::invalid_argument);
}

}  // namespace
}  // namespace tensorhap::rt
