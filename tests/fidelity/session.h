// Scripted haptic sessions in simulated time, for the fidelity tests: a rig file and a scene (the shipped ones,
// or variants edited in code), the bank built once per scene and stiffness, the real controller stepped at the rig's
// rate against the simulated rig, and every tick recorded. Deterministic: no clock, no threads.
#pragma once

#include <unistd.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "scratch.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rt/controller.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"
#include "tensorhapd/config.h"

namespace tensorhap::fidelity {

using V3 = Eigen::Vector3d;

/// A scene's organ: its model and bank (built in-process, once per test binary per scene and stiffness factor).
struct Organ {
  std::unique_ptr<scene::Model> model;
  std::unique_ptr<bank::Bank> bank;
  std::unique_ptr<rt::ContactModel> contact;
};

inline const Organ& organ(const std::string& scene_rel, double youngs_scale = 1.0) {
  static std::map<std::pair<std::string, double>, std::unique_ptr<Organ>> cache;
  auto& slot = cache[{scene_rel, youngs_scale}];
  if (slot) return *slot;
  slot = std::make_unique<Organ>();
  scene::Scene sc = scene::load_scene(std::filesystem::path(TENSORHAP_SOURCE_DIR) / scene_rel);
  sc.material.youngs_pa *= youngs_scale;
  for (auto& t : sc.material.per_tag) t.youngs_pa *= youngs_scale;
  slot->model = std::make_unique<scene::Model>(scene::build_model(sc));
  builder::BuildOptions opt;
  opt.threads = 2;
  const builder::BuildResult built = builder::build_bank(*slot->model, opt);
  const auto path = std::filesystem::temp_directory_path() /
                    ("fidelity_" + std::to_string(::getpid()) + "_" + std::to_string(cache.size()) + ".bank");
  bank::write_bank(path, built.data);
  slot->bank = std::make_unique<bank::Bank>(bank::Bank::open(path));
  std::filesystem::remove(path);
  slot->contact = std::make_unique<rt::ContactModel>(*slot->bank);
  return *slot;
}

struct Tick {
  double t_s = 0;
  V3 f_out = V3::Zero();    ///< rendered force (device frame, after safety)
  V3 f_model = V3::Zero();  ///< the organ's force on the device (device frame, before safety)
  V3 x = V3::Zero();        ///< handle position (device frame, measured)
  std::uint32_t faults = 0, status = 0;
  int points = 0;
  int unheld = 0;  ///< ContactState::unheld_inside
  double indentation_m = 0;
  double penetration = -1;  ///< deepest touchable node inside a tool, in its radii (sampled ticks; -1: not checked)
  /// The contact's stiffness as the hand feels it, device frame: with the contact set and its stick/slip states
  /// held, the model force changes by -k_dev * (hand motion) (coupling included; sum over the handle's tools).
  Eigen::Matrix3d k_dev = Eigen::Matrix3d::Zero();
  double passivity_damping = 0;  ///< the passivity controller's damper this tick (N s/m)
  double passivity_energy = 0;   ///< its observed energy (J)
};

struct SessionSpec {
  std::string rig = "config/rigs/sim.toml";
  std::string scene = "config/scenes/liver.toml";
  double youngs_scale = 1.0;
  double duration_s = 10.0;
  std::function<void(daemon::RigConfig&, daemon::SceneTools&)> edit;  ///< changes to the shipped files
  int penetration_every = 0;     ///< check every touchable node against the tools every this many ticks (0: never)
  bool check_invariants = true;  ///< the solver's bookkeeping, every tick (a failure throws, naming the tick)
  std::function<void(const rt::ControllerState&, std::int64_t tick)> on_tick;  ///< diagnostics
};

struct Session {
  std::vector<Tick> ticks;
  std::uint64_t cap = 0, not_converged = 0, ill = 0, over_budget = 0, truncated = 0;
  double peak_force = 0;
  double handle_tool_radius_m = 0;  ///< the smallest radius of the tools on the handle
  double mu = 0;                    ///< the law's friction coefficient (0 frictionless, mu, sticky_mu)
};

/// The deepest a touchable node is inside a tool, in the tool's radii: beyond what is left of its entry layer when it
/// is a node point being brought out (ContactConfig::entry_ticks), and only on a surface the tool faces
/// (docs/contact.md).
inline double deepest_inside(const rt::ContactSolver& solver, const rt::ContactState& s,
                             std::span<const rt::ToolPose> poses) {
  double worst = 0;
  const rt::ContactModel& m = solver.model();
  std::map<std::uint32_t, double> layer;  // node points still being brought out: what is left of their entry
  for (int p = 0; p < s.num_points; ++p) {
    const rt::ContactPoint& pt = s.points[static_cast<std::size_t>(p)];
    if (!pt.face && pt.entry_m > 0) layer[pt.node[0]] = pt.entry_m;
  }
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
    if (m.candidate(k) < 0) continue;
    const auto l = layer.find(k);
    const double allowed = l == layer.end() ? 0.0 : l->second;
    const V3 x = m.rest(k) + solver.displacement(s, k);
    for (int t = 0; t < solver.num_tools(); ++t) {
      if (!poses[static_cast<std::size_t>(t)].active) continue;
      const rt::ToolSpec& spec = solver.tool(t);
      const V3 a = s.tools[static_cast<std::size_t>(t)].proxy_tip_m;
      const V3 b = spec.shape == rt::ToolShape::kCapsule ? V3(a + spec.length_m * spec.axis) : a;
      const V3 d = b - a;
      const double u = d.squaredNorm() > 0 ? std::clamp((x - a).dot(d) / d.squaredNorm(), 0.0, 1.0) : 0.0;
      const V3 q = a + u * d;
      // Only a surface the tool faces (docs/contact.md: a node is touched from outside its surface only).
      if (m.normal(k).dot(q - x) < 0) continue;
      const double depth = (spec.radius_m - (x - q).norm() - allowed) / spec.radius_m;
      worst = std::max(worst, depth);
    }
  }
  return worst;
}

inline std::int64_t fake_clock() noexcept {
  static std::int64_t ns = 0;
  return ns += 100;
}

inline Session run_session(const SessionSpec& spec) {
  const std::filesystem::path src = TENSORHAP_SOURCE_DIR;
  daemon::RigConfig rig = daemon::load_rig_config(src / spec.rig);
  daemon::SceneTools tools = daemon::load_scene_tools(src / spec.scene);
  if (spec.edit) spec.edit(rig, tools);
  const Organ& o = organ(spec.scene, spec.youngs_scale);
  const auto device = rt::make_device(rig.device);
  drivers::SimRig sim(*device, rig.sim);
  const std::vector<rt::ToolSpec> specs = daemon::tool_specs(tools, rig);
  const rt::ContactSolver solver(*o.contact, rig.contact, specs);
  const rt::ControllerConfig cc = daemon::controller_config(rig, tools);
  const rt::Controller controller(*device, sim, solver, cc, &fake_clock);
  auto state = std::make_unique<rt::ControllerState>(*o.contact, rig.safety);
  sim.start(0);
  Session out;
  out.mu = rig.contact.law == rt::ContactLaw::kCoulomb  ? rig.contact.mu
           : rig.contact.law == rt::ContactLaw::kSticky ? rig.contact.sticky_mu
                                                        : 0.0;
  for (std::size_t k = 0; k < specs.size(); ++k)
    if (cc.mounts[k].kind == rt::ToolMount::Kind::kDevice &&
        (out.handle_tool_radius_m == 0 || specs[k].radius_m < out.handle_tool_radius_m))
      out.handle_tool_radius_m = specs[k].radius_m;
  const std::int64_t period = rig.realtime.period_ns();
  const auto n = static_cast<std::int64_t>(spec.duration_s * 1e9 / static_cast<double>(period));
  out.ticks.reserve(static_cast<std::size_t>(n));
  for (std::int64_t i = 1; i <= n; ++i) {
    controller.step(i * period, false, state.get());
    if (spec.check_invariants)
      if (const char* why = rt::detail::check_invariants(state->contact, *o.contact); *why)
        throw std::runtime_error("tick " + std::to_string(i) + ": " + why);
    if (spec.on_tick) spec.on_tick(*state, i);
    const rt::TickSample& smp = state->sample;
    Tick t;
    t.t_s = 1e-9 * static_cast<double>(smp.t_ns);
    t.f_out = V3(smp.f_out_N[0], smp.f_out_N[1], smp.f_out_N[2]);
    t.f_model = V3(smp.f_model_N[0], smp.f_model_N[1], smp.f_model_N[2]);
    t.x = V3(smp.x_device_m[0], smp.x_device_m[1], smp.x_device_m[2]);
    t.faults = smp.faults;
    t.status = smp.contact_status;
    t.points = state->contact.num_points;
    t.unheld = state->contact.unheld_inside;
    t.indentation_m = smp.indentation_m[0];
    t.passivity_damping = smp.passivity_damping_Ns_per_m;
    t.passivity_energy = smp.passivity_energy_J;
    for (int k = 0; k < solver.num_tools(); ++k)
      if (cc.mounts[static_cast<std::size_t>(k)].kind == rt::ToolMount::Kind::kDevice)
        t.k_dev += cc.R_scene_device.transpose() * solver.tangent_stiffness(state->contact, k) * cc.R_scene_device;
    if (spec.penetration_every > 0 && i % spec.penetration_every == 0)
      t.penetration =
          deepest_inside(solver, state->contact, std::span<const rt::ToolPose>(state->poses.data(), specs.size()));
    out.peak_force = std::max(out.peak_force, t.f_out.norm());
    out.ticks.push_back(t);
  }
  out.cap = state->cap_ticks, out.not_converged = state->not_converged_ticks, out.ill = state->ill_conditioned_ticks;
  for (const Tick& t : out.ticks) {
    out.over_budget += (t.status & rt::kOverBudget) != 0;
    out.truncated += (t.status & rt::kNearTruncated) != 0;
  }
  return out;
}

}  // namespace tensorhap::fidelity
