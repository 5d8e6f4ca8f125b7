// SDO server (CiA 301 7.2.4), the drive's side of canopen::SdoClient: expedited and segmented download and upload,
// one transfer at a time, aborts in both directions, a timeout between segments. The object dictionary is behind
// ObjectAccess, so the protocol is tested apart from any object's meaning. Requests arrive on 0x600 + node,
// responses leave on 0x580 + node. Time is an argument (ns). RT-safe after construction: noexcept, no allocation.
//
// Not supported (aborted with 0x05040001, "command specifier not valid"): block transfers (ccs 5 and 6).
#pragma once

#include <cstddef>
#include <cstdint>

#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::rigsim {

/// The object dictionary as the SDO server sees it. Every method returns 0 or an SDO abort code
/// (canopen::sdo_abort). Implementations must be RT-safe.
class ObjectAccess {
 public:
  virtual ~ObjectAccess() = default;
  /// Copies the value of index:sub into out[0..capacity) and sets n to its length in bytes.
  virtual std::uint32_t sdo_read(std::uint16_t index, std::uint8_t sub, std::uint8_t* out, std::size_t capacity,
                                 std::size_t& n) noexcept = 0;
  /// Whether a download of n bytes (0: size not indicated) may start: the object exists, is writable, and n
  /// fits. Checked at the initiate request, so a segmented transfer fails before its first segment.
  virtual std::uint32_t sdo_check_download(std::uint16_t index, std::uint8_t sub, std::size_t n) noexcept = 0;
  /// Writes the value (n bytes): checks length and range, stores, applies the side effects.
  virtual std::uint32_t sdo_write(std::uint16_t index, std::uint8_t sub, const std::uint8_t* data,
                                  std::size_t n) noexcept = 0;
};

struct SdoServerConfig {
  std::uint8_t node_id = 0;                 ///< 1..127
  std::int64_t timeout_ns = 1'000'000'000;  ///< between the frames of a segmented transfer, > 0
};

enum class SdoServerEvent : std::uint8_t {
  kNone,         ///< not an SDO request for this node (or a client abort: the transfer just ends)
  kRespond,      ///< send `out`
  kAbortSent,    ///< the server aborts: send `out` (abort code in last_abort())
  kClientAbort,  ///< the client aborted the running transfer: nothing to send
};

class SdoServer {
 public:
  /// Largest value transferred (bytes); longer downloads abort with 0x06070012.
  static constexpr std::size_t kMaxValueBytes = 64;

  /// Throws std::invalid_argument naming the bad field.
  explicit SdoServer(const SdoServerConfig& config);

  /// Feed every frame; only 0x600 + node is handled. A request with a length other than 8 is ignored. RT-safe.
  SdoServerEvent on_frame(const canopen::CanFrame& frame, std::int64_t now_ns, ObjectAccess& od,
                          canopen::CanFrame& out) noexcept;
  /// Aborts a segmented transfer when the client has been silent longer than timeout_ns. RT-safe.
  SdoServerEvent poll(std::int64_t now_ns, canopen::CanFrame& out) noexcept;
  /// Drops any running transfer without a frame (NMT reset / stop). RT-safe.
  void reset() noexcept { state_ = State::kIdle; }

  bool busy() const noexcept { return state_ != State::kIdle; }
  /// When poll() must run next for the timeout (INT64_MAX: no transfer running).
  std::int64_t next_deadline_ns() const noexcept;
  std::uint32_t last_abort() const noexcept { return last_abort_; }
  std::uint32_t aborts_sent() const noexcept { return aborts_sent_; }
  std::uint32_t transfers_done() const noexcept { return transfers_done_; }
  const SdoServerConfig& config() const noexcept { return config_; }

 private:
  enum class State : std::uint8_t { kIdle, kDownloading, kUploading };

  SdoServerEvent abort(std::uint16_t index, std::uint8_t sub, std::uint32_t code, canopen::CanFrame& out) noexcept;
  SdoServerEvent initiate_download(const canopen::CanFrame& f, ObjectAccess& od, canopen::CanFrame& out) noexcept;
  SdoServerEvent download_segment(const canopen::CanFrame& f, ObjectAccess& od, canopen::CanFrame& out) noexcept;
  SdoServerEvent initiate_upload(const canopen::CanFrame& f, ObjectAccess& od, canopen::CanFrame& out) noexcept;
  SdoServerEvent upload_segment(const canopen::CanFrame& f, canopen::CanFrame& out) noexcept;
  canopen::CanFrame response(std::uint8_t b0) const noexcept;

  SdoServerConfig config_;
  State state_ = State::kIdle;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  std::uint8_t toggle_ = 0;  // expected toggle of the next segment request (0x00 / 0x10)
  std::uint8_t buffer_[kMaxValueBytes] = {};
  std::size_t size_ = 0;      // upload: value length; download: indicated size (0: not indicated)
  std::size_t position_ = 0;  // bytes transferred so far
  std::int64_t last_ns_ = 0;  // last request of the running transfer
  std::uint32_t last_abort_ = 0;
  std::uint32_t aborts_sent_ = 0;
  std::uint32_t transfers_done_ = 0;
};

}  // namespace tensorhap::rigsim
