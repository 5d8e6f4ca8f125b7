#include "tensorhap/socketcan/frame_codec.h"

#include <cstring>

namespace tensorhap::socketcan {

bool to_can_frame(const canopen::CanFrame& frame, ::can_frame* out) noexcept {
  if (frame.id > CAN_SFF_MASK || frame.len > CAN_MAX_DLEN) return false;
  ::can_frame f;
  std::memset(&f, 0, sizeof f);
  f.can_id = frame.id;
  f.len = frame.len;
  std::memcpy(f.data, frame.data, frame.len);
  *out = f;
  return true;
}

FrameKind from_raw(const void* buf, std::size_t nbytes, canopen::CanFrame* out, std::uint32_t* raw_id) noexcept {
  *raw_id = 0;
  if (nbytes != CAN_MTU && nbytes != CANFD_MTU) return FrameKind::kMalformed;
  // can_frame and canfd_frame share the layout of can_id, len and the first 8 data bytes.
  ::can_frame f;
  std::memcpy(&f, buf, sizeof f);
  *raw_id = f.can_id;
  if (nbytes == CANFD_MTU) return (f.can_id & CAN_ERR_FLAG) != 0 ? FrameKind::kMalformed : FrameKind::kFd;
  if (f.len > CAN_MAX_DLEN) return FrameKind::kMalformed;
  if ((f.can_id & CAN_ERR_FLAG) != 0) {
    canopen::CanFrame e{};
    e.id = f.can_id & CAN_ERR_MASK;
    e.len = f.len;
    std::memcpy(e.data, f.data, sizeof e.data);  // error frames always carry 8 bytes (CAN_ERR_DLC)
    *out = e;
    return FrameKind::kError;
  }
  if ((f.can_id & CAN_EFF_FLAG) != 0) return FrameKind::kExtended;
  if ((f.can_id & CAN_RTR_FLAG) != 0) return FrameKind::kRemote;
  canopen::CanFrame d{};
  d.id = f.can_id & CAN_SFF_MASK;
  d.len = f.len;
  std::memcpy(d.data, f.data, f.len);
  *out = d;
  return FrameKind::kData;
}

}  // namespace tensorhap::socketcan
