// The cyclic process data of one CiA 402 drive in cyclic synchronous torque mode, and their PDO layouts (all
// little-endian, CiA 301 7.1.2). The same layout constants drive the SDO mapping writes at start-up
// (0x1600 / 0x1A00 / 0x1A01), so packing and mapping cannot disagree:
//   RPDO1 (0x200+node, 4 bytes): controlword 0x6040 u16 | target torque 0x6071 i16 (per mille of 0x6076)
//   TPDO1 (0x180+node, 6 bytes): statusword 0x6041 u16 | position actual 0x6064 i32 (counts)
//   TPDO2 (0x280+node, 4 or 6 bytes): velocity actual 0x606C i32 (counts/s) [| torque actual 0x6077 i16]
// Ten bytes of feedback do not fit the 8-byte classic CAN frame, hence two TPDOs, both sent on every SYNC.
#pragma once

#include <cstdint>

#include "tensorhap/canopen/can_frame.h"
#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::canopen {

namespace pdo_map {
inline constexpr std::uint32_t kRpdo1[] = {od::pdo_mapping_entry(od::kControlword, 0, 16),
                                           od::pdo_mapping_entry(od::kTargetTorque, 0, 16)};
inline constexpr std::uint32_t kTpdo1[] = {od::pdo_mapping_entry(od::kStatusword, 0, 16),
                                           od::pdo_mapping_entry(od::kPositionActualValue, 0, 32)};
/// TPDO2 maps the first entry only, or both when the torque actual value is used.
inline constexpr std::uint32_t kTpdo2[] = {od::pdo_mapping_entry(od::kVelocityActualValue, 0, 32),
                                           od::pdo_mapping_entry(od::kTorqueActualValue, 0, 16)};
inline constexpr std::uint8_t kRpdo1Length = 4;
inline constexpr std::uint8_t kTpdo1Length = 6;
inline constexpr std::uint8_t kTpdo2Length = 4;
inline constexpr std::uint8_t kTpdo2LengthWithTorque = 6;
}  // namespace pdo_map

struct DriveCommand {
  std::uint16_t controlword = 0;
  std::int16_t target_torque_per_mille = 0;
};

struct DriveFeedback {
  std::uint16_t statusword = 0;
  std::int32_t position_counts = 0;
  std::int32_t velocity_counts_s = 0;
  std::int16_t torque_actual_per_mille = 0;  ///< only updated when the torque actual value is mapped
};

enum class PdoResult : std::uint8_t {
  kTpdo1,      ///< a TPDO1 of this node: statusword and position updated
  kTpdo2,      ///< a TPDO2 of this node: velocity (and torque) updated
  kRpdo1,      ///< decode_command(): an RPDO1 of this node decoded
  kNotMine,    ///< another id: nothing changed
  kBadLength,  ///< this node's PDO id with a length other than the mapped one: nothing changed
};

struct PdoCodecConfig {
  std::uint8_t node_id = 0;           ///< 1..127
  bool torque_actual_mapped = false;  ///< TPDO2 carries 0x6077 too
};

class PdoCodec {
 public:
  /// Throws std::invalid_argument naming the bad field.
  explicit PdoCodec(const PdoCodecConfig& config);

  /// The RPDO1 frame for a command. RT-safe.
  CanFrame pack_command(const DriveCommand& command) const noexcept;
  /// Updates `feedback` from a TPDO1 / TPDO2 of this node. RT-safe.
  PdoResult decode_feedback(const CanFrame& frame, DriveFeedback& feedback) const noexcept;

  // The drive's side, for the rig simulator and the tests.
  PdoResult decode_command(const CanFrame& frame, DriveCommand& command) const noexcept;
  CanFrame pack_tpdo1(const DriveFeedback& feedback) const noexcept;
  CanFrame pack_tpdo2(const DriveFeedback& feedback) const noexcept;

  std::uint8_t tpdo2_length() const noexcept {
    return config_.torque_actual_mapped ? pdo_map::kTpdo2LengthWithTorque : pdo_map::kTpdo2Length;
  }
  const PdoCodecConfig& config() const noexcept { return config_; }

 private:
  PdoCodecConfig config_;
};

}  // namespace tensorhap::canopen
