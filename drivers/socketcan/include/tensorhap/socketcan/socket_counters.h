// What a CanSocket counts, and the pure bookkeeping behind it (the seam the host unit tests use: a real ENOBUFS
// needs a kernel queue that fills, which only the HIL test provokes).
#pragma once

#include <cstdint>

#include "tensorhap/socketcan/results.h"

namespace tensorhap::socketcan {

struct SocketCounters {
  // send()
  std::uint64_t sent = 0;                 ///< kSent
  std::uint64_t busy = 0;                 ///< kBusy, in total
  std::uint64_t busy_streak = 0;          ///< kBusy since the last kSent
  std::uint64_t longest_busy_streak = 0;  ///< the longest busy_streak so far
  std::uint64_t busy_faults = 0;          ///< times busy_streak reached the configured fault streak
  std::uint64_t down = 0;                 ///< kDown
  std::uint64_t send_errors = 0;          ///< kError (including invalid frames)
  std::uint64_t invalid_frames = 0;       ///< frames refused before the system call (id > 0x7FF, len > 8)
  // receive()
  std::uint64_t received = 0;            ///< 11-bit data frames delivered
  std::uint64_t error_frames = 0;        ///< error frames delivered (and fed to the bus-state machine)
  std::uint64_t ignored_extended = 0;    ///< 29-bit frames read and dropped
  std::uint64_t ignored_remote = 0;      ///< RTR frames read and dropped
  std::uint64_t ignored_fd = 0;          ///< CAN FD frames read and dropped
  std::uint64_t malformed = 0;           ///< reads of an unexpected size, or truncated (MSG_TRUNC)
  std::uint64_t dropped = 0;             ///< frames the kernel dropped for a full receive queue (SO_RXQ_OVFL)
  std::uint64_t receive_errors = 0;      ///< kError
  std::uint64_t missing_timestamps = 0;  ///< frames without an SO_TIMESTAMPNS control message
  // bus state
  std::uint64_t bus_off_events = 0;  ///< transitions into kBusOff
  std::uint64_t restarts = 0;        ///< CAN_ERR_RESTARTED seen
  // internal: the last raw SO_RXQ_OVFL value (a 32-bit total that wraps), to turn it into `dropped`.
  std::uint32_t kernel_drops_raw = 0;
};

/// SendResult for a failed send(2)'s errno: EAGAIN/EWOULDBLOCK/ENOBUFS -> kBusy, ENETDOWN -> kDown, else kError.
/// RT-safe.
SendResult send_result_from_errno(int err) noexcept;

/// Counts one send outcome. busy_fault_streak (>= 1) is the configured streak; returns whether the streak is at
/// or past it after this send (busy_fault). RT-safe.
bool count_send(SendResult r, std::uint64_t busy_fault_streak, SocketCounters& c) noexcept;

/// Takes the SO_RXQ_OVFL value of a received frame (the kernel's running total of drops on this socket at the
/// time the frame was queued) into c.dropped, across 32-bit wrap-around. RT-safe.
void count_kernel_drops(std::uint32_t kernel_total, SocketCounters& c) noexcept;

}  // namespace tensorhap::socketcan
