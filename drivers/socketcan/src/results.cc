#include "tensorhap/socketcan/results.h"

namespace tensorhap::socketcan {

const char* to_string(SendResult r) noexcept {
  switch (r) {
    case SendResult::kSent:
      return "sent";
    case SendResult::kBusy:
      return "busy";
    case SendResult::kDown:
      return "interface down";
    case SendResult::kError:
      return "error";
  }
  return "?";
}

const char* to_string(ReceiveResult r) noexcept {
  switch (r) {
    case ReceiveResult::kFrame:
      return "frame";
    case ReceiveResult::kErrorFrame:
      return "error frame";
    case ReceiveResult::kNone:
      return "none";
    case ReceiveResult::kError:
      return "error";
  }
  return "?";
}

}  // namespace tensorhap::socketcan
