#include "tensorhap/canopen/nmt.h"

#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::canopen {

NmtResult make_nmt_frame(NmtCommand command, std::uint8_t node, CanFrame& out) noexcept {
  if (node > 127) return NmtResult::kBadNodeId;
  out = make_frame(cob::kNmtId, 2);
  out.data[0] = static_cast<std::uint8_t>(command);
  out.data[1] = node;
  return NmtResult::kOk;
}

CanFrame make_sync_frame() noexcept { return make_frame(cob::kSyncId, 0); }

NmtResult make_heartbeat_frame(std::uint8_t node, NmtState state, CanFrame& out) noexcept {
  if (!cob::valid_node_id(node)) return NmtResult::kBadNodeId;
  if (state == NmtState::kUnknown) return NmtResult::kBadState;
  out = make_frame(cob::heartbeat(node), 1);
  out.data[0] = static_cast<std::uint8_t>(state);
  return NmtResult::kOk;
}

NmtResult decode_heartbeat(const CanFrame& frame, Heartbeat& out) noexcept {
  const cob::Decoded d = cob::classify(frame.id);
  if (d.function != cob::Function::kHeartbeat) return NmtResult::kNotHeartbeat;
  if (frame.len != 1) return NmtResult::kBadLength;
  const auto raw = static_cast<std::uint8_t>(frame.data[0] & 0x7FU);
  switch (raw) {
    case 0x00:
    case 0x04:
    case 0x05:
    case 0x7F:
      out.node = d.node;
      out.state = static_cast<NmtState>(raw);
      return NmtResult::kOk;
    default:
      return NmtResult::kBadState;
  }
}

const char* to_string(NmtState state) noexcept {
  switch (state) {
    case NmtState::kBootUp:
      return "boot-up";
    case NmtState::kStopped:
      return "stopped";
    case NmtState::kOperational:
      return "operational";
    case NmtState::kPreOperational:
      return "pre-operational";
    case NmtState::kUnknown:
      return "unknown";
  }
  return "invalid";
}

}  // namespace tensorhap::canopen
