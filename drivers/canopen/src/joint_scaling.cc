#include "tensorhap/canopen/joint_scaling.h"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace tensorhap::canopen {
namespace {

void require(bool ok, const char* field, const char* rule, double value) {
  if (!ok)
    throw std::invalid_argument(std::string("JointScalingConfig.") + field + " must be " + rule + ", got " +
                                std::to_string(value));
}

}  // namespace

JointScaling::JointScaling(const JointScalingConfig& c) : config_(c) {
  require(std::isfinite(c.counts_per_motor_rev) && c.counts_per_motor_rev > 0, "counts_per_motor_rev", "> 0",
          c.counts_per_motor_rev);
  require(std::isfinite(c.gear_ratio) && c.gear_ratio > 0, "gear_ratio", "> 0", c.gear_ratio);
  require(c.direction == 1 || c.direction == -1, "direction", "+1 or -1", c.direction);
  require(std::isfinite(c.offset_rad), "offset_rad", "finite", c.offset_rad);
  require(std::isfinite(c.rated_torque_Nm) && c.rated_torque_Nm > 0, "rated_torque_Nm", "> 0", c.rated_torque_Nm);
  require(c.max_torque_per_mille >= 1 && c.max_torque_per_mille <= 32767, "max_torque_per_mille", "in 1..32767",
          c.max_torque_per_mille);
  dir_ = c.direction;
  rad_per_count_ = 2.0 * std::numbers::pi / (c.counts_per_motor_rev * c.gear_ratio);
}

TorqueStatus JointScaling::torque_per_mille(double joint_torque_Nm, std::int16_t& out) const noexcept {
  if (!std::isfinite(joint_torque_Nm)) {
    out = 0;
    return TorqueStatus::kNotFinite;
  }
  const double per_mille = dir_ * joint_torque_Nm / config_.gear_ratio / config_.rated_torque_Nm * 1000.0;
  // Saturation is judged after rounding: a request that rounds to the limit is exact, not clipped. Clamp in
  // double before converting: the product can be any finite value, and converting a huge double is UB.
  const double rounded = std::round(per_mille);
  const auto limit = static_cast<double>(config_.max_torque_per_mille);
  if (rounded > limit) {
    out = static_cast<std::int16_t>(config_.max_torque_per_mille);
    return TorqueStatus::kSaturated;
  }
  if (rounded < -limit) {
    out = static_cast<std::int16_t>(-config_.max_torque_per_mille);
    return TorqueStatus::kSaturated;
  }
  out = static_cast<std::int16_t>(rounded);
  return TorqueStatus::kOk;
}

double JointScaling::joint_torque_Nm(std::int16_t per_mille) const noexcept {
  return dir_ * per_mille / 1000.0 * config_.rated_torque_Nm * config_.gear_ratio;
}

std::int32_t JointScaling::counts(double angle_rad) const noexcept {
  const double c = dir_ * (angle_rad - config_.offset_rad) / rad_per_count_;
  if (!(c < 2147483647.0)) return c != c ? 0 : 2147483647;  // also catches +inf; NaN -> 0
  if (!(c > -2147483648.0)) return -2147483647 - 1;
  return static_cast<std::int32_t>(std::lround(c));
}

}  // namespace tensorhap::canopen
