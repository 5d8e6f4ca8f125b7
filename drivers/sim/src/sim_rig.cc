#include "tensorhap/drivers/sim_rig.h"

#include "tensorhap/rt/validate.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace tensorhap::drivers {

using rt::Mat3;
using rt::Vec3;

namespace {

using rt::validation::fail;
using rt::validation::indexed;

void require(bool ok, const std::string& name, const char* what, double got) {
  if (!ok) fail(name, what, got);
}

// NaN and infinity are named as such; otherwise the sign rule.
void require_scalar(const std::string& name, double v, bool positive) {
  require(std::isfinite(v), name, "finite", v);
  require(positive ? v > 0.0 : v >= 0.0, name, positive ? "> 0" : ">= 0", v);
}

void require_vec(const char* name, const Vec3& v, bool positive) {
  for (int i = 0; i < rt::kJoints; ++i) require_scalar(indexed(name, i), v[i], positive);
}

void validate(const SimRigConfig& c) {
  require_vec("sim.joint_inertia_kg_m2", c.joint_inertia_kg_m2, true);
  require_scalar("sim.handle_mass_kg", c.handle_mass_kg, false);
  require_vec("sim.viscous_damping_Nms", c.viscous_damping_Nms, false);
  require_vec("sim.coulomb_friction_Nm", c.coulomb_friction_Nm, false);
  require_vec("sim.breakaway_friction_Nm", c.breakaway_friction_Nm, false);
  for (int i = 0; i < rt::kJoints; ++i) {
    require(c.breakaway_friction_Nm[i] >= c.coulomb_friction_Nm[i], indexed("sim.breakaway_friction_Nm", i),
            ">= sim.coulomb_friction_Nm", c.breakaway_friction_Nm[i]);
    require(std::isfinite(c.gravity_m_s2[i]), indexed("sim.gravity_m_s2", i), "finite", c.gravity_m_s2[i]);
    require(std::isfinite(c.q0[i]), indexed("sim.q0", i), "finite", c.q0[i]);
    require(std::isfinite(c.qd0[i]), indexed("sim.qd0", i), "finite", c.qd0[i]);
  }
  require_vec("sim.encoder_counts_per_rev", c.encoder_counts_per_rev, true);
  require_scalar("sim.velocity_filter_hz", c.velocity_filter_hz, true);
  require_vec("sim.motor_torque_limit_Nm", c.motor_torque_limit_Nm, true);
  require(c.physics_rate_hz >= 1e3 && c.physics_rate_hz <= 1e6, "sim.physics_rate_hz", "in [1e3, 1e6]",
          c.physics_rate_hz);
  require_scalar("sim.hand_stiffness_N_m", c.hand_stiffness_N_m, false);
  require_scalar("sim.hand_damping_Ns_m", c.hand_damping_Ns_m, false);
  for (std::size_t k = 0; k < c.hand_waypoints.size(); ++k) {
    const std::string n = "sim.hand_waypoints[" + std::to_string(k) + "]";
    const HandWaypoint& w = c.hand_waypoints[k];
    require(std::isfinite(w.t_s), n + ".t_s", "finite", w.t_s);
    if (k > 0) {
      require(w.t_s > c.hand_waypoints[k - 1].t_s, n + ".t_s", "> the previous waypoint's t_s", w.t_s);
    }
    for (int i = 0; i < 3; ++i) {
      require(std::isfinite(w.x_device_m[i]), n + ".x_device_m[" + std::to_string(i) + "]", "finite", w.x_device_m[i]);
    }
  }
  for (std::size_t k = 0; k < c.enable_held.size(); ++k) {
    const std::string n = "sim.enable_held[" + std::to_string(k) + "]";
    const TimeInterval& iv = c.enable_held[k];
    require(std::isfinite(iv.begin_s), n + ".begin_s", "finite", iv.begin_s);
    require(iv.end_s > iv.begin_s, n + ".end_s", "> begin_s", iv.end_s);
  }
}

// Minimum-jerk blend s(u) = 10u^3 - 15u^4 + 6u^5 on u in [0, 1], and ds/du.
double min_jerk(double u) { return u * u * u * (10.0 + u * (-15.0 + 6.0 * u)); }
double min_jerk_d(double u) { return 30.0 * u * u * (1.0 - u) * (1.0 - u); }

}  // namespace

SimRig::SimRig(const rt::Device& device, SimRigConfig config) : device_(device), config_(std::move(config)) {
  validate(config_);
  dt_ns_ = std::llround(1e9 / config_.physics_rate_hz);
  dt_s_ = static_cast<double>(dt_ns_) * 1e-9;
  encoder_step_rad_ = (2.0 * std::numbers::pi) * config_.encoder_counts_per_rev.cwiseInverse();
  const double tau_filter_s = 1.0 / (2.0 * std::numbers::pi * config_.velocity_filter_hz);
  filter_alpha_ = dt_s_ / (dt_s_ + tau_filter_s);
  any_friction_ = config_.breakaway_friction_Nm.maxCoeff() > 0.0;
}

SimRig::SimRig(std::unique_ptr<const rt::Device> device, SimRigConfig config) : SimRig(*device, std::move(config)) {
  owned_device_ = std::move(device);
}

void SimRig::start(std::int64_t t_ns) {
  started_ = true;
  origin_pending_ = config_.clock_from_first_read;
  t_start_ns_ = t_ns;
  steps_ = 0;
  q_ = config_.q0;
  qd_ = config_.qd0;
  for (int i = 0; i < rt::kJoints; ++i) stuck_[i] = qd_[i] == 0.0;
  tau_motor_applied_.setZero();
  torque_off_ = true;
  saturated_ = false;
  hand_force_N_.setZero();
  saturations_.fill(0);
  non_finite_commands_ = 0;
  ledger_ = EnergyLedger{};
  ledger_.initial_kinetic_J = 0.5 * qd_.dot(mass_matrix(q_) * qd_);
  // The drive starts with a settled filter: its first difference is taken against the position at start.
  q_reported_ = (q_.array() / encoder_step_rad_.array()).floor().matrix().cwiseProduct(encoder_step_rad_);
  q_reported_prev_ = q_reported_;
  qd_estimate_.setZero();
  update_drive(0.0);
}

void SimRig::stop() noexcept {
  started_ = false;
  tau_motor_applied_.setZero();
  torque_off_ = true;
}

void SimRig::clear_faults() {
  nan_encoder_from_s_ = frozen_encoder_from_s_ = drive_fault_from_s_ = std::numeric_limits<double>::infinity();
  if (!qd_estimate_.allFinite()) qd_estimate_.setZero();
  if (!q_reported_.allFinite()) {
    q_reported_ = (q_.array() / encoder_step_rad_.array()).floor().matrix().cwiseProduct(encoder_step_rad_);
  }
  q_reported_prev_ = q_reported_;
}

bool SimRig::write(std::int64_t /*t_ns*/, const rt::RigCommand& cmd) noexcept {
  if (!started_) return false;
  saturated_ = false;
  torque_off_ = !cmd.enable;
  if (torque_off_) {
    tau_motor_applied_.setZero();
    return true;
  }
  for (int i = 0; i < rt::kJoints; ++i) {
    double tau = cmd.motor_torque[i];
    const double limit = config_.motor_torque_limit_Nm[i];
    if (!std::isfinite(tau)) {
      tau = 0.0;
      ++non_finite_commands_;
    } else if (std::abs(tau) > limit) {
      tau = std::copysign(limit, tau);
      ++saturations_[i];
      saturated_ = true;
    }
    tau_motor_applied_[i] = tau;
  }
  return true;
}

bool SimRig::read(std::int64_t t_ns, rt::RigState* state) noexcept {
  if (!started_) {
    state->t_ns = t_ns;
    state->ok = false;
    state->enable = false;
    return false;
  }
  if (origin_pending_) {
    origin_pending_ = false;
    t_start_ns_ = t_ns;
  }
  while (t_start_ns_ + (steps_ + 1) * dt_ns_ <= t_ns) substep();
  const double t = time_s();
  state->t_ns = t_start_ns_ + steps_ * dt_ns_;
  state->q = q_reported_;
  state->qd = qd_estimate_;
  state->enable = enable_held_at(t);
  const bool drive_fault = t >= drive_fault_from_s_;
  state->ok = !drive_fault;
  std::uint32_t status = 0;
  if (saturated_) status |= kSimStatusSaturated;
  if (torque_off_) status |= kSimStatusTorqueOff;
  if (t >= nan_encoder_from_s_) status |= kSimStatusEncoderNan;
  if (t >= frozen_encoder_from_s_) status |= kSimStatusEncoderFrozen;
  if (drive_fault) status |= kSimStatusDriveFault;
  state->status = status;
  return state->ok;
}

// One physics substep of length dt, semi-implicit Euler: the new velocity comes from the forces at the current
// position, with viscous damping, the hand's damper and Coulomb friction taken implicitly (at the new velocity), so
// friction can hold exactly and stiff damping cannot go unstable; then the position moves with the new velocity.
//   (M/dt + B + b_h J^T J) v1 = (M/dt) v0 + tau_motor + J^T (k (x_h - x) + b_h xd_h + m g) - m J^T (Jdot v0) - f
// with f_i the friction torque: |f_i| <= breakaway while stuck (v1_i = 0), f_i = coulomb * sign(v1_i) while slipping.
void SimRig::substep() noexcept {
  const double dt = dt_s_;
  const double t = time_s();
  Vec3 x;
  Mat3 J;
  device_.forward(q_, &x, &J);
  const double m = config_.handle_mass_kg;
  Mat3 M = J.transpose() * J * m;
  M.diagonal() += config_.joint_inertia_kg_m2;

  const bool drive_fault = t >= drive_fault_from_s_;
  const Vec3 tau_motor = drive_fault ? Vec3::Zero() : device_.joint_torque(tau_motor_applied_);

  Vec3 x_h, xd_h;
  hand_target(t, &x_h, &xd_h);
  const bool hand = !config_.hand_waypoints.empty();
  const double k_h = hand ? config_.hand_stiffness_N_m : 0.0;
  const double b_h = hand ? config_.hand_damping_Ns_m : 0.0;
  const Vec3 f_hand_explicit = k_h * (x_h - x) + b_h * xd_h;
  const Vec3 f_gravity = m * config_.gravity_m_s2;
  const Vec3 tau_bias = m * (J.transpose() * device_.velocity_product(q_, qd_));

  Mat3 A = M / dt + b_h * (J.transpose() * J);
  A.diagonal() += config_.viscous_damping_Nms;
  const Vec3 rhs = M * qd_ / dt + tau_motor + J.transpose() * (f_hand_explicit + f_gravity) - tau_bias;

  Vec3 v = A.llt().solve(rhs);  // the frictionless answer, and the friction solver's start
  if (any_friction_) {
    // Projected Gauss-Seidel on the 3x3 system; a fixed iteration cap keeps the cost bounded and deterministic.
    for (int it = 0; it < 50; ++it) {
      double change = 0.0;
      for (int i = 0; i < rt::kJoints; ++i) {
        const double r = rhs[i] - A.row(i).dot(v) + A(i, i) * v[i];  // what joint i sees with the others fixed
        const double hold = stuck_[i] ? config_.breakaway_friction_Nm[i] : config_.coulomb_friction_Nm[i];
        double vi = 0.0;
        if (std::abs(r) > hold) vi = (r - std::copysign(config_.coulomb_friction_Nm[i], r)) / A(i, i);
        change = std::max(change, std::abs(vi - v[i]));
        v[i] = vi;
      }
      if (change <= 1e-15 * (1.0 + v.cwiseAbs().maxCoeff())) break;
    }
    for (int i = 0; i < rt::kJoints; ++i) {
      stuck_[i] = v[i] == 0.0 && config_.breakaway_friction_Nm[i] > 0.0;
    }
  }

  // Energy ledger: each force's power on the midpoint velocity, which makes the books exact for constant M.
  const Vec3 v_mid = 0.5 * (qd_ + v);
  const Vec3 xd_mid = J * v_mid;
  const Vec3 tau_friction = rhs - A * v;  // exactly what the solve left for friction (zero without it)
  hand_force_N_ = f_hand_explicit - b_h * (J * v);
  ledger_.motor_work_J += tau_motor.dot(v_mid) * dt;
  ledger_.hand_work_J += hand_force_N_.dot(xd_mid) * dt;
  ledger_.gravity_work_J += f_gravity.dot(xd_mid) * dt;
  ledger_.damping_dissipated_J += config_.viscous_damping_Nms.cwiseProduct(v).dot(v_mid) * dt;
  ledger_.friction_dissipated_J += tau_friction.dot(v_mid) * dt;

  qd_ = v;
  q_ += dt * v;
  ++steps_;
  update_drive(time_s());
}

// The drive samples the encoder once per substep and estimates velocity like a servo drive does: a first-order
// low-pass on the finite difference of the quantized position.
void SimRig::update_drive(double t_s) noexcept {
  if (t_s >= nan_encoder_from_s_) {
    q_reported_.setConstant(std::numeric_limits<double>::quiet_NaN());
    qd_estimate_.setConstant(std::numeric_limits<double>::quiet_NaN());
    return;
  }
  if (t_s < frozen_encoder_from_s_) {
    q_reported_ = (q_.array() / encoder_step_rad_.array()).floor().matrix().cwiseProduct(encoder_step_rad_);
  }
  if (t_s > 0.0) {
    const Vec3 raw = (q_reported_ - q_reported_prev_) / dt_s_;
    qd_estimate_ += filter_alpha_ * (raw - qd_estimate_);
  }
  q_reported_prev_ = q_reported_;
}

void SimRig::hand_target(double t_s, Vec3* x_m, Vec3* xd_m_s) const noexcept {
  const std::vector<HandWaypoint>& w = config_.hand_waypoints;
  xd_m_s->setZero();
  if (w.empty()) {
    x_m->setZero();
    return;
  }
  if (!(t_s > w.front().t_s)) {
    *x_m = w.front().x_device_m;
    return;
  }
  if (t_s >= w.back().t_s) {
    *x_m = w.back().x_device_m;
    return;
  }
  // First waypoint strictly after t_s; the segment is [k - 1, k].
  const auto it = std::upper_bound(w.begin(), w.end(), t_s, [](double t, const HandWaypoint& p) { return t < p.t_s; });
  const HandWaypoint& a = *(it - 1);
  const HandWaypoint& b = *it;
  const double T = b.t_s - a.t_s;
  const double u = (t_s - a.t_s) / T;
  const Vec3 d = b.x_device_m - a.x_device_m;
  *x_m = a.x_device_m + min_jerk(u) * d;
  *xd_m_s = (min_jerk_d(u) / T) * d;
}

bool SimRig::enable_held_at(double t_s) const noexcept {
  for (const TimeInterval& iv : config_.enable_held) {
    if (t_s >= iv.begin_s && t_s < iv.end_s) return true;
  }
  return false;
}

Vec3 SimRig::handle_position_m() const noexcept {
  Vec3 x;
  device_.forward(q_, &x, nullptr);
  return x;
}

Vec3 SimRig::handle_velocity_m_s() const noexcept {
  Mat3 J;
  device_.forward(q_, nullptr, &J);
  return J * qd_;
}

Mat3 SimRig::mass_matrix(const Vec3& q) const noexcept {
  Mat3 J;
  device_.forward(q, nullptr, &J);
  Mat3 M = J.transpose() * J * config_.handle_mass_kg;
  M.diagonal() += config_.joint_inertia_kg_m2;
  return M;
}

EnergyLedger SimRig::energy() const noexcept {
  EnergyLedger e = ledger_;
  e.kinetic_J = 0.5 * qd_.dot(mass_matrix(q_) * qd_);
  return e;
}

SimRigConfig default_sim_config(rt::DeviceKind kind) {
  SimRigConfig c;  // the member defaults are the Phantom's
  if (kind == rt::DeviceKind::kGantry) {
    // 5 mm direct-drive capstans: rotor 1.25e-6 kg m^2 + a 0.15 kg carriage share (0.15 r^2) per axis; with the
    // handle, 0.25 kg apparent at the handle.
    c.joint_inertia_kg_m2 = Vec3::Constant(5e-6);
    c.handle_mass_kg = 0.05;
    c.viscous_damping_Nms = Vec3::Constant(1e-5);       // 0.4 N s/m at the handle
    c.coulomb_friction_Nm = Vec3::Constant(1e-3);       // 0.2 N
    c.breakaway_friction_Nm = Vec3::Constant(1.5e-3);   // 0.3 N
    c.encoder_counts_per_rev = Vec3::Constant(4096.0);  // 7.7 um at the handle
    c.motor_torque_limit_Nm = Vec3::Constant(0.1);      // 20 N at the handle
  }
  return c;
}

}  // namespace tensorhap::drivers
