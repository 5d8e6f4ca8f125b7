// The simulated rig: device dynamics in joint space, a drive (encoder quantization, velocity estimate, torque
// saturation), a scripted hand holding the handle, a dead-man schedule and injectable faults. Time is an input:
// read(t_ns) advances the physics to t_ns in fixed substeps, so a run is a pure function of its inputs.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "tensorhap/rt/device.h"
#include "tensorhap/rt/rig.h"

namespace tensorhap::drivers {

/// A point the hand's target passes through, at t_s seconds after start() (device frame, m).
struct HandWaypoint {
  double t_s = 0.0;
  rt::Vec3 x_device_m = rt::Vec3::Zero();
};

/// [begin_s, end_s), seconds after start(); end_s may be +infinity.
struct TimeInterval {
  double begin_s = 0.0;
  double end_s = std::numeric_limits<double>::infinity();
};

struct SimRigConfig {
  // ---- Mechanics, joint side (joints are rad for both devices) ----
  /// Reflected rotor + link inertia about each joint (kg m^2), > 0. The handle mass adds J^T m J on top.
  rt::Vec3 joint_inertia_kg_m2 = rt::Vec3(2.2e-3, 1.3e-3, 0.9e-3);
  double handle_mass_kg = 0.015;                                ///< point mass at the handle, >= 0
  rt::Vec3 viscous_damping_Nms = rt::Vec3::Constant(2e-3);      ///< N m s / rad, >= 0
  rt::Vec3 coulomb_friction_Nm = rt::Vec3::Constant(8e-3);      ///< kinetic (sliding) level, >= 0
  rt::Vec3 breakaway_friction_Nm = rt::Vec3::Constant(1.2e-2);  ///< static level, >= coulomb_friction_Nm
  rt::Vec3 gravity_m_s2 = rt::Vec3::Zero();  ///< device frame, on the handle mass only; zero: gravity-compensated
  rt::Vec3 q0 = rt::Vec3::Zero();            ///< joint positions at start()
  rt::Vec3 qd0 = rt::Vec3::Zero();           ///< joint velocities at start()

  // ---- Drive ----
  /// Encoder counts per joint revolution (after the gear), > 0; the reported q is floor(q / step) * step.
  rt::Vec3 encoder_counts_per_rev = rt::Vec3(4000 * 13.3, 4000 * 11.2, 4000 * 11.2);
  /// Cut-off of the first-order filter on the finite difference of the reported q, run at the physics rate (Hz).
  /// Quantization noise on the estimate is about encoder step * 2 pi * this (Phantom: ~0.09 rad/s, 18 mm/s).
  double velocity_filter_hz = 100.0;
  rt::Vec3 motor_torque_limit_Nm = rt::Vec3::Constant(0.16);  ///< per motor, > 0; commands are clamped
  double physics_rate_hz = 10000.0;  ///< substep rate; 1e9 / rate is rounded to whole ns; 1 kHz .. 1 MHz

  // ---- The hand: a spring-damper pulling the handle toward a scripted target ----
  double hand_stiffness_N_m = 300.0;  ///< >= 0
  double hand_damping_Ns_m = 3.0;     ///< >= 0, on the velocity relative to the target's
  /// Minimum-jerk segments between consecutive waypoints (C2, stops at each, never overshoots); the first is held
  /// before its time and the last after. Times strictly increasing. Empty: nobody holds the handle (no hand force).
  std::vector<HandWaypoint> hand_waypoints;
  /// The dead-man / enable input is held inside these intervals. Default: throughout. Empty: never.
  std::vector<TimeInterval> enable_held = {TimeInterval{}};

  /// Where the rig's clock (the hand script, the dead-man, the fault times) starts: at start()'s t_ns (false), or at
  /// the first read() after start() (true). tensorhapd sets true: the loop's first tick comes after its real-time
  /// set-up (memory locking can take hundreds of ms), which must not eat into the script.
  bool clock_from_first_read = false;
};

/// Where the energy went since start() (J). Balance: kinetic - initial_kinetic
///   = motor + hand + gravity - damping - friction, up to integration error (residual()).
struct EnergyLedger {
  double kinetic_J = 0.0;
  double initial_kinetic_J = 0.0;
  double motor_work_J = 0.0;
  double hand_work_J = 0.0;
  double gravity_work_J = 0.0;
  double damping_dissipated_J = 0.0;
  double friction_dissipated_J = 0.0;
  double residual_J() const {
    return kinetic_J - initial_kinetic_J -
           (motor_work_J + hand_work_J + gravity_work_J - damping_dissipated_J - friction_dissipated_J);
  }
};

/// RigState::status bits of the sim.
inline constexpr std::uint32_t kSimStatusSaturated = 1u << 0;  ///< a motor was clamped in the last write()
inline constexpr std::uint32_t kSimStatusTorqueOff = 1u << 1;  ///< the last command had enable = false
inline constexpr std::uint32_t kSimStatusEncoderNan = 1u << 2;
inline constexpr std::uint32_t kSimStatusEncoderFrozen = 1u << 3;
inline constexpr std::uint32_t kSimStatusDriveFault = 1u << 4;  ///< drives off, samples not ok

class SimRig final : public rt::Rig {
 public:
  /// `device` must outlive the rig. Throws std::invalid_argument (one line, naming the "sim.*" parameter).
  SimRig(const rt::Device& device, SimRigConfig config);
  /// Owns the device.
  SimRig(std::unique_ptr<const rt::Device> device, SimRigConfig config);

  /// Resets the state to q0/qd0, the clock to t_ns (or to the first read(): clock_from_first_read), the ledger and
  /// counters; keeps injected faults.
  void start(std::int64_t t_ns) override;
  /// RT-safe. Advances the physics in fixed substeps up to the last substep boundary <= t_ns (zero-order hold on
  /// the last written torques; time going backwards advances nothing), then fills `state`: t_ns of that boundary,
  /// quantized q, filtered qd, enable, ok, status. Cost is proportional to the time advanced. False before start().
  bool read(std::int64_t t_ns, rt::RigState* state) noexcept override;
  /// RT-safe. Stores the command: zero torque when !cmd.enable or under a drive fault, a non-finite motor torque
  /// becomes zero (counted), others are clamped to motor_torque_limit_Nm (counted). False before start().
  bool write(std::int64_t t_ns, const rt::RigCommand& cmd) noexcept override;
  void stop() noexcept override;
  const char* name() const noexcept override { return "sim"; }

  // ---- Fault injection: not RT, call between ticks from the thread that calls read/write; t in s after start.
  void inject_nan_encoder(double from_s) { nan_encoder_from_s_ = from_s; }
  void inject_frozen_encoder(double from_s) { frozen_encoder_from_s_ = from_s; }
  void inject_drive_fault(double from_s) { drive_fault_from_s_ = from_s; }
  void clear_faults();

  // ---- Ground truth for tests and telemetry (not RT unless marked).
  double time_s() const noexcept { return static_cast<double>(steps_) * dt_s_; }
  const rt::Vec3& q() const noexcept { return q_; }
  const rt::Vec3& qd() const noexcept { return qd_; }
  rt::Vec3 handle_position_m() const noexcept;
  rt::Vec3 handle_velocity_m_s() const noexcept;
  /// The force the hand applied on the handle over the last substep (device frame, N).
  const rt::Vec3& hand_force_N() const noexcept { return hand_force_N_; }
  /// The hand's target position and velocity at t_s (seconds after start).
  void hand_target(double t_s, rt::Vec3* x_m, rt::Vec3* xd_m_s) const noexcept;
  bool enable_held_at(double t_s) const noexcept;
  /// Motor torques in effect (after torque-off, saturation and fault handling), N m.
  const rt::Vec3& applied_motor_torque_Nm() const noexcept { return tau_motor_applied_; }
  /// Joint-space mass matrix diag(joint_inertia) + J^T m J at q.
  rt::Mat3 mass_matrix(const rt::Vec3& q) const noexcept;
  EnergyLedger energy() const noexcept;
  const std::array<std::uint64_t, rt::kJoints>& saturation_count() const noexcept { return saturations_; }
  std::uint64_t non_finite_command_count() const noexcept { return non_finite_commands_; }
  const rt::Vec3& encoder_step_rad() const noexcept { return encoder_step_rad_; }
  double substep_s() const noexcept { return dt_s_; }
  const SimRigConfig& config() const noexcept { return config_; }
  const rt::Device& device() const noexcept { return device_; }

 private:
  void substep() noexcept;
  void update_drive(double t_s) noexcept;

  std::unique_ptr<const rt::Device> owned_device_;
  const rt::Device& device_;
  SimRigConfig config_;
  std::int64_t dt_ns_ = 0;
  double dt_s_ = 0.0;
  rt::Vec3 encoder_step_rad_ = rt::Vec3::Zero();
  double filter_alpha_ = 1.0;
  bool any_friction_ = false;

  // State (reset by start()).
  bool started_ = false;
  bool origin_pending_ = false;  ///< clock_from_first_read and no read() since start()
  std::int64_t t_start_ns_ = 0;
  std::int64_t steps_ = 0;
  rt::Vec3 q_ = rt::Vec3::Zero();
  rt::Vec3 qd_ = rt::Vec3::Zero();
  std::array<bool, rt::kJoints> stuck_{};
  rt::Vec3 tau_motor_applied_ = rt::Vec3::Zero();
  bool torque_off_ = true;
  bool saturated_ = false;
  rt::Vec3 hand_force_N_ = rt::Vec3::Zero();
  rt::Vec3 q_reported_ = rt::Vec3::Zero();
  rt::Vec3 q_reported_prev_ = rt::Vec3::Zero();
  rt::Vec3 qd_estimate_ = rt::Vec3::Zero();
  EnergyLedger ledger_;
  std::array<std::uint64_t, rt::kJoints> saturations_{};
  std::uint64_t non_finite_commands_ = 0;

  double nan_encoder_from_s_ = std::numeric_limits<double>::infinity();
  double frozen_encoder_from_s_ = std::numeric_limits<double>::infinity();
  double drive_fault_from_s_ = std::numeric_limits<double>::infinity();
};

/// Sim defaults that go with rt::default_phantom_config() / rt::default_gantry_config() (no hand waypoints).
SimRigConfig default_sim_config(rt::DeviceKind kind);

}  // namespace tensorhap::drivers
