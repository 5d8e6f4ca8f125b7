// The gateway's wire format to the browser (docs/viz.md, "Wire format"): every LCM message of the four tensorhap
// channels is decoded once and re-encoded once, so that N browsers cost N socket writes and no extra encoding.
//   load_t, draw_t        -> a WebSocket text frame holding one JSON object ({"type":"load"|"draw", ...})
//   surface_rest_t        -> a binary frame "REST": JSON header + int32 node[], float32 position[], int32 triangle[]
//   surface_patch_t       -> a binary frame "DISP": JSON header + float32 displacement[]
// The arrays are little-endian and 4-byte aligned, so the page wraps them in typed arrays without parsing. 64-bit
// identifiers that may exceed 2^53 (generation, t_ns) are JSON strings; everything else is a JSON number.
// Not real-time (allocates); only the gateway links it.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace tensorhap::viz {

/// One message as it goes out on every WebSocket: the payload of one frame.
struct WireMessage {
  enum class Kind { kHello, kLoad, kRest, kDisp, kDraw };
  Kind kind = Kind::kDraw;
  bool binary = false;     ///< binary frame (REST, DISP) or text (JSON)
  std::string bytes;       ///< the frame payload
  std::string generation;  ///< (generation, load_seq): the load this message belongs to
  std::int32_t load_seq = 0;
  std::int32_t patch = -1;        ///< REST/DISP only
  std::size_t arrays_offset = 0;  ///< REST/DISP: where the arrays start in `bytes` (after the JSON header)
};
using MessagePtr = std::shared_ptr<const WireMessage>;

/// The channels the gateway subscribes to (msg/README.md).
inline constexpr std::string_view kChannelLoad = "TENSORHAP_LOAD";
inline constexpr std::string_view kChannelSurfaceRest = "TENSORHAP_SURFACE_REST";
inline constexpr std::string_view kChannelDraw = "TENSORHAP_DRAW";
inline constexpr std::string_view kChannelSurface = "TENSORHAP_SURFACE";

/// Decodes the LCM payload `data` of `channel` and encodes it for the browser. `gateway_utime` (wall clock, µs since
/// the epoch, when the gateway received it) is added to draw messages as "gw_utime" for latency measurements;
/// `replay` marks messages played from a log file (their utime is from the past). Returns nullopt for another
/// channel or a payload that does not decode (truncated, wrong type fingerprint, inconsistent array sizes).
std::optional<WireMessage> encode_lcm(std::string_view channel, const void* data, std::size_t size,
                                      std::int64_t gateway_utime, bool replay);

/// The first message each browser gets: what the gateway is connected to ({"type":"hello","source":"log"|"lcm",
/// "name": file or URL, "speed": ..., "loop": ...}).
WireMessage encode_hello(std::string_view source, std::string_view name, double speed, bool loop);

}  // namespace tensorhap::viz
