// Result codes of the per-tick socket calls. Text for logs comes from to_string() (RT-safe: static strings).
#pragma once

#include <cstdint>

namespace tensorhap::socketcan {

enum class SendResult : std::uint8_t {
  kSent,   ///< the kernel took the frame
  kBusy,   ///< EAGAIN / ENOBUFS: the socket or the interface queue is full; drop or retry next tick
  kDown,   ///< ENETDOWN: the interface is down
  kError,  ///< anything else (also: a frame with id > 0x7FF or len > 8, which is not sent)
};

enum class ReceiveResult : std::uint8_t {
  kFrame,       ///< an 11-bit data frame is in RxFrame::frame
  kErrorFrame,  ///< an error frame (RxFrame::raw_id has CAN_ERR_FLAG); it has already updated bus_state()
  kNone,        ///< nothing to read now (EAGAIN), or only ignored frames (extended, remote, FD): call next tick
  kError,       ///< recvmsg failed (e.g. ENETDOWN after the interface went down), see last_receive_errno()
};

const char* to_string(SendResult r) noexcept;
const char* to_string(ReceiveResult r) noexcept;

}  // namespace tensorhap::socketcan
