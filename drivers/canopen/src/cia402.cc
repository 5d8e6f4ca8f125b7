#include "tensorhap/canopen/cia402.h"

namespace tensorhap::canopen {

DriveState decode_statusword(std::uint16_t sw) noexcept {
  // CiA 402 statusword state patterns. States that do not define bit 5 (quick stop) are matched with mask 0x4F,
  // the others with 0x6F.
  switch (sw & 0x004FU) {
    case 0x0000:
      return DriveState::kNotReadyToSwitchOn;
    case 0x0040:
      return DriveState::kSwitchOnDisabled;
    case 0x000F:
      return DriveState::kFaultReactionActive;
    case 0x0008:
      return DriveState::kFault;
    default:
      break;
  }
  switch (sw & 0x006FU) {
    case 0x0021:
      return DriveState::kReadyToSwitchOn;
    case 0x0023:
      return DriveState::kSwitchedOn;
    case 0x0027:
      return DriveState::kOperationEnabled;
    case 0x0007:
      return DriveState::kQuickStopActive;
    default:
      return DriveState::kUnknown;
  }
}

std::uint16_t next_controlword(DriveState state, DriveGoal goal, std::uint16_t previous) noexcept {
  namespace cw = controlword;
  switch (goal) {
    case DriveGoal::kEnableOperation:
      switch (state) {
        case DriveState::kSwitchOnDisabled:
          return cw::kShutdown;  // 2
        case DriveState::kReadyToSwitchOn:
          return cw::kSwitchOnCommand;  // 3
        case DriveState::kSwitchedOn:
          return cw::kEnableOperation;  // 4
        case DriveState::kOperationEnabled:
          return cw::kEnableOperation;  // hold
        // Leaving quick stop goes through Switch on disabled (12), not straight back (16): re-enabling after a
        // quick stop is a fresh, deliberate walk up, whatever 0x605A says.
        case DriveState::kQuickStopActive:
        case DriveState::kNotReadyToSwitchOn:   // the drive leaves it by itself (transition 1)
        case DriveState::kFaultReactionActive:  // ends in Fault by itself (14)
        case DriveState::kFault:                // waits for an explicit kFaultReset
        case DriveState::kUnknown:
          return cw::kDisableVoltage;
      }
      return cw::kDisableVoltage;
    case DriveGoal::kDisable:
      return cw::kDisableVoltage;
    case DriveGoal::kQuickStop:
      switch (state) {
        case DriveState::kFault:
        case DriveState::kFaultReactionActive:
        case DriveState::kUnknown:
          return cw::kDisableVoltage;
        default:
          return cw::kQuickStop;
      }
    case DriveGoal::kFaultReset:
      if (state == DriveState::kFault)
        return (previous & cw::kFaultResetBit) != 0 ? cw::kDisableVoltage : cw::kFaultReset;
      return cw::kDisableVoltage;  // bit 7 low, so the next Fault gets a clean edge
  }
  return cw::kDisableVoltage;
}

bool goal_reached(DriveState state, DriveGoal goal) noexcept {
  switch (goal) {
    case DriveGoal::kEnableOperation:
      return state == DriveState::kOperationEnabled;
    case DriveGoal::kDisable:
      return state == DriveState::kSwitchOnDisabled;
    case DriveGoal::kQuickStop:
      return state == DriveState::kQuickStopActive || state == DriveState::kSwitchOnDisabled;
    case DriveGoal::kFaultReset:
      return state == DriveState::kSwitchOnDisabled;
  }
  return false;
}

const char* to_string(DriveState state) noexcept {
  switch (state) {
    case DriveState::kNotReadyToSwitchOn:
      return "not ready to switch on";
    case DriveState::kSwitchOnDisabled:
      return "switch on disabled";
    case DriveState::kReadyToSwitchOn:
      return "ready to switch on";
    case DriveState::kSwitchedOn:
      return "switched on";
    case DriveState::kOperationEnabled:
      return "operation enabled";
    case DriveState::kQuickStopActive:
      return "quick stop active";
    case DriveState::kFaultReactionActive:
      return "fault reaction active";
    case DriveState::kFault:
      return "fault";
    case DriveState::kUnknown:
      return "unknown";
  }
  return "invalid";
}

}  // namespace tensorhap::canopen
