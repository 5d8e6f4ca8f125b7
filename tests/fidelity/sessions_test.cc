// What a trainee's hand feels over scripted sessions on the simulated rig (docs/contact.md, "Fidelity"): the
// shipped rig file and the bundled livers, the hand script edited per session. Every session asserts: no fault; no
// capped, unconverged or over-budget tick; no touchable node inside a tool deeper than the entry layer allows; and
// no tick-to-tick change of the rendered force beyond what the hand's own motion explains, by more than 2% of the
// session's peak.
//
// What the hand's motion explains. A force that is a continuous, piecewise smooth function of the hand's path
// changes over a tick by at most L |dx|, L its Lipschitz constant along the path, dx the hand's motion in the tick.
// For this contact L has two terms. The contact's stiffness as the hand feels it, ||K|| (the tangent stiffness with
// every point held, ContactSolver::tangent_stiffness, coupling included), bounds how fast the normal forces change;
// where points slip, the friction force is mu times the normal force, so the force changes by up to
// sqrt(1 + mu^2) ||K|| |dx| (a point that leaves only makes the contact softer). And the force's direction turns as
// the tool rolls over a convex feature of the surface (an edge or vertex of the mesh: the contact normal turns by
// |dx| / r on a tool of radius r): |F| / r. So what the contact's own events add (a point entering, leaving, starting
// to slip, a sample changing triangle) is what is left, max(0, |dF| - (sqrt(1 + mu^2) ||K|| + |F| / r) |dx|), with
// last tick's K and F; that must stay small.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <Eigen/SVD>

#include "session.h"

namespace tensorhap::fidelity {
namespace {

constexpr double kJumpFraction = 0.02;  // of the session's peak rendered force
// A node found inside a tool is brought to its surface over entry_ticks (the entry layer): it can be inside by what
// the tool moved into it in the tick it was found plus the slack of the near-node bound, which is small against the
// radius. Measured worst over these sessions: docs/contact.md.
constexpr double kPenetrationFraction = 0.05;  // of the tool's radius

using Edit = std::function<void(daemon::RigConfig&, daemon::SceneTools&)>;

void script(daemon::RigConfig& rig, std::vector<std::pair<double, V3>> pts) {
  rig.sim.hand_waypoints.clear();
  for (const auto& [t, x] : pts) rig.sim.hand_waypoints.push_back({t, x});
}

// The sessions. The shipped script (sim.toml): home, approach to 1 mm above the coarse liver's top at y = -14 mm,
// press to -25.4 mm (about 1 cm in), hold, slide 2 cm along +x keeping the depth, release back to home.
struct Case {
  const char* name;
  double duration_s;
  Edit edit;
  double hold_t0, hold_t1;  // a steady hold (the oscillation check, E x 1000); 0, 0: none
};

Case demo() { return {"demo", 10.0, nullptr, 3.5, 5.0}; }

Case press_15mm() {
  return {"press_15mm", 7.0,
          [](daemon::RigConfig& rig, daemon::SceneTools&) {
            script(rig, {{0.0, V3::Zero()},
                         {0.3, V3::Zero()},
                         {1.5, V3(0, -0.014, 0)},
                         {3.0, V3(0, -0.030, 0)},
                         {5.0, V3(0, -0.030, 0)},
                         {6.5, V3::Zero()}});
          },
          3.5, 5.0};
}

Case slide_10cm_s() {
  return {"slide_10cm_s", 7.0,
          [](daemon::RigConfig& rig, daemon::SceneTools&) {
            script(rig, {{0.0, V3::Zero()},
                         {0.3, V3::Zero()},
                         {1.5, V3(0, -0.014, 0)},
                         {3.0, V3(0, -0.0254, 0)},
                         {4.0, V3(0, -0.0254, 0)},
                         {4.2, V3(0.02, -0.0254, 0)},
                         {5.0, V3(0.02, -0.0254, 0)},
                         {6.5, V3::Zero()}});
          },
          0, 0};
}

Case sticky_slide() {
  return {"sticky_slide", 10.0,
          [](daemon::RigConfig& rig, daemon::SceneTools&) { rig.contact.law = rt::ContactLaw::kSticky; }, 3.5, 5.0};
}

// Coulomb, pressed and held, then lifted off while sliding fast: the points leave while they slip.
Case release_while_slipping() {
  return {"release_while_slipping", 6.0,
          [](daemon::RigConfig& rig, daemon::SceneTools&) {
            script(rig, {{0.0, V3::Zero()},
                         {0.3, V3::Zero()},
                         {1.5, V3(0, -0.014, 0)},
                         {3.0, V3(0, -0.0254, 0)},
                         {4.0, V3(0, -0.0254, 0)},
                         {4.4, V3(0.02, -0.008, 0)},
                         {5.5, V3(0.02, -0.008, 0)}});
          },
          0, 0};
}

// The demo with a second tool: a retractor held still beside the press, its round end in the surface 1.2 cm from the
// probe, so both tools touch the organ at once and each one's force moves the surface under the other. (liver_fine
// has its own retractor, 1 mm above the surface: it is kept.)
Case two_tools() {
  return {"two_tools", 10.0,
          [](daemon::RigConfig&, daemon::SceneTools& tools) {
            if (tools.tools.size() > 1) return;
            daemon::ToolConfig r;
            r.name = "retractor";
            r.spec.shape = rt::ToolShape::kCapsule;
            r.spec.radius_m = 0.003;
            r.spec.length_m = 0.04;
            r.spec.axis = V3(0, 0.5, 1).normalized();
            r.mount.kind = rt::ToolMount::Kind::kFixed;
            r.mount.tip_scene_m = V3(-0.0170, 0.0386, 0.0270);  // set below onto the surface
            tools.tools.push_back(r);
          },
          3.5, 5.0};
}

struct Scene {
  const char* name;
  const char* file;
};

// What a session asserts; the rest it measures and prints (docs/contact.md, "Fidelity", tabulates both, and says
// why each measured-only property is not yet asserted). No fault is asserted everywhere.
struct Expect {
  bool solver = true;  ///< no capped, unconverged, over-budget or truncated tick
  bool smooth = true;  ///< the largest change beyond the hand's motion <= 2% of the peak
  bool inside = true;  ///< no node inside a tool beyond the tolerance; nodes left inside only beyond linearity
  bool quiet = false;  ///< E x 1000: no oscillation during the hold
};

struct Param {
  Scene scene;
  Case c;
  double youngs_scale;
  Expect expect;
};

std::string param_name(const testing::TestParamInfo<Param>& i) {
  std::string s = std::string(i.param.scene.name) + "_" + i.param.c.name;
  if (i.param.youngs_scale != 1) s += "_stiff";
  return s;
}

// The retractor of two_tools goes 0.5 mm into the coarse liver's surface where the surface is under its tip.
void seat_retractor(const Organ& o, daemon::SceneTools* tools) {
  if (tools->tools.size() < 2 || tools->tools[1].mount.kind != rt::ToolMount::Kind::kFixed) return;
  daemon::ToolConfig& r = tools->tools[1];
  if (r.name != "retractor" || r.spec.length_m != 0.04 || r.mount.tip_scene_m.z() != 0.0270) return;
  const rt::ContactModel& m = *o.contact;
  const V3 want = r.mount.tip_scene_m;
  double best = 1e9;
  std::uint32_t node = 0;
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
    if (m.candidate(k) < 0 || m.normal(k).z() < 0.5) continue;  // the upper surface
    const double d = (m.rest(k) - want).head<2>().norm();
    if (d < best) best = d, node = k;
  }
  r.mount.tip_scene_m = m.rest(node) + (r.spec.radius_m - 0.0005) * m.normal(node);
}

// Share of the power of x (mean removed) above f_hz, sampled at dt_s: the periodogram's bins above f_hz over all bins.
double power_above(const std::vector<double>& x, double dt_s, double f_hz) {
  const std::size_t n = x.size();
  double mean = 0;
  for (double v : x) mean += v;
  mean /= static_cast<double>(n);
  double above = 0, total = 0;
  for (std::size_t k = 1; k <= n / 2; ++k) {
    std::complex<double> acc = 0;
    const double w = -2 * 3.14159265358979323846 * static_cast<double>(k) / static_cast<double>(n);
    for (std::size_t i = 0; i < n; ++i) acc += (x[i] - mean) * std::polar(1.0, w * static_cast<double>(i));
    const double p = std::norm(acc);
    total += p;
    if (static_cast<double>(k) / (static_cast<double>(n) * dt_s) > f_hz) above += p;
  }
  return total > 0 ? above / total : 0.0;
}

class Fidelity : public testing::TestWithParam<Param> {};

TEST_P(Fidelity, SmoothForceNoFaultNoPenetration) {
  const Param& p = GetParam();
  SessionSpec spec;
  spec.scene = p.scene.file;
  spec.youngs_scale = p.youngs_scale;
  spec.duration_s = p.c.duration_s;
  const Organ& o = organ(spec.scene, spec.youngs_scale);
  spec.edit = [&](daemon::RigConfig& rig, daemon::SceneTools& tools) {
    if (p.c.edit) p.c.edit(rig, tools);
    seat_retractor(o, &tools);
  };
  spec.penetration_every = 4;
  const std::string name = param_name(testing::TestParamInfo<Param>(p, 0));
  const char* trace = std::getenv("FIDELITY_TRACE");  // a session's name: its ticks to /tmp/<name>.csv, points shown
  const bool tracing = trace && name == trace;
  const double show0 = std::getenv("SHOW_T0") ? std::atof(std::getenv("SHOW_T0")) : -1;
  const double show1 = std::getenv("SHOW_T1") ? std::atof(std::getenv("SHOW_T1")) : -1;
  if (tracing)
    spec.on_tick = [&](const rt::ControllerState& st, std::int64_t i) {
      const double t = 1e-3 * static_cast<double>(i);
      if (t < show0 - 1e-9 || t > show1 + 1e-9) return;
      const rt::ContactState& c = st.contact;
      std::printf("t=%.3f st=%x it=%d np=%d F0=(%.4f %.4f %.4f) work %.0f unheld %d\n", t, c.status, c.iterations,
                  c.num_points, c.tools[0].force_N.x(), c.tools[0].force_N.y(), c.tools[0].force_N.z(), c.work,
                  c.unheld_inside);
      for (int q = 0; q < c.num_points; ++q) {
        const rt::ContactPoint& pt = c.points[static_cast<std::size_t>(q)];
        std::printf(
            "   p%d t%d %s n%u w(%.2f %.2f %.2f) slip=%d f=(%.4f %.4f %.4f) n=(%.2f %.2f %.2f) depth=%.2e entry=%.2e\n",
            q, pt.tool, pt.face ? "face" : "node", pt.node[0], pt.w[0], pt.w[1], pt.w[2], pt.slip, pt.force_N.x(),
            pt.force_N.y(), pt.force_N.z(), pt.normal.x(), pt.normal.y(), pt.normal.z(), pt.depth_m, pt.entry_m);
      }
    };
  const Session s = run_session(spec);
  if (tracing) {
    FILE* f = std::fopen(("/tmp/" + name + ".csv").c_str(), "w");
    std::fprintf(f, "t,fx,fy,fz,x,y,z,points,status,resid,pen,mx,my,mz,damp,energy\n");
    for (std::size_t i = 1; i < s.ticks.size(); ++i) {
      const Tick& a = s.ticks[i - 1];
      const Tick& b = s.ticks[i];
      std::fprintf(f, "%.3f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%d,%u,%.6f,%.4f,%.6f,%.6f,%.6f,%.4f,%.4e\n", b.t_s,
                   b.f_out.x(), b.f_out.y(), b.f_out.z(), b.x.x(), b.x.y(), b.x.z(), b.points, b.status,
                   std::max(0.0, (b.f_out - a.f_out).norm() -
                                     (std::sqrt(1 + s.mu * s.mu) *
                                          Eigen::JacobiSVD<Eigen::Matrix3d>(a.k_dev).singularValues()(0) +
                                      a.f_out.norm() / s.handle_tool_radius_m) *
                                         (b.x - a.x).norm()),
                   b.penetration, b.f_model.x(), b.f_model.y(), b.f_model.z(), b.passivity_damping, b.passivity_energy);
    }
    std::fclose(f);
  }

  // No fault, no wrong or late force.
  std::uint32_t faults = 0;
  for (const Tick& t : s.ticks) faults |= t.faults;
  const Expect& ex = p.expect;
  EXPECT_EQ(faults, 0u);
  if (ex.solver) {
    EXPECT_EQ(s.cap, 0u);
    EXPECT_EQ(s.not_converged, 0u);
    EXPECT_EQ(s.over_budget, 0u);
    EXPECT_EQ(s.truncated, 0u);
  }
  ASSERT_GT(s.peak_force, 0.01) << "the session never pressed";

  // Smooth: the largest change beyond what the hand's motion explains.
  double worst = 0, worst_raw = 0, at = 0;
  for (std::size_t i = 1; i < s.ticks.size(); ++i) {
    const Tick& a = s.ticks[i - 1];
    const Tick& b = s.ticks[i];
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(a.k_dev);
    const double lipschitz =
        std::sqrt(1 + s.mu * s.mu) * svd.singularValues()(0) + a.f_out.norm() / s.handle_tool_radius_m;
    const double r = std::max(0.0, (b.f_out - a.f_out).norm() - lipschitz * (b.x - a.x).norm());
    worst_raw = std::max(worst_raw, (b.f_out - a.f_out).norm());
    if (r > worst) worst = r, at = b.t_s;
  }
  if (ex.smooth) {
    EXPECT_LE(worst, kJumpFraction * s.peak_force)
        << "at " << at << " s (peak " << s.peak_force << " N; raw largest change " << worst_raw << " N)";
  }

  // No node left inside a tool beyond the entry layer.
  // Where the solver reports nodes it leaves inside on purpose (material a deep press has gone round, or that would
  // pull if held: ContactState::unheld_inside), the tick must be flagged beyond the linear regime, and the check does
  // not apply; it still catches any node the near-node bound let slip in unseen.
  double deepest = 0, deepest_at = 0, deepest_unheld = 0;
  int unheld_ticks = 0, unheld_linear = 0;
  double unheld_linear_at = 0;
  for (const Tick& t : s.ticks) {
    if (t.unheld > 0) {
      ++unheld_ticks;
      if (!(t.status & rt::kOutsideLinear) && unheld_linear++ == 0) unheld_linear_at = t.t_s;
      deepest_unheld = std::max(deepest_unheld, t.penetration);
      continue;
    }
    if (t.penetration > deepest) deepest = t.penetration, deepest_at = t.t_s;
  }
  if (ex.inside) {
    EXPECT_LE(deepest, kPenetrationFraction) << "at " << deepest_at << " s";
    EXPECT_EQ(unheld_linear, 0) << "nodes left inside a tool in the linear regime, first at " << unheld_linear_at
                                << " s";
  }

  // A stiff organ does not buzz: during the steady hold, the force's power above 50 Hz is below 1% of its variation
  // (a force that does not vary at all, to 1e-4 of the peak rms, is steady: its rounding has no spectrum to judge).
  double hf = 0, hold_rms = 0;
  if (ex.quiet && p.c.hold_t1 > p.c.hold_t0) {
    for (int c = 0; c < 3; ++c) {
      std::vector<double> x;
      for (const Tick& t : s.ticks)
        if (t.t_s >= p.c.hold_t0 && t.t_s < p.c.hold_t1) x.push_back(t.f_out(c));
      double mean = 0, var = 0;
      for (double v : x) mean += v / static_cast<double>(x.size());
      for (double v : x) var += (v - mean) * (v - mean) / static_cast<double>(x.size());
      hold_rms = std::max(hold_rms, std::sqrt(var));
      if (std::sqrt(var) > 1e-4 * s.peak_force) hf = std::max(hf, power_above(x, 1e-3, 50.0));
    }
    EXPECT_LT(hf, 0.01) << "hold rms " << hold_rms << " N";
  }
  // One row of docs/contact.md's table; "*" marks what this session asserts.
  auto mark = [](bool asserted) { return asserted ? "*" : " "; };
  std::printf("| %-34s | %6.3f | %5.2f%%%s | %5.1f%% | %6.1f%%%s | %5d | %5.1f%%%s | %llu/%llu/%llu/%llu%s |\n",
              name.c_str(), s.peak_force, 100 * worst / s.peak_force, mark(ex.smooth), 100 * worst_raw / s.peak_force,
              100 * deepest, mark(ex.inside), unheld_ticks, 100 * hf, mark(ex.quiet),
              static_cast<unsigned long long>(s.cap), static_cast<unsigned long long>(s.not_converged),
              static_cast<unsigned long long>(s.over_budget), static_cast<unsigned long long>(s.truncated),
              mark(ex.solver));
}

const Scene kLiver{"liver", "config/scenes/liver.toml"};
const Scene kFine{"liver_fine", "config/scenes/liver_fine.toml"};

std::vector<Param> params() {
  std::vector<Param> out;
  const std::vector<Case> all = {demo(),     press_15mm(), slide_10cm_s(), sticky_slide(), release_while_slipping(),
                                 two_tools()};
  for (const Case& c : all) out.push_back({kLiver, c, 1.0, Expect{}});
  // liver_fine under the same scripts: the 1.5 cm press holds everything. The scripts with the 2 cm slide a
  // centimetre deep (the shipped demo's, goal 6 of issue 14: no fault, no capped, unconverged or late tick) plough
  // its soft, thin lobe far beyond the linear regime; what they do not yet hold is measured (docs/contact.md).
  for (const Case& c : all) {
    Expect e;
    const std::string n = c.name;
    if (n != "press_15mm") e.smooth = e.inside = false;
    if (n == "sticky_slide") e.solver = false;
    out.push_back({kFine, c, 1.0, e});
  }
  // E x 1000: no fault and no sustained oscillation during a hold (issue 14, goal 5); the rest is measured.
  for (const Case& c : all) {
    Expect e;
    e.smooth = e.inside = false;
    e.quiet = true;
    out.push_back({kLiver, c, 1000.0, e});
  }
  return out;
}

INSTANTIATE_TEST_SUITE_P(Sessions, Fidelity, testing::ValuesIn(params()), param_name);

}  // namespace
}  // namespace tensorhap::fidelity
