#include "tensorhap/rigsim/drive_state_machine.h"

#include <limits>

namespace tensorhap::rigsim {

using canopen::DriveState;

DriveCommandKind decode_controlword(std::uint16_t cw) noexcept {
  if ((cw & 0x0080U) != 0) return DriveCommandKind::kFaultReset;
  if ((cw & 0x0002U) == 0) return DriveCommandKind::kDisableVoltage;
  if ((cw & 0x0004U) == 0) return DriveCommandKind::kQuickStop;
  if ((cw & 0x0001U) == 0) return DriveCommandKind::kShutdown;
  if ((cw & 0x0008U) == 0) return DriveCommandKind::kSwitchOn;
  return DriveCommandKind::kEnableOperation;
}

void DriveStateMachine::reset() noexcept {
  state_ = DriveState::kNotReadyToSwitchOn;
  fault_reset_bit_ = false;
  fault_cause_present_ = false;
  entered_ns_ = 0;
  last_transition_ = 0;
}

int DriveStateMachine::go(DriveState next, int transition, std::int64_t t_ns) noexcept {
  state_ = next;
  entered_ns_ = t_ns;
  last_transition_ = transition;
  ++transitions_;
  return transition;
}

int DriveStateMachine::on_controlword(std::uint16_t cw, std::int16_t quick_stop_option, std::int64_t t_ns) noexcept {
  const bool reset_bit = (cw & 0x0080U) != 0;
  const bool reset_edge = reset_bit && !fault_reset_bit_;
  fault_reset_bit_ = reset_bit;
  const DriveCommandKind cmd = decode_controlword(cw);
  using K = DriveCommandKind;
  switch (state_) {
    case DriveState::kNotReadyToSwitchOn:
    case DriveState::kFaultReactionActive:
      return 0;  // the drive leaves these by itself
    case DriveState::kFault:
      if (reset_edge && !fault_cause_present_) return go(DriveState::kSwitchOnDisabled, 15, t_ns);
      return 0;
    case DriveState::kSwitchOnDisabled:
      if (cmd == K::kShutdown) return go(DriveState::kReadyToSwitchOn, 2, t_ns);
      return 0;
    case DriveState::kReadyToSwitchOn:
      switch (cmd) {
        case K::kSwitchOn:
          return go(DriveState::kSwitchedOn, 3, t_ns);
        case K::kEnableOperation:
          go(DriveState::kSwitchedOn, 3, t_ns);
          return go(DriveState::kOperationEnabled, 4, t_ns);
        case K::kDisableVoltage:
        case K::kQuickStop:
          return go(DriveState::kSwitchOnDisabled, 7, t_ns);
        default:
          return 0;
      }
    case DriveState::kSwitchedOn:
      switch (cmd) {
        case K::kEnableOperation:
          return go(DriveState::kOperationEnabled, 4, t_ns);
        case K::kShutdown:
          return go(DriveState::kReadyToSwitchOn, 6, t_ns);
        case K::kDisableVoltage:
        case K::kQuickStop:
          return go(DriveState::kSwitchOnDisabled, 10, t_ns);
        default:
          return 0;
      }
    case DriveState::kOperationEnabled:
      switch (cmd) {
        case K::kSwitchOn:
          return go(DriveState::kSwitchedOn, 5, t_ns);
        case K::kShutdown:
          return go(DriveState::kReadyToSwitchOn, 8, t_ns);
        case K::kDisableVoltage:
          return go(DriveState::kSwitchOnDisabled, 9, t_ns);
        case K::kQuickStop:
          go(DriveState::kQuickStopActive, 11, t_ns);
          if (quick_stop_option == 0) return go(DriveState::kSwitchOnDisabled, 12, t_ns);  // no ramp
          return 11;
        default:
          return 0;
      }
    case DriveState::kQuickStopActive:
      if (cmd == K::kDisableVoltage) return go(DriveState::kSwitchOnDisabled, 12, t_ns);
      if (cmd == K::kEnableOperation && quick_stop_option >= 5) return go(DriveState::kOperationEnabled, 16, t_ns);
      return 0;
    case DriveState::kUnknown:
      return 0;
  }
  return 0;
}

int DriveStateMachine::raise_fault(std::int64_t t_ns, bool persistent) noexcept {
  if (persistent) fault_cause_present_ = true;
  if (state_ == DriveState::kFault || state_ == DriveState::kFaultReactionActive) return 0;
  return go(DriveState::kFaultReactionActive, 13, t_ns);
}

int DriveStateMachine::process(std::int64_t t_ns, bool standstill, std::int16_t quick_stop_option,
                               std::int16_t fault_reaction_option) noexcept {
  const bool timed_out = t_ns - entered_ns_ >= stop_timeout_ns;
  switch (state_) {
    case DriveState::kNotReadyToSwitchOn:
      return go(DriveState::kSwitchOnDisabled, 1, t_ns);
    case DriveState::kFaultReactionActive:
      if (fault_reaction_option == 0 || standstill || timed_out) return go(DriveState::kFault, 14, t_ns);
      return 0;
    case DriveState::kQuickStopActive:
      if (quick_stop_option >= 1 && quick_stop_option <= 4 && (standstill || timed_out))
        return go(DriveState::kSwitchOnDisabled, 12, t_ns);
      return 0;
    default:
      return 0;
  }
}

std::int64_t DriveStateMachine::next_deadline_ns() const noexcept {
  if (state_ == DriveState::kFaultReactionActive || state_ == DriveState::kQuickStopActive)
    return entered_ns_ + stop_timeout_ns;
  if (state_ == DriveState::kNotReadyToSwitchOn) return entered_ns_;
  return std::numeric_limits<std::int64_t>::max();
}

std::uint16_t DriveStateMachine::statusword(bool limited) const noexcept {
  namespace sw = canopen::statusword;
  std::uint16_t s = 0;
  switch (state_) {
    case DriveState::kNotReadyToSwitchOn:
      s = 0x0000;
      break;
    case DriveState::kSwitchOnDisabled:
      s = sw::kSwitchOnDisabled;
      break;
    case DriveState::kReadyToSwitchOn:
      s = sw::kQuickStop | sw::kReadyToSwitchOn;
      break;
    case DriveState::kSwitchedOn:
      s = sw::kQuickStop | sw::kVoltageEnabled | sw::kSwitchedOn | sw::kReadyToSwitchOn;
      break;
    case DriveState::kOperationEnabled:
      s = sw::kQuickStop | sw::kVoltageEnabled | sw::kOperationEnabled | sw::kSwitchedOn | sw::kReadyToSwitchOn;
      break;
    case DriveState::kQuickStopActive:
      s = sw::kVoltageEnabled | sw::kOperationEnabled | sw::kSwitchedOn | sw::kReadyToSwitchOn;
      break;
    case DriveState::kFaultReactionActive:
      s = sw::kVoltageEnabled | sw::kFault | sw::kOperationEnabled | sw::kSwitchedOn | sw::kReadyToSwitchOn;
      break;
    case DriveState::kFault:
      s = sw::kFault;
      break;
    case DriveState::kUnknown:
      break;
  }
  s |= sw::kRemote;
  if (limited) s |= sw::kInternalLimitActive;
  return s;
}

}  // namespace tensorhap::rigsim
