// What a CanSocket opens: the interface, the kernel receive filters and the socket options. Plain data; validate()
// checks it before any system call is made.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace tensorhap::socketcan {

/// One CAN_RAW_FILTER entry, passed to the kernel as it is: a received frame matches when
/// (received_id & mask) == (id & mask). The ids are 11-bit CANopen COB-IDs; mask may also carry CAN_EFF_FLAG and
/// CAN_RTR_FLAG so that the kernel itself drops extended / remote frames, and id may carry CAN_INV_FILTER.
struct Filter {
  std::uint32_t id;
  std::uint32_t mask;
};

/// The kernel's limit on filters per socket (CAN_RAW_FILTER_MAX in linux/can/raw.h).
inline constexpr std::size_t kMaxFilters = 512;

struct SocketConfig {
  std::string interface = "vcan0";  ///< 1..15 characters (IFNAMSIZ - 1), no '/' or white space
  std::vector<Filter> filters;      ///< empty: receive every data frame; at most kMaxFilters
  bool error_frames = true;         ///< CAN_RAW_ERR_FILTER = CAN_ERR_MASK: error frames feed the bus-state machine
  bool receive_own = false;         ///< CAN_RAW_RECV_OWN_MSGS: also receive the frames this socket sent
  bool fd = false;                  ///< CAN_RAW_FD_FRAMES (CANopen here still sends and accepts classic frames only)
  int receive_buffer_bytes = 0;     ///< SO_RCVBUF (SO_RCVBUFFORCE when allowed); 0 = kernel default, else > 0
  std::uint32_t busy_fault_streak = 10;  ///< consecutive kBusy sends that make busy_fault() true; >= 1
};

/// Throws std::invalid_argument naming the bad field (interface name, a filter with bits outside the 11-bit id
/// space or id bits outside its mask, too many filters, a negative buffer size, a zero busy_fault_streak).
/// Not RT-safe (builds the message).
void validate(const SocketConfig& config);

}  // namespace tensorhap::socketcan
