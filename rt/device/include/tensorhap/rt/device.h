// Device kinematics and transmission: joint space (what the rig reports, rig.h) <-> the handle in the device frame,
// and joint torques <-> motor torques. A Device is const once made; every method but make_device() is RT-safe.
#pragma once

#include <memory>

#include "tensorhap/rt/rig.h"

namespace tensorhap::rt {

enum class DeviceKind { kGantry, kPhantom };

/// Motor <-> joint: tau_joint_i = direction_i * gear_ratio_i * tau_motor_i (gear_ratio = motor turns per joint turn,
/// > 0; direction = +1 or -1, the sign between a positive motor torque and a positive joint torque).
struct Transmission {
  Vec3 gear_ratio = Vec3::Ones();
  Vec3 direction = Vec3::Ones();
};

/// Per-joint limits (rad), q_min < q_max. Checked by within_joint_limits() and inverse().
struct JointLimits {
  Vec3 q_min = Vec3::Constant(-1.0);
  Vec3 q_max = Vec3::Constant(1.0);
};

/// 3-axis capstan gantry: joint i is the capstan drum angle (rad), x_i = offset_i + radius_i * q_i.
struct GantryParams {
  Vec3 radius_m = Vec3::Constant(0.005);  ///< capstan radius per axis, nonzero; a negative sign flips the axis
  Vec3 offset_m = Vec3::Zero();           ///< handle position at q = 0
};

/// Phantom-Premium-like 3-DoF linkage (Cavusoglu, Feygin & Tendick, Presence 2002). Device frame: origin at the
/// handle's home position (q = 0), y up, z toward the user; the base yaw axis is the line x = 0, z = -l1.
struct PhantomParams {
  double l1_m = 0.209;           ///< upper arm (driven by q2)
  double l2_m = 0.209;           ///< forearm (driven by q3 through the parallel linkage)
  Vec3 offset_m = Vec3::Zero();  ///< added to the paper's x (handle position at q = 0)
  /// Mechanical stop of the parallelogram, on q3 - q2 (rad). The arm is singular at q3 - q2 = +-pi/2 (stretched or
  /// folded), so the range must lie strictly inside (-pi/2, pi/2).
  double elbow_min_rad = -1.2;
  double elbow_max_rad = 1.2;
};

/// Everything make_device() needs. Field names are the config keys (device.kind, device.phantom.l1_m, ...); the
/// defaults are a Phantom Premium 1.5-like device (see default_phantom_config()).
struct DeviceConfig {
  DeviceKind kind = DeviceKind::kPhantom;
  GantryParams gantry;
  PhantomParams phantom;
  Transmission transmission;
  JointLimits limits;
  /// The stiffest the device renders stably at the handle (N/m, CHAI3D's "maximum linear stiffness"): the virtual
  /// coupling between the handle and the tool in the scene (rt::ToolSpec::coupling_N_per_m). Kind defaults:
  /// default_phantom_config(), default_gantry_config().
  double max_stiffness_N_per_m = 2000.0;
};

/// The hard ceiling of DeviceConfig::max_stiffness_N_per_m per device kind (N/m): a Phantom Premium 1.5's rated
/// 3.5 N/mm; the gantry's is its capstans' (docs/config.md).
double max_stiffness_ceiling(DeviceKind kind) noexcept;

/// Kinematics + transmission of one device. The model is const; all methods below are noexcept, allocation-free
/// and lock-free (RT-safe). NaN in gives NaN (or false) out, never a crash.
class Device {
 public:
  virtual ~Device() = default;
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  /// Handle position x (m, device frame) at joint positions q; J = dx/dq (may be nullptr).
  virtual void forward(const Vec3& q, Vec3* x_device_m, Mat3* J) const noexcept = 0;
  /// Closed-form inverse. Returns false when x is outside the geometric workspace, at (or within ~1e-9 of) a
  /// singularity, or when the solution violates the joint limits; *q is written whenever a geometric solution
  /// exists (so a caller can see how far outside the limits it is), and left alone otherwise.
  virtual bool inverse(const Vec3& x_device_m, Vec3* q) const noexcept = 0;
  /// The velocity-product acceleration Jdot(q, qd) * qd (m/s^2): handle acceleration when qdd = 0. Used for the
  /// Coriolis/centripetal term of a point mass at the handle (M = J^T m J) and for feed-forward.
  virtual Vec3 velocity_product(const Vec3& q, const Vec3& qd) const noexcept = 0;
  virtual const char* name() const noexcept = 0;
  virtual DeviceKind kind() const noexcept = 0;

  /// Joint torques (N m) -> motor torques (N m) and back; exact inverses of each other.
  Vec3 motor_torque(const Vec3& tau_joint) const noexcept;
  Vec3 joint_torque(const Vec3& tau_motor) const noexcept;
  /// Joint angle <-> motor shaft angle (rad), same transmission (for encoders mounted on the motor).
  Vec3 motor_position(const Vec3& q) const noexcept;
  Vec3 joint_position(const Vec3& q_motor) const noexcept;

  /// q within [q_min, q_max] per joint (inclusive) and within any device-specific coupled limit. False for NaN.
  virtual bool within_joint_limits(const Vec3& q) const noexcept;
  const JointLimits& limits() const noexcept { return limits_; }
  const Transmission& transmission() const noexcept { return transmission_; }

 protected:
  Device(const Transmission& transmission, const JointLimits& limits);

 private:
  Transmission transmission_;
  JointLimits limits_;
};

class GantryDevice final : public Device {
 public:
  /// Throws std::invalid_argument (one line, naming the parameter) on invalid parameters.
  GantryDevice(const GantryParams& params, const Transmission& transmission, const JointLimits& limits);
  void forward(const Vec3& q, Vec3* x_device_m, Mat3* J) const noexcept override;
  bool inverse(const Vec3& x_device_m, Vec3* q) const noexcept override;
  Vec3 velocity_product(const Vec3& q, const Vec3& qd) const noexcept override;
  const char* name() const noexcept override { return "gantry"; }
  DeviceKind kind() const noexcept override { return DeviceKind::kGantry; }
  const GantryParams& params() const noexcept { return params_; }

 private:
  GantryParams params_;
};

class PhantomDevice final : public Device {
 public:
  /// Throws std::invalid_argument (one line, naming the parameter) on invalid parameters.
  PhantomDevice(const PhantomParams& params, const Transmission& transmission, const JointLimits& limits);
  void forward(const Vec3& q, Vec3* x_device_m, Mat3* J) const noexcept override;
  /// Elbow branch of the real device (q3 - q2 in (-pi/2, pi/2)) and base yaw q1 = atan2(x, z + l1) in (-pi, pi].
  /// Singular (false) on the yaw axis and with the arm fully stretched or folded.
  bool inverse(const Vec3& x_device_m, Vec3* q) const noexcept override;
  Vec3 velocity_product(const Vec3& q, const Vec3& qd) const noexcept override;
  const char* name() const noexcept override { return "phantom"; }
  DeviceKind kind() const noexcept override { return DeviceKind::kPhantom; }
  /// Adds the elbow (q3 - q2) stop to the per-joint limits.
  bool within_joint_limits(const Vec3& q) const noexcept override;
  const PhantomParams& params() const noexcept { return params_; }

 private:
  PhantomParams params_;
};

/// Validates `config` and builds the device. Not RT: allocates; throws std::invalid_argument with a one-line message
/// naming the bad parameter, e.g. "device.phantom.l1_m must be > 0, got -0.2".
std::unique_ptr<Device> make_device(const DeviceConfig& config);

/// Phantom Premium 1.5-like defaults: l1 = l2 = 0.209 m, capstan ratios 13.3 / 11.2 / 11.2, joint limits that keep
/// the arm away from its singularities. The workspace box they give is default_workspace_box().
DeviceConfig default_phantom_config();
/// A 3-axis capstan gantry: 5 mm capstans, direct drive, +-0.1 m per axis.
DeviceConfig default_gantry_config();

/// An axis-aligned box (device frame, m).
struct WorkspaceBox {
  Vec3 min_m = Vec3::Zero();
  Vec3 max_m = Vec3::Zero();
};
/// A box every point of which the default device of that kind reaches within its joint limits (tested on a grid).
WorkspaceBox default_workspace_box(DeviceKind kind);

}  // namespace tensorhap::rt
