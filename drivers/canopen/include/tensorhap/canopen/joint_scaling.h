// Unit conversions between a drive's process data and the joint space the loop works in:
//   angle:    q_rad  = direction * counts / (counts_per_motor_rev * gear_ratio) * 2 pi + offset_rad
//   velocity: qd     = direction * counts_s / (counts_per_motor_rev * gear_ratio) * 2 pi
//   torque:   motor torque = direction * joint torque / gear_ratio (ideal gear: power in = power out), sent as
//             per mille of the motor's rated torque 0x6076, saturated at +-max_torque_per_mille.
// The constructor validates and may throw; the conversions are RT-safe (noexcept, no allocation).
#pragma once

#include <cstdint>

namespace tensorhap::canopen {

struct JointScalingConfig {
  double counts_per_motor_rev = 0.0;  ///< encoder counts per motor revolution (after quadrature), > 0
  double gear_ratio = 1.0;            ///< motor revolutions per joint revolution, > 0
  int direction = 1;                  ///< +1 or -1: sign between motor and joint positive directions
  double offset_rad = 0.0;            ///< joint angle at encoder count 0 (homing), finite
  double rated_torque_Nm = 0.0;       ///< motor rated torque (0x6076 is this in mN m), > 0
  /// Command limit in per mille of the rated torque, 1..32767 (the drive's own 0x6072 should match).
  std::int32_t max_torque_per_mille = 1000;
};

enum class TorqueStatus : std::uint8_t {
  kOk,
  kSaturated,  ///< clipped to +-max_torque_per_mille
  kNotFinite,  ///< NaN or infinite input: 0 was produced
};

class JointScaling {
 public:
  /// Throws std::invalid_argument naming the bad field.
  explicit JointScaling(const JointScalingConfig& config);

  double angle_rad(std::int32_t counts) const noexcept { return dir_ * counts * rad_per_count_ + config_.offset_rad; }
  double velocity_rad_s(std::int32_t counts_s) const noexcept { return dir_ * counts_s * rad_per_count_; }
  /// Joint torque (N m) -> target torque 0x6071, rounded to nearest, saturated. RT-safe.
  TorqueStatus torque_per_mille(double joint_torque_Nm, std::int16_t& out) const noexcept;
  /// Torque actual 0x6077 -> joint torque (N m). RT-safe.
  double joint_torque_Nm(std::int16_t per_mille) const noexcept;
  /// The inverse of angle_rad, rounded to nearest and saturated at int32 (the rig simulator's side). RT-safe.
  std::int32_t counts(double angle_rad) const noexcept;

  const JointScalingConfig& config() const noexcept { return config_; }

 private:
  JointScalingConfig config_;
  double dir_ = 1.0;
  double rad_per_count_ = 0.0;
};

}  // namespace tensorhap::canopen
