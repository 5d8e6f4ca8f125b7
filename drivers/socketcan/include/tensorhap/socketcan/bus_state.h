// The CAN controller's error state as the master tracks it, driven only by decoded error frames (the kernel's
// can-dev sends one on every state change). Pure: no socket, no clock, so it is tested on the host.
#pragma once

#include <cstdint>

#include "tensorhap/socketcan/error_frame.h"

namespace tensorhap::socketcan {

enum class BusState : std::uint8_t {
  kErrorActive,  ///< normal operation (both error counters < 96)
  kWarning,      ///< an error counter reached the warning level (96)
  kPassive,      ///< an error counter passed 127: the controller may no longer signal errors actively
  kBusOff,       ///< the transmit error counter passed 255: the controller is off the bus, nothing is sent
  kRestarted,    ///< back on the bus after a bus-off (CAN_ERR_RESTARTED); the nodes may have missed frames and
                 ///< need re-initialising; acknowledge_restart() makes it kErrorActive
};

const char* to_string(BusState s) noexcept;

/// Transitions, for one error frame (the first rule that applies):
///   CAN_ERR_BUSOFF                      -> kBusOff (counted once per bus-off)
///   CAN_ERR_RESTARTED                   -> kRestarted
///   CAN_ERR_CRTL with a *_PASSIVE bit   -> kPassive
///   CAN_ERR_CRTL with a *_WARNING bit   -> kWarning
///   CAN_ERR_CRTL with CAN_ERR_CRTL_ACTIVE -> kErrorActive
/// Anything else (protocol errors, lost arbitration, no ACK, controller overflows, transceiver) is counted but
/// does not change the state. Going down (passive -> warning -> active) follows the same rules: the kernel reports
/// the new, lower level. Every method is RT-safe: noexcept, no allocation.
class BusStateMachine {
 public:
  /// Returns true when the state changed.
  bool on_error_frame(const ErrorFrame& e) noexcept;
  /// The layer above has re-initialised the bus after a restart: kRestarted -> kErrorActive (else no effect).
  void acknowledge_restart() noexcept;
  /// Back to kErrorActive with all counts zero.
  void reset() noexcept { *this = BusStateMachine{}; }

  BusState state() const noexcept { return state_; }
  /// Whether frames can be sent in this state (everything but kBusOff).
  bool can_send() const noexcept { return state_ != BusState::kBusOff; }
  std::uint64_t bus_off_count() const noexcept { return bus_offs_; }
  std::uint64_t restart_count() const noexcept { return restarts_; }
  std::uint64_t transition_count() const noexcept { return transitions_; }
  /// Error frames that did not change the state (protocol, ACK, arbitration, overflow, transceiver, ...).
  std::uint64_t other_error_count() const noexcept { return others_; }
  /// Last error counters reported with CAN_ERR_CNT (0 before any).
  std::uint8_t tx_error_count() const noexcept { return tx_errors_; }
  std::uint8_t rx_error_count() const noexcept { return rx_errors_; }

 private:
  BusState state_ = BusState::kErrorActive;
  std::uint64_t bus_offs_ = 0;
  std::uint64_t restarts_ = 0;
  std::uint64_t transitions_ = 0;
  std::uint64_t others_ = 0;
  std::uint8_t tx_errors_ = 0;
  std::uint8_t rx_errors_ = 0;
};

}  // namespace tensorhap::socketcan
