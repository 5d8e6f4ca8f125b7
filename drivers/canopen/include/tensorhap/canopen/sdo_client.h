// SDO client (CiA 301 7.2.4), one transfer at a time: expedited and segmented download (write) and upload (read),
// abort in both directions, and a response timeout. The caller owns the data buffers and the CAN I/O: every method
// that has something to send fills `out` and says so in its return value. Time is an argument (microseconds).
//
// Used for start-up configuration, not in the cyclic exchange, but still RT-safe after construction: noexcept, no
// allocation, no blocking. Only the constructor validates and may throw.
#pragma once

#include <cstddef>
#include <cstdint>

#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::canopen {

/// SDO abort codes (CiA 301 7.2.4.3.17, table 22).
namespace sdo_abort {
inline constexpr std::uint32_t kToggleBit = 0x05030000;         ///< toggle bit not alternated
inline constexpr std::uint32_t kTimeout = 0x05040000;           ///< SDO protocol timed out
inline constexpr std::uint32_t kCommandSpecifier = 0x05040001;  ///< client/server command specifier not valid
inline constexpr std::uint32_t kOutOfMemory = 0x05040005;
inline constexpr std::uint32_t kUnsupportedAccess = 0x06010000;
inline constexpr std::uint32_t kWriteOnly = 0x06010001;  ///< attempt to read a write-only object
inline constexpr std::uint32_t kReadOnly = 0x06010002;   ///< attempt to write a read-only object
inline constexpr std::uint32_t kNoObject = 0x06020000;   ///< object does not exist in the dictionary
inline constexpr std::uint32_t kNotMappable = 0x06040041;
inline constexpr std::uint32_t kPdoLength = 0x06040042;  ///< mapped objects exceed the PDO length
inline constexpr std::uint32_t kParameterIncompatible = 0x06040043;
inline constexpr std::uint32_t kDeviceIncompatible = 0x06040047;
inline constexpr std::uint32_t kHardware = 0x06060000;
inline constexpr std::uint32_t kLengthMismatch = 0x06070010;  ///< data type / length does not match
inline constexpr std::uint32_t kLengthTooHigh = 0x06070012;
inline constexpr std::uint32_t kLengthTooLow = 0x06070013;
inline constexpr std::uint32_t kNoSubIndex = 0x06090011;
inline constexpr std::uint32_t kInvalidValue = 0x06090030;
inline constexpr std::uint32_t kValueTooHigh = 0x06090031;
inline constexpr std::uint32_t kValueTooLow = 0x06090032;
inline constexpr std::uint32_t kMaxLessThanMin = 0x06090036;
inline constexpr std::uint32_t kNoResource = 0x060A0023;
inline constexpr std::uint32_t kGeneral = 0x08000000;
inline constexpr std::uint32_t kCannotStore = 0x08000020;   ///< data cannot be transferred or stored
inline constexpr std::uint32_t kLocalControl = 0x08000021;  ///< ... because of local control
inline constexpr std::uint32_t kDeviceState = 0x08000022;   ///< ... because of the present device state
inline constexpr std::uint32_t kNoDictionary = 0x08000023;
inline constexpr std::uint32_t kNoData = 0x08000024;
}  // namespace sdo_abort

/// Short text for an abort code. RT-safe: a string literal, never null.
const char* sdo_abort_text(std::uint32_t code) noexcept;

/// What a call did. When it says "send", `out` holds the frame to send now.
enum class SdoEvent : std::uint8_t {
  kNone,         ///< nothing to do (frame not for this client, or no transfer running)
  kSend,         ///< transfer continues: send `out`
  kDone,         ///< transfer finished successfully (nothing to send)
  kServerAbort,  ///< the server aborted; code in result().abort_code (nothing to send)
  kClientAbort,  ///< protocol error or abort(): send `out` (an abort frame); code in result().abort_code
  kTimeout,      ///< no response in time: send `out` (abort 0x05040000)
  kBusy,         ///< start_*() while a transfer runs: refused, nothing sent
  kBadArgument,  ///< start_*() with an empty buffer / null pointer: refused, nothing sent
};

/// True for the events after which `out` must be sent.
constexpr bool must_send(SdoEvent e) noexcept {
  return e == SdoEvent::kSend || e == SdoEvent::kClientAbort || e == SdoEvent::kTimeout;
}

enum class SdoOutcome : std::uint8_t { kNone, kRunning, kOk, kServerAbort, kClientAbort, kTimeout };

struct SdoResult {
  SdoOutcome outcome = SdoOutcome::kNone;
  std::uint32_t abort_code = 0;  ///< for the three abort outcomes
  std::size_t bytes = 0;         ///< bytes transferred so far (upload: valid bytes in the caller's buffer)
};

struct SdoClientConfig {
  std::uint8_t node_id = 0;          ///< the server (drive), 1..127; requests go to 0x600+id, responses from 0x580+id
  std::int64_t timeout_us = 500000;  ///< per response, > 0
};

class SdoClient {
 public:
  /// Throws std::invalid_argument naming the bad field.
  explicit SdoClient(const SdoClientConfig& config);

  /// Write n bytes (n >= 1) to index:sub: expedited for n <= 4, segmented with size indicated otherwise. `data`
  /// must stay valid and unchanged until the transfer ends. Returns kSend (send `out`), kBusy or kBadArgument.
  SdoEvent start_download(std::uint16_t index, std::uint8_t sub, const std::uint8_t* data, std::size_t n,
                          std::int64_t now_us, CanFrame& out) noexcept;
  /// Read index:sub into buffer[0..capacity) (capacity >= 1); more data than capacity aborts with 0x05040005.
  /// `buffer` must stay valid until the transfer ends. Returns kSend, kBusy or kBadArgument.
  SdoEvent start_upload(std::uint16_t index, std::uint8_t sub, std::uint8_t* buffer, std::size_t capacity,
                        std::int64_t now_us, CanFrame& out) noexcept;

  /// Feed every received frame; only 0x580+node with 8 bytes is looked at.
  SdoEvent on_frame(const CanFrame& frame, std::int64_t now_us, CanFrame& out) noexcept;
  /// Call every tick: kTimeout once the server is silent for more than timeout_us after the last request.
  SdoEvent poll(std::int64_t now_us, CanFrame& out) noexcept;
  /// Abort the running transfer with `code` (kClientAbort, send `out`); kNone when nothing runs.
  SdoEvent abort(std::uint32_t code, CanFrame& out) noexcept;

  bool busy() const noexcept { return state_ != State::kIdle; }
  /// A transfer was started and has ended (successfully or not).
  bool done() const noexcept { return result_.outcome != SdoOutcome::kNone && result_.outcome != SdoOutcome::kRunning; }
  const SdoResult& result() const noexcept { return result_; }
  const SdoClientConfig& config() const noexcept { return config_; }

 private:
  enum class State : std::uint8_t { kIdle, kDownloadInitiate, kDownloadSegment, kUploadInitiate, kUploadSegment };

  SdoEvent fail(std::uint32_t code, SdoOutcome outcome, CanFrame& out) noexcept;
  SdoEvent finish_ok() noexcept;
  void build_download_segment(CanFrame& out) noexcept;
  SdoEvent on_download_initiate(const CanFrame& f, CanFrame& out) noexcept;
  SdoEvent on_download_segment(const CanFrame& f, CanFrame& out) noexcept;
  SdoEvent on_upload_initiate(const CanFrame& f, CanFrame& out) noexcept;
  SdoEvent on_upload_segment(const CanFrame& f, CanFrame& out) noexcept;
  bool same_object(const CanFrame& f) const noexcept;

  SdoClientConfig config_;
  State state_ = State::kIdle;
  SdoResult result_;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  const std::uint8_t* tx_data_ = nullptr;  // download source
  std::uint8_t* rx_data_ = nullptr;        // upload destination
  std::size_t size_ = 0;                   // download: total; upload: capacity
  std::size_t indicated_size_ = 0;         // upload: size the server announced (0: not indicated)
  bool size_indicated_ = false;
  std::uint8_t toggle_ = 0;  // 0x00 or 0x10, of the segment in flight
  bool last_segment_sent_ = false;
  std::int64_t request_us_ = 0;  // when the last request went out
};

}  // namespace tensorhap::canopen
