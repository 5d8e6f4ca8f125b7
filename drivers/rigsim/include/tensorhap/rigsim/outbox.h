// Where the simulated nodes put the frames they transmit: a FrameSink interface, and Outbox, a preallocated FIFO of
// frames the caller drains and sends (the transport is the caller's: a SocketCAN socket, or a test's master code).
// Error frames (bus-off, error passive) travel the same way, flagged, with the contents of a Linux CAN error frame;
// the socket layer sets CAN_ERR_FLAG on the id. Nothing here allocates after construction.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::rigsim {

/// Linux CAN error frame contents (linux/can/error.h), repeated here so the library stays transport-agnostic;
/// apps/rigsim static_asserts that they match the kernel's header.
namespace can_error {
inline constexpr std::uint32_t kControllerClass = 0x00000004U;  ///< CAN_ERR_CRTL: data[1] says which
inline constexpr std::uint32_t kBusOffClass = 0x00000040U;      ///< CAN_ERR_BUSOFF
inline constexpr std::uint32_t kRestartedClass = 0x00000100U;   ///< CAN_ERR_RESTARTED (controller back)
inline constexpr std::uint8_t kCrtlRxWarning = 0x04;            ///< CAN_ERR_CRTL_RX_WARNING
inline constexpr std::uint8_t kCrtlTxWarning = 0x08;            ///< CAN_ERR_CRTL_TX_WARNING
inline constexpr std::uint8_t kCrtlRxPassive = 0x10;            ///< CAN_ERR_CRTL_RX_PASSIVE
inline constexpr std::uint8_t kCrtlTxPassive = 0x20;            ///< CAN_ERR_CRTL_TX_PASSIVE
inline constexpr std::uint8_t kCrtlActive = 0x40;               ///< CAN_ERR_CRTL_ACTIVE (back to error active)
inline constexpr std::uint8_t kDlc = 8;                         ///< CAN_ERR_DLC
}  // namespace can_error

/// One frame to transmit. For an error frame, frame.id holds the CAN_ERR_* class bits (without CAN_ERR_FLAG) and
/// frame.len is 8.
struct OutFrame {
  canopen::CanFrame frame{};
  bool error_frame = false;
};

/// Receives the frames a node transmits. push() is RT-safe in every implementation here; false = frame lost.
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual bool push(const OutFrame& frame) noexcept = 0;
  bool push(const canopen::CanFrame& frame) noexcept { return push(OutFrame{frame, false}); }
};

/// A bounded FIFO: push() appends (drops and counts when full), pop() takes the oldest. Not thread-safe: one
/// thread pushes and drains. Construction allocates; nothing else does.
class Outbox final : public FrameSink {
 public:
  /// capacity >= 1 frames. Throws std::invalid_argument on 0.
  explicit Outbox(std::size_t capacity = 512);

  using FrameSink::push;
  bool push(const OutFrame& frame) noexcept override;
  /// Takes the oldest frame into `out`; false when empty. RT-safe.
  bool pop(OutFrame& out) noexcept;
  /// The oldest frame without removing it, or null. RT-safe.
  const OutFrame* front() const noexcept { return count_ == 0 ? nullptr : &ring_[head_]; }
  std::size_t size() const noexcept { return count_; }
  bool empty() const noexcept { return count_ == 0; }
  void clear() noexcept { head_ = count_ = 0; }
  std::uint64_t dropped() const noexcept { return dropped_; }
  std::size_t capacity() const noexcept { return ring_.size(); }

 private:
  std::vector<OutFrame> ring_;
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  std::uint64_t dropped_ = 0;
};

}  // namespace tensorhap::rigsim
