// The CiA 402 drive state machine as the master sees it (CiA 402-2 / IEC 61800-7-201 "power drive system" FSA):
// decode the statusword 0x6041 into a state, and pick the controlword 0x6040 that moves the drive one transition
// toward a goal. Pure functions: RT-safe, no allocation. The master calls next_controlword() every cycle with the
// latest statusword; each call advances at most one transition, as the drive only takes one per command.
#pragma once

#include <cstdint>

namespace tensorhap::canopen {

enum class DriveState : std::uint8_t {
  kNotReadyToSwitchOn,
  kSwitchOnDisabled,
  kReadyToSwitchOn,
  kSwitchedOn,
  kOperationEnabled,
  kQuickStopActive,
  kFaultReactionActive,
  kFault,
  kUnknown,  ///< a statusword that matches no state pattern
};

/// Statusword bits (0x6041).
namespace statusword {
inline constexpr std::uint16_t kReadyToSwitchOn = 0x0001;
inline constexpr std::uint16_t kSwitchedOn = 0x0002;
inline constexpr std::uint16_t kOperationEnabled = 0x0004;
inline constexpr std::uint16_t kFault = 0x0008;
inline constexpr std::uint16_t kVoltageEnabled = 0x0010;
inline constexpr std::uint16_t kQuickStop = 0x0020;  ///< active low: 0 = quick stop active
inline constexpr std::uint16_t kSwitchOnDisabled = 0x0040;
inline constexpr std::uint16_t kWarning = 0x0080;
inline constexpr std::uint16_t kRemote = 0x0200;
inline constexpr std::uint16_t kTargetReached = 0x0400;
inline constexpr std::uint16_t kInternalLimitActive = 0x0800;
}  // namespace statusword

/// Controlword commands (0x6040), bits 0..3 and 7; the other bits are left 0 (halt off, no mode-specific bits).
namespace controlword {
inline constexpr std::uint16_t kSwitchOn = 0x0001;
inline constexpr std::uint16_t kEnableVoltage = 0x0002;
inline constexpr std::uint16_t kQuickStopBit = 0x0004;  ///< active low: clearing it commands quick stop
inline constexpr std::uint16_t kEnableOperationBit = 0x0008;
inline constexpr std::uint16_t kFaultResetBit = 0x0080;  ///< acts on its rising edge

inline constexpr std::uint16_t kShutdown = 0x0006;         ///< transitions 2, 6, 8 -> Ready to switch on
inline constexpr std::uint16_t kSwitchOnCommand = 0x0007;  ///< transition 3 -> Switched on (also 5)
inline constexpr std::uint16_t kEnableOperation = 0x000F;  ///< transition 4 -> Operation enabled (also 16)
inline constexpr std::uint16_t kDisableVoltage = 0x0000;   ///< transitions 7, 9, 10, 12 -> Switch on disabled
inline constexpr std::uint16_t kQuickStop = 0x0002;        ///< transition 11 -> Quick stop active (7, 10 too)
inline constexpr std::uint16_t kFaultReset = 0x0080;       ///< transition 15 (rising edge) -> Switch on disabled
}  // namespace controlword

/// Decodes the state bits (0, 1, 2, 3, 5, 6) of a statusword; the others are ignored. RT-safe.
DriveState decode_statusword(std::uint16_t statusword) noexcept;

enum class DriveGoal : std::uint8_t {
  kEnableOperation,  ///< walk up to Operation enabled. Never resets a fault by itself: that is kFaultReset.
  kDisable,          ///< Switch on disabled via disable voltage (torque off at once, motor free)
  kQuickStop,        ///< Quick stop active from Operation enabled (the drive ramps per 0x605A); elsewhere harmless
  kFaultReset,       ///< from Fault, a rising edge of bit 7 (0x00 then 0x80, repeated while the fault persists)
};

/// The controlword to send now, given the drive's state, the goal, and the controlword sent last cycle (needed
/// for the fault-reset edge). RT-safe.
std::uint16_t next_controlword(DriveState state, DriveGoal goal, std::uint16_t previous_controlword) noexcept;

/// Whether the drive is where the goal wants it (kQuickStop: Quick stop active or Switch on disabled, where the
/// drive lands after a completed quick stop with option codes 1..3; kFaultReset: Switch on disabled). RT-safe.
bool goal_reached(DriveState state, DriveGoal goal) noexcept;

/// Short static text ("operation enabled", ...). RT-safe.
const char* to_string(DriveState state) noexcept;

}  // namespace tensorhap::canopen
