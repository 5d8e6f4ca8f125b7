// The fault script of the rig simulator: what goes wrong on the bus, and when. One event a line,
//   <t_s> <kind> [key=value ...]          t_s: seconds after the simulation starts, >= 0
// '#' starts a comment; blank lines are skipped. Kinds and their keys (values: decimal or 0x hex; times in s,
// "inf" allowed for for=):
//   heartbeat-stop node=N [for=S]              the node stops producing heartbeats (for S s; default: for good)
//   pdo-drop       node=N [for=S] [dir=tx|rx|both]   the node's TPDOs are lost (tx, default) / its RPDOs ignored
//   pdo-delay      node=N by=S [for=S]         the node's TPDOs leave S late
//   emcy           node=N [code=C] [reg=R]     an EMCY (default 0x1000, register 0x01), no state change
//   drive-fault    node=N [code=C] [for=S]     drive fault (default 0x2310): fault reaction, EMCY; fault reset
//                                              fails until the cause is gone after S s (default 0: at once)
//   garbage        [node=N] [count=K] [seed=X] K malformed frames (default 10) on node N's ids (wrong lengths,
//                                              bad heartbeat state), or random ids and lengths without node=
//   bus-off | error-passive | error-active     a controller error frame (CAN_ERR_BUSOFF, CAN_ERR_CRTL ...)
//   reboot         node=N                      power cycle: boot-up message, everything back to power-on values
//   die                                        the simulator process kills itself (SIGKILL)
// Parsing happens before start and throws FaultScriptError with one line naming the bad token.
#pragma once

#include <cstdint>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace tensorhap::rigsim {

enum class FaultKind : std::uint8_t {
  kHeartbeatStop,
  kPdoDrop,
  kPdoDelay,
  kEmcy,
  kDriveFault,
  kGarbage,
  kBusOff,
  kErrorPassive,
  kErrorActive,
  kReboot,
  kDie,
};

enum class PdoDirection : std::uint8_t { kTx, kRx, kBoth };

struct FaultEvent {
  double t_s = 0.0;
  FaultKind kind = FaultKind::kDie;
  std::uint8_t node = 0;  ///< 0: none given (bus-wide kinds, garbage on random ids)
  double duration_s = std::numeric_limits<double>::infinity();  ///< for=; drive-fault: 0 unless given
  double delay_s = 0.0;                                         ///< pdo-delay by=
  PdoDirection direction = PdoDirection::kTx;
  std::uint16_t code = 0;
  std::uint8_t error_register = 0x01;
  std::uint32_t count = 10;
  std::uint32_t seed = 1;
};

/// "fault script line 3: bad token 'nod=2' (expected node=, for=)".
class FaultScriptError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Parses one event; `where` prefixes messages ("--fault", "faults.txt:3"). Throws FaultScriptError.
FaultEvent parse_fault_line(std::string_view line, const std::string& where);
/// Parses a whole script (one event a line, comments, blank lines); events sorted by time (stable).
std::vector<FaultEvent> parse_fault_script(std::string_view text, const std::string& source);
/// Reads and parses a file. Throws FaultScriptError (also when it cannot be read).
std::vector<FaultEvent> load_fault_script(const std::filesystem::path& path);

/// "heartbeat-stop", ... (the script's spelling). RT-safe.
const char* to_string(FaultKind kind) noexcept;
/// The event as a script line (for logs; parse_fault_line() reads it back).
std::string describe(const FaultEvent& event);

}  // namespace tensorhap::rigsim
