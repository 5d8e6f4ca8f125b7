#include "tensorhap/rt/controller.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace tensorhap::rt {

const char* stage_name(int stage) noexcept {
  switch (stage) {
    case kStageRead:
      return "read";
    case kStageKinematics:
      return "kinematics";
    case kStageContact:
      return "contact";
    case kStageSafety:
      return "safety";
    case kStageWrite:
      return "write";
    case kStageTotal:
      return "total";
    default:
      return "unknown";
  }
}

void ControllerConfig::validate(int num_tools) const {
  if (!R_scene_device.allFinite() || (R_scene_device.transpose() * R_scene_device - Mat3::Identity()).norm() > 1e-6 ||
      R_scene_device.determinant() < 0)
    throw std::invalid_argument("mount.rotation must be a rotation matrix (orthonormal, det +1)");
  if (!t_scene_device_m.allFinite()) throw std::invalid_argument("mount.translation_m must be finite");
  for (int i = 0; i < num_tools; ++i) {
    const ToolMount& m = mounts[static_cast<std::size_t>(i)];
    if (!m.offset_device_m.allFinite() || !m.tip_scene_m.allFinite())
      throw std::invalid_argument("tool " + std::to_string(i) + ": mount position must be finite");
  }
}

ControllerState::ControllerState(const ContactModel& model, const SafetyConfig& safety_config)
    : contact(model), safety(safety_config) {}

Controller::Controller(const Device& device, Rig& rig, const ContactSolver& solver, const ControllerConfig& config,
                       Clock stage_clock)
    : device_(device), rig_(rig), solver_(solver), config_(config), clock_(stage_clock) {
  config_.validate(solver.num_tools());
  if (!clock_) throw std::invalid_argument("controller: a stage clock is required");
}

Vec3 Controller::tool_tip(int tool, const Vec3& x_device_m) const noexcept {
  const ToolMount& m = config_.mounts[static_cast<std::size_t>(tool)];
  if (m.kind == ToolMount::Kind::kFixed) return m.tip_scene_m;
  return config_.R_scene_device * (x_device_m + m.offset_device_m) + config_.t_scene_device_m;
}

void Controller::step(std::int64_t t_ns, bool overrun_fault, ControllerState* s) const noexcept {
  const std::int64_t t0 = clock_();
  const std::uint64_t tick = s->tick;
  const double dt_s = s->started ? 1e-9 * static_cast<double>(t_ns - s->last_t_ns) : 0.0;
  if (overrun_fault) s->safety.raise(Fault::kOverrun, tick, "overrun streak reached its limit");

  // 1. Read the device.
  rig_.read(t_ns, &s->rig);
  const bool usable = s->safety.check_rig(tick, s->rig.ok, s->rig.q, s->rig.qd);
  const std::int64_t t1 = clock_();

  // 2. Kinematics and tool poses. With no usable sample, tools are lifted away (no contact) and safety zeroes.
  Vec3 x = Vec3::Zero(), v = Vec3::Zero();
  Mat3 J = Mat3::Zero();
  if (usable) {
    device_.forward(s->rig.q, &x, &J);
    v = J * s->rig.qd;
  }
  const int nt = solver_.num_tools();
  for (int i = 0; i < nt; ++i) {
    ToolPose& p = s->poses[static_cast<std::size_t>(i)];
    const bool fixed = config_.mounts[static_cast<std::size_t>(i)].kind == ToolMount::Kind::kFixed;
    p.active = usable || fixed;
    if (p.active) p.tip_m = tool_tip(i, x);
  }
  const std::int64_t t2 = clock_();

  // 3. Contact and the force of the organ on the device's tools, scene frame -> device frame.
  solver_.step(std::span<const ToolPose>(s->poses.data(), static_cast<std::size_t>(nt)), &s->contact);
  Vec3 f_scene = Vec3::Zero();
  for (int i = 0; i < nt; ++i)
    if (config_.mounts[static_cast<std::size_t>(i)].kind == ToolMount::Kind::kDevice)
      f_scene += s->contact.tools[static_cast<std::size_t>(i)].force_N;
  const Vec3 f_model = config_.R_scene_device.transpose() * f_scene;
  if (s->contact.status & kSolveFailed) s->safety.raise(Fault::kContact, tick, "contact solve broke down");
  const std::int64_t t3 = clock_();

  // 4. Safety on the force, then J^T F, motor torques and safety on the torques.
  const double dt_safe = s->started ? dt_s : 1e-3;  // the first tick has no interval; safety needs dt > 0
  const bool enable = s->rig.enable;
  const Vec3 f_out = s->safety.filter_force(tick, dt_safe, f_model, x, v, enable && usable);
  const Vec3 tau_joint = J.transpose() * f_out;
  const Vec3 tau_motor = s->safety.filter_torque(tick, dt_safe, device_.motor_torque(tau_joint), enable && usable);
  const bool live = s->safety.live(enable) && usable;
  const std::int64_t t4 = clock_();

  // 5. Write.
  s->command.motor_torque = live ? tau_motor : Vec3::Zero();
  s->command.enable = live;
  rig_.write(t_ns, s->command);
  const std::int64_t t5 = clock_();

  // Bookkeeping: histograms, sample, peaks.
  const std::int64_t stage[kNumStages] = {t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t5 - t0};
  TickSample& o = s->sample;
  o.tick = tick;
  o.t_ns = t_ns;
  for (int i = 0; i < kNumStages; ++i) {
    s->stage_hist[static_cast<std::size_t>(i)].record(stage[i]);
    o.stage_ns[i] = static_cast<std::int32_t>(std::min<std::int64_t>(stage[i], INT32_MAX));
  }
  for (int i = 0; i < 3; ++i) {
    o.q[i] = s->rig.q[i];
    o.x_device_m[i] = x[i];
    o.v_device_m_s[i] = v[i];
    o.f_model_N[i] = f_model[i];
    o.f_out_N[i] = f_out[i];
    o.tau_motor_Nm[i] = s->command.motor_torque[i];
  }
  for (int t = 0; t < kMaxTools; ++t) {
    const bool have = t < nt;
    for (int i = 0; i < 3; ++i) o.tip_scene_m[t][i] = have ? s->poses[static_cast<std::size_t>(t)].tip_m[i] : 0.0;
    o.indentation_m[t] = have ? s->contact.tools[static_cast<std::size_t>(t)].indentation_m : 0.0;
    o.points[t] = have ? s->contact.tools[static_cast<std::size_t>(t)].num_points : 0;
  }
  s->contacts.tick = tick;
  s->contacts.bank_checksum = solver_.model().bank().header().checksum;
  make_contact_sample(s->contact, &s->contacts);
  o.faults = s->safety.faults();
  o.contact_status = s->contact.status;
  o.rig_status = s->rig.status;
  o.iterations = s->contact.iterations;
  o.enable = enable;
  o.live = live;
  o.rig_ok = s->rig.ok;
  o.passivity_energy_J = s->safety.stats().passivity_energy_J;
  o.passivity_damping_Ns_per_m = s->safety.stats().pc_damping_Ns_per_m;
  s->peak_force_N = std::max(s->peak_force_N, f_out.norm());
  s->peak_points = std::max(s->peak_points, s->contact.num_points);
  if (s->contact.status & kCapReached) ++s->cap_ticks;
  if (s->contact.status & kNotConverged) ++s->not_converged_ticks;
  if (s->contact.status & kIllConditioned) ++s->ill_conditioned_ticks;
  if (s->contact.status & kOutsideLinear) ++s->outside_linear_ticks;
  s->last_t_ns = t_ns;
  s->started = true;
  ++s->tick;
}

void make_contact_sample(const ContactState& s, ContactSample* out) noexcept {
  // Slot a of the solver holds one node; slot_out[a] is that node's entry in `out` (-1: not yet listed).
  std::array<std::int16_t, kMaxSlots> slot_out;
  slot_out.fill(-1);
  int n = 0;
  for (int p = 0; p < s.num_points; ++p) {
    const ContactPoint& pt = s.points[static_cast<std::size_t>(p)];
    for (int i = 0; i < pt.num_nodes; ++i) {
      const int a = pt.slot[i];
      if (a < 0 || a >= kMaxSlots) continue;  // not allocated: the solver gave this point no force either
      std::int16_t& e = slot_out[static_cast<std::size_t>(a)];
      if (e < 0) {
        e = static_cast<std::int16_t>(n);
        out->node[n] = pt.node[i];
        for (double& f : out->force_N[n]) f = 0;
        ++n;
      }
      for (int j = 0; j < 3; ++j) out->force_N[e][j] += pt.w[i] * pt.force_N[j];
    }
  }
  out->num_nodes = n;
}

}  // namespace tensorhap::rt
