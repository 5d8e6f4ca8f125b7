#include "tensorhap/socketcan/socket_counters.h"

#include <cerrno>

namespace tensorhap::socketcan {

SendResult send_result_from_errno(int err) noexcept {
  // EAGAIN: the socket's send buffer is full (MSG_DONTWAIT); ENOBUFS: the interface queue (qdisc) dropped it.
  if (err == EAGAIN || err == EWOULDBLOCK || err == ENOBUFS) return SendResult::kBusy;
  if (err == ENETDOWN) return SendResult::kDown;
  return SendResult::kError;
}

bool count_send(SendResult r, std::uint64_t busy_fault_streak, SocketCounters& c) noexcept {
  switch (r) {
    case SendResult::kSent:
      ++c.sent;
      c.busy_streak = 0;
      break;
    case SendResult::kBusy:
      ++c.busy;
      ++c.busy_streak;
      if (c.busy_streak > c.longest_busy_streak) c.longest_busy_streak = c.busy_streak;
      if (c.busy_streak == busy_fault_streak) ++c.busy_faults;
      break;
    case SendResult::kDown:
      ++c.down;
      break;
    case SendResult::kError:
      ++c.send_errors;
      break;
  }
  return c.busy_streak >= busy_fault_streak;
}

void count_kernel_drops(std::uint32_t kernel_total, SocketCounters& c) noexcept {
  // Unsigned difference: correct across the kernel's 32-bit wrap-around.
  c.dropped += static_cast<std::uint32_t>(kernel_total - c.kernel_drops_raw);
  c.kernel_drops_raw = kernel_total;
}

}  // namespace tensorhap::socketcan
