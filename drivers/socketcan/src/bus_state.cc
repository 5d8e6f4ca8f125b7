#include "tensorhap/socketcan/bus_state.h"

#include <linux/can/error.h>

namespace tensorhap::socketcan {

const char* to_string(BusState s) noexcept {
  switch (s) {
    case BusState::kErrorActive:
      return "error-active";
    case BusState::kWarning:
      return "error-warning";
    case BusState::kPassive:
      return "error-passive";
    case BusState::kBusOff:
      return "bus-off";
    case BusState::kRestarted:
      return "restarted";
  }
  return "?";
}

bool BusStateMachine::on_error_frame(const ErrorFrame& e) noexcept {
  if (e.has_error_counts) {
    tx_errors_ = e.tx_error_count;
    rx_errors_ = e.rx_error_count;
  }
  BusState next = state_;
  bool state_frame = true;
  constexpr std::uint8_t kPassiveBits = CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE;
  constexpr std::uint8_t kWarningBits = CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING;
  if (e.has(CAN_ERR_BUSOFF)) {
    next = BusState::kBusOff;
  } else if (e.has(CAN_ERR_RESTARTED)) {
    next = BusState::kRestarted;
    ++restarts_;
  } else if (e.has(CAN_ERR_CRTL) && (e.controller & kPassiveBits) != 0) {
    next = BusState::kPassive;
  } else if (e.has(CAN_ERR_CRTL) && (e.controller & kWarningBits) != 0) {
    next = BusState::kWarning;
  } else if (e.has(CAN_ERR_CRTL) && (e.controller & CAN_ERR_CRTL_ACTIVE) != 0) {
    next = BusState::kErrorActive;
  } else {
    state_frame = false;
  }
  if (!state_frame) ++others_;
  if (next == state_) return false;
  if (next == BusState::kBusOff) ++bus_offs_;
  state_ = next;
  ++transitions_;
  return true;
}

void BusStateMachine::acknowledge_restart() noexcept {
  if (state_ != BusState::kRestarted) return;
  state_ = BusState::kErrorActive;
  ++transitions_;
}

}  // namespace tensorhap::socketcan
