// NMT (network management, CiA 301 7.2.8): the master's node-control commands, the SYNC message, and the
// heartbeat / boot-up message every node sends with its NMT state. Pure functions: RT-safe, no allocation.
#pragma once

#include <cstdint>

#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::canopen {

/// NMT node-control command specifiers (byte 0 of the frame on COB-ID 0x000).
enum class NmtCommand : std::uint8_t {
  kStart = 0x01,                ///< -> operational
  kStop = 0x02,                 ///< -> stopped
  kEnterPreOperational = 0x80,  ///< -> pre-operational
  kResetNode = 0x81,            ///< application reset, then boot-up
  kResetCommunication = 0x82,   ///< communication reset, then boot-up
};

/// NMT states as a node reports them in its heartbeat (CiA 301 7.2.8.3.2.2).
enum class NmtState : std::uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
  kUnknown = 0xFF,  ///< not a value on the wire: nothing heard yet
};

enum class NmtResult : std::uint8_t {
  kOk,
  kBadNodeId,     ///< node id not 0 (all nodes) or 1..127 for NMT, not 1..127 for a heartbeat
  kNotHeartbeat,  ///< id is not 0x701..0x77F
  kBadLength,     ///< a heartbeat is exactly one byte
  kBadState,      ///< state byte is not one of the four NMT states
};

/// The NMT command frame: id 0x000, 2 bytes {command, node} (node 0 = all nodes). RT-safe.
NmtResult make_nmt_frame(NmtCommand command, std::uint8_t node, CanFrame& out) noexcept;

/// The SYNC frame: id 0x080, no data (the counter variant is not used). RT-safe.
CanFrame make_sync_frame() noexcept;

/// A heartbeat (or, with kBootUp, the boot-up message): id 0x700 + node, 1 byte state. RT-safe.
NmtResult make_heartbeat_frame(std::uint8_t node, NmtState state, CanFrame& out) noexcept;

struct Heartbeat {
  std::uint8_t node = 0;
  NmtState state = NmtState::kUnknown;
};

/// Decodes a heartbeat / boot-up frame. Bit 7 of the state byte is the node-guarding toggle bit and is ignored.
/// On anything but kOk, out is unchanged. RT-safe.
NmtResult decode_heartbeat(const CanFrame& frame, Heartbeat& out) noexcept;

/// Short static text ("operational", ...). RT-safe (returns a string literal).
const char* to_string(NmtState state) noexcept;

}  // namespace tensorhap::canopen
