// Conversion between canopen::CanFrame and the kernel's struct can_frame / canfd_frame, and the classification
// of what recvmsg returned. Pure, RT-safe, tested on the host.
#pragma once

#include <linux/can.h>

#include <cstddef>
#include <cstdint>

#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::socketcan {

/// Builds the classic frame to send. Returns false (out untouched) when frame.id > 0x7FF or frame.len > 8:
/// CANopen here only uses 11-bit data frames. Data bytes past len are sent as zero.
bool to_can_frame(const canopen::CanFrame& frame, ::can_frame* out) noexcept;

enum class FrameKind : std::uint8_t {
  kData,       ///< 11-bit data frame: out holds it
  kError,      ///< CAN_ERR_FLAG set: decode with decode_error_frame(raw_id, ...)
  kExtended,   ///< 29-bit (CAN_EFF_FLAG) frame: not for CANopen here, ignored
  kRemote,     ///< remote request (CAN_RTR_FLAG): ignored (CiA 301 advises against RTR)
  kFd,         ///< a CAN FD frame (canfd_frame size): ignored, CANopen here is classic CAN
  kMalformed,  ///< a size that is neither CAN_MTU nor CANFD_MTU, or a classic length > 8
};

/// Classifies nbytes read from a CAN_RAW socket into buf (a can_frame or canfd_frame) and, for kData and kError,
/// fills out (kError: id = class bits, len and all 8 data bytes). *raw_id always gets the can_id with its flags
/// (0 for kMalformed).
FrameKind from_raw(const void* buf, std::size_t nbytes, canopen::CanFrame* out, std::uint32_t* raw_id) noexcept;

}  // namespace tensorhap::socketcan
