#include "tensorhap/rt/device.h"
#include "tensorhap/rt/validate.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>

namespace tensorhap::rt {
namespace {

// Validation (construction time only; allocates and throws).
using validation::fail;
using validation::indexed;

void require_finite(const char* name, const Vec3& v) {
  for (int i = 0; i < kJoints; ++i) {
    if (!std::isfinite(v[i])) fail(indexed(name, i), "finite", v[i]);
  }
}

void require_positive(const std::string& name, double v) {
  if (!std::isfinite(v)) fail(name, "finite", v);
  if (!(v > 0.0)) fail(name, "> 0", v);
}

void validate(const Transmission& t) {
  for (int i = 0; i < kJoints; ++i) {
    require_positive(indexed("device.transmission.gear_ratio", i), t.gear_ratio[i]);
    if (t.direction[i] != 1.0 && t.direction[i] != -1.0) {
      fail(indexed("device.transmission.direction", i), "+1 or -1", t.direction[i]);
    }
  }
}

void validate(const JointLimits& l) {
  require_finite("device.limits.q_min", l.q_min);
  require_finite("device.limits.q_max", l.q_max);
  for (int i = 0; i < kJoints; ++i) {
    if (!(l.q_max[i] > l.q_min[i])) {
      std::ostringstream what;
      what << "> device.limits.q_min[" << i << "] (" << l.q_min[i] << ")";
      fail(indexed("device.limits.q_max", i), what.str().c_str(), l.q_max[i]);
    }
  }
}

void validate(const GantryParams& p) {
  require_finite("device.gantry.radius_m", p.radius_m);
  require_finite("device.gantry.offset_m", p.offset_m);
  for (int i = 0; i < kJoints; ++i) {
    if (p.radius_m[i] == 0.0) fail(indexed("device.gantry.radius_m", i), "nonzero", p.radius_m[i]);
  }
}

void validate(const PhantomParams& p) {
  require_positive("device.phantom.l1_m", p.l1_m);
  require_positive("device.phantom.l2_m", p.l2_m);
  require_finite("device.phantom.offset_m", p.offset_m);
  constexpr double kHalfPi = std::numbers::pi / 2;
  if (!(p.elbow_min_rad > -kHalfPi)) fail("device.phantom.elbow_min_rad", "> -pi/2", p.elbow_min_rad);
  if (!(p.elbow_max_rad < kHalfPi)) fail("device.phantom.elbow_max_rad", "< pi/2", p.elbow_max_rad);
  if (!(p.elbow_max_rad > p.elbow_min_rad)) {
    fail("device.phantom.elbow_max_rad", "> device.phantom.elbow_min_rad", p.elbow_max_rad);
  }
}

bool within(double v, double lo, double hi) noexcept { return v >= lo && v <= hi; }

}  // namespace

// ---- Device ----

Device::Device(const Transmission& transmission, const JointLimits& limits)
    : transmission_(transmission), limits_(limits) {
  validate(transmission_);
  validate(limits_);
}

Vec3 Device::motor_torque(const Vec3& tau_joint) const noexcept {
  return (tau_joint.array() * transmission_.direction.array() / transmission_.gear_ratio.array()).matrix();
}

Vec3 Device::joint_torque(const Vec3& tau_motor) const noexcept {
  return (tau_motor.array() * transmission_.direction.array() * transmission_.gear_ratio.array()).matrix();
}

// Angles go the other way round from torques: the motor turns gear_ratio times as far as the joint.
Vec3 Device::motor_position(const Vec3& q) const noexcept {
  return (q.array() * transmission_.direction.array() * transmission_.gear_ratio.array()).matrix();
}

Vec3 Device::joint_position(const Vec3& q_motor) const noexcept {
  return (q_motor.array() * transmission_.direction.array() / transmission_.gear_ratio.array()).matrix();
}

bool Device::within_joint_limits(const Vec3& q) const noexcept {
  for (int i = 0; i < kJoints; ++i) {
    if (!within(q[i], limits_.q_min[i], limits_.q_max[i])) return false;
  }
  return true;
}

// ---- GantryDevice ----

GantryDevice::GantryDevice(const GantryParams& params, const Transmission& transmission, const JointLimits& limits)
    : Device(transmission, limits), params_(params) {
  validate(params_);
}

void GantryDevice::forward(const Vec3& q, Vec3* x_device_m, Mat3* J) const noexcept {
  if (x_device_m != nullptr) *x_device_m = params_.offset_m + params_.radius_m.cwiseProduct(q);
  if (J != nullptr) *J = params_.radius_m.asDiagonal();
}

bool GantryDevice::inverse(const Vec3& x_device_m, Vec3* q) const noexcept {
  if (!x_device_m.allFinite()) return false;
  *q = (x_device_m - params_.offset_m).cwiseQuotient(params_.radius_m);
  return within_joint_limits(*q);
}

Vec3 GantryDevice::velocity_product(const Vec3& /*q*/, const Vec3& /*qd*/) const noexcept { return Vec3::Zero(); }

// ---- PhantomDevice ----
// Cavusoglu, Feygin & Tendick (2002), with R = l1 cos q2 + l2 sin q3 the handle's distance from the yaw axis:
//   x = sin q1 R,  y = l2 - l2 cos q3 + l1 sin q2,  z = -l1 + cos q1 R.

PhantomDevice::PhantomDevice(const PhantomParams& params, const Transmission& transmission, const JointLimits& limits)
    : Device(transmission, limits), params_(params) {
  validate(params_);
}

void PhantomDevice::forward(const Vec3& q, Vec3* x_device_m, Mat3* J) const noexcept {
  const double l1 = params_.l1_m, l2 = params_.l2_m;
  const double s1 = std::sin(q[0]), c1 = std::cos(q[0]);
  const double s2 = std::sin(q[1]), c2 = std::cos(q[1]);
  const double s3 = std::sin(q[2]), c3 = std::cos(q[2]);
  const double R = l1 * c2 + l2 * s3;
  if (x_device_m != nullptr) {
    *x_device_m = params_.offset_m + Vec3(s1 * R, l2 - l2 * c3 + l1 * s2, -l1 + c1 * R);
  }
  if (J != nullptr) {
    // dR/dq2 = -l1 s2, dR/dq3 = l2 c3.
    *J << c1 * R, -s1 * l1 * s2, s1 * l2 * c3,  //
        0.0, l1 * c2, l2 * s3,                  //
        -s1 * R, -c1 * l1 * s2, c1 * l2 * c3;
  }
}

bool PhantomDevice::inverse(const Vec3& x_device_m, Vec3* q) const noexcept {
  const double l1 = params_.l1_m, l2 = params_.l2_m;
  const Vec3 p = x_device_m - params_.offset_m;
  if (!p.allFinite()) return false;
  const double tol = 1e-9 * (l1 + l2);
  const double zb = p.z() + l1;  // z from the yaw axis
  const double R = std::hypot(p.x(), zb);
  const double Y = p.y() - l2;  // height above the forearm's hanging position
  const double r = std::hypot(R, Y);
  if (R <= tol) return false;                                            // on the yaw axis: q1 undefined
  if (r >= l1 + l2 - tol || r <= std::abs(l1 - l2) + tol) return false;  // out of reach, or stretched/folded
  const double q1 = std::atan2(p.x(), zb);
  const double beta = std::atan2(Y, R);
  const double gamma = std::acos(std::clamp((l1 * l1 + r * r - l2 * l2) / (2 * l1 * r), -1.0, 1.0));
  const double alpha = std::acos(std::clamp((l1 * l1 + l2 * l2 - r * r) / (2 * l1 * l2), -1.0, 1.0));
  const double q2 = gamma + beta;
  *q = Vec3(q1, q2, q2 + alpha - std::numbers::pi / 2);
  return within_joint_limits(*q);
}

Vec3 PhantomDevice::velocity_product(const Vec3& q, const Vec3& qd) const noexcept {
  // Second derivative of forward() along qd with qdd = 0.
  const double l1 = params_.l1_m, l2 = params_.l2_m;
  const double s1 = std::sin(q[0]), c1 = std::cos(q[0]);
  const double s2 = std::sin(q[1]), c2 = std::cos(q[1]);
  const double s3 = std::sin(q[2]), c3 = std::cos(q[2]);
  const double R = l1 * c2 + l2 * s3;
  const double Rd = -l1 * s2 * qd[1] + l2 * c3 * qd[2];
  const double Rdd = -l1 * c2 * qd[1] * qd[1] - l2 * s3 * qd[2] * qd[2];
  const double w2 = qd[0] * qd[0];
  return Vec3(-s1 * R * w2 + 2 * c1 * qd[0] * Rd + s1 * Rdd,  //
              -l1 * s2 * qd[1] * qd[1] + l2 * c3 * qd[2] * qd[2], -c1 * R * w2 - 2 * s1 * qd[0] * Rd + c1 * Rdd);
}

bool PhantomDevice::within_joint_limits(const Vec3& q) const noexcept {
  return Device::within_joint_limits(q) && within(q[2] - q[1], params_.elbow_min_rad, params_.elbow_max_rad);
}

// ---- Factory and defaults ----

std::unique_ptr<Device> make_device(const DeviceConfig& config) {
  switch (config.kind) {
    case DeviceKind::kGantry:
      return std::make_unique<GantryDevice>(config.gantry, config.transmission, config.limits);
    case DeviceKind::kPhantom:
      return std::make_unique<PhantomDevice>(config.phantom, config.transmission, config.limits);
  }
  fail("device.kind", "gantry or phantom", static_cast<double>(config.kind));
}

DeviceConfig default_phantom_config() {
  DeviceConfig c;
  c.kind = DeviceKind::kPhantom;
  c.transmission.gear_ratio = Vec3(13.3, 11.2, 11.2);
  c.transmission.direction = Vec3::Ones();
  c.limits.q_min = Vec3(-1.0, -0.35, -0.8);
  c.limits.q_max = Vec3(1.0, 1.2, 1.1);
  // Below the Premium 1.5's rated 3.5 N/mm, and two thirds of what the simulated arm's joint friction keeps
  // passive at 1 kHz (2 f_c / encoder step = 3000 N/m at the handle; Abbott & Okamura 2005).
  c.max_stiffness_N_per_m = 2000.0;
  return c;
}

double max_stiffness_ceiling(DeviceKind kind) noexcept { return kind == DeviceKind::kPhantom ? 3500.0 : 2000.0; }

DeviceConfig default_gantry_config() {
  DeviceConfig c;
  c.kind = DeviceKind::kGantry;
  c.gantry.radius_m = Vec3::Constant(0.005);
  c.gantry.offset_m = Vec3::Zero();
  c.transmission.gear_ratio = Vec3::Ones();
  c.limits.q_min = Vec3::Constant(-20.0);  // +-0.1 m at 5 mm
  c.limits.q_max = Vec3::Constant(20.0);
  c.max_stiffness_N_per_m = 400.0;  // the closed-loop tests' gantry: half its Colgate bound 2 b / T at 1 kHz
  return c;
}

WorkspaceBox default_workspace_box(DeviceKind kind) {
  WorkspaceBox b;
  if (kind == DeviceKind::kGantry) {
    b.min_m = Vec3::Constant(-0.1);
    b.max_m = Vec3::Constant(0.1);
  } else {
    // 200 x 150 x 160 mm, mostly above the home position (the arm hangs at its lowest there); the smallest
    // singular value of J inside is 0.11 m/rad.
    b.min_m = Vec3(-0.10, -0.03, -0.08);
    b.max_m = Vec3(0.10, 0.12, 0.08);
  }
  return b;
}

}  // namespace tensorhap::rt
