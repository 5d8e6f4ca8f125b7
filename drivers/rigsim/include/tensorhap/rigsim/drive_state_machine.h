// The CiA 402 power drive state machine as the DRIVE runs it (CiA 402-2, IEC 61800-7-201 FSA): the controlword
// 0x6040 commands transitions, the drive reports its state in the statusword 0x6041 (the same bit patterns the
// master decodes with canopen::decode_statusword). Transitions by number:
//    0 start -> not ready to switch on        1 not ready -> switch on disabled (self-test done, automatic)
//    2 SOD -> ready (shutdown)                3 ready -> switched on (switch on)
//    4 switched on -> operation enabled       5 OE -> switched on (disable operation)
//    6 switched on -> ready (shutdown)        7 ready -> SOD (disable voltage or quick stop)
//    8 OE -> ready (shutdown)                 9 OE -> SOD (disable voltage)
//   10 switched on -> SOD (disable voltage or quick stop)
//   11 OE -> quick stop active (quick stop)   12 QSA -> SOD (stop done for 0x605A 1..4, at once for 0, or
//                                                disable voltage)
//   13 any -> fault reaction active (fault)   14 FRA -> fault (reaction done)
//   15 fault -> SOD (rising edge of bit 7, only once the cause is gone)
//   16 QSA -> OE (enable operation, for 0x605A 5..8)
// "Switch on + enable operation" (0x0F) in ready performs 3 and 4 at once, as CiA 402 allows.
//
// The simulated drive is in torque mode, so a "ramp" (0x605A / 0x605E options 1..4) is torque off until the motor
// stands still (|velocity| <= standstill threshold) or stop_timeout_ns passes; option 0 ends at once. Pure and
// deterministic (time is an argument); every method is RT-safe (noexcept, no allocation).
#pragma once

#include <cstdint>

#include "tensorhap/canopen/cia402.h"

namespace tensorhap::rigsim {

/// The command a controlword encodes (CiA 402 table "device control commands"), decoded in the order of
/// precedence: bit 7 (fault reset) first, then bit 1 (enable voltage, 0 = disable voltage), bit 2 (quick stop,
/// 0 = quick stop), bit 0 (switch on), bit 3 (enable operation).
enum class DriveCommandKind : std::uint8_t {
  kFaultReset,
  kDisableVoltage,
  kQuickStop,
  kShutdown,
  kSwitchOn,  ///< also "disable operation" (0x07)
  kEnableOperation,
};
DriveCommandKind decode_controlword(std::uint16_t controlword) noexcept;

class DriveStateMachine {
 public:
  /// Back to "not ready to switch on" (transition 0); the next process() performs transition 1.
  void reset() noexcept;

  /// Applies a controlword (from an RPDO at SYNC, or an SDO write of 0x6040). quick_stop_option is 0x605A.
  /// Returns the transition number taken, 0 for none.
  int on_controlword(std::uint16_t controlword, std::int16_t quick_stop_option, std::int64_t t_ns) noexcept;
  /// Enters fault reaction active (13) unless already in fault / fault reaction. persistent: the cause stays
  /// until clear_fault_cause(), and fault reset does nothing before that.
  int raise_fault(std::int64_t t_ns, bool persistent) noexcept;
  void clear_fault_cause() noexcept { fault_cause_present_ = false; }
  /// Completes automatic transitions (1, 12, 14) given whether the motor stands still. Returns the transition
  /// taken, 0 for none. fault_reaction_option is 0x605E, quick_stop_option 0x605A.
  int process(std::int64_t t_ns, bool standstill, std::int16_t quick_stop_option,
              std::int16_t fault_reaction_option) noexcept;
  /// When process() must be called next for an automatic transition by timeout (INT64_MAX: none pending).
  std::int64_t next_deadline_ns() const noexcept;

  canopen::DriveState state() const noexcept { return state_; }
  /// The statusword: state bits, voltage enabled (bit 4) while powered, remote (bit 9) always, internal limit
  /// (bit 11) when `limited`.
  std::uint16_t statusword(bool limited = false) const noexcept;
  /// Torque from the target may be applied (operation enabled).
  bool torque_enabled() const noexcept { return state_ == canopen::DriveState::kOperationEnabled; }
  bool fault_cause_present() const noexcept { return fault_cause_present_; }
  int last_transition() const noexcept { return last_transition_; }
  std::uint32_t transitions() const noexcept { return transitions_; }

  /// How long a 1..4 stop may take before the drive calls it done (torque off in the simulation, so it only
  /// waits for friction).
  std::int64_t stop_timeout_ns = 200'000'000;

 private:
  int go(canopen::DriveState next, int transition, std::int64_t t_ns) noexcept;

  canopen::DriveState state_ = canopen::DriveState::kNotReadyToSwitchOn;
  bool fault_reset_bit_ = false;  // bit 7 of the previous controlword
  bool fault_cause_present_ = false;
  std::int64_t entered_ns_ = 0;  // when the current state was entered
  int last_transition_ = 0;
  std::uint32_t transitions_ = 0;
};

}  // namespace tensorhap::rigsim
