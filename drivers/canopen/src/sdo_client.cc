#include "tensorhap/canopen/sdo_client.h"

#include <stdexcept>
#include <string>

#include "tensorhap/canopen/object_dictionary.h"

// Byte 0 of every SDO frame (CiA 301 7.2.4.3): bits 7..5 are the client / server command specifier (ccs / scs);
// the low bits depend on it:
//   initiate download / upload:  bits 3..2 n (bytes of 4 without data), bit 1 e (expedited), bit 0 s (size given)
//   segments:                    bit 4 t (toggle), bits 3..1 n (bytes of 7 without data), bit 0 c (last segment)
//   initiate responses, segment requests for upload, download segment responses: only t is used.
// Bytes 1..2 are the index (little-endian), byte 3 the sub-index, bytes 4..7 data / size / abort code.

namespace tensorhap::canopen {
namespace {

constexpr std::uint8_t kCcsDownloadSegment = 0x00;   // ccs 0
constexpr std::uint8_t kCcsInitiateDownload = 0x20;  // ccs 1
constexpr std::uint8_t kCcsInitiateUpload = 0x40;    // ccs 2
constexpr std::uint8_t kCcsUploadSegment = 0x60;     // ccs 3
constexpr std::uint8_t kCsAbort = 0x80;              // ccs / scs 4
constexpr std::uint8_t kScsUploadSegment = 0;
constexpr std::uint8_t kScsDownloadSegment = 1;
constexpr std::uint8_t kScsInitiateUpload = 2;
constexpr std::uint8_t kScsInitiateDownload = 3;
constexpr std::uint8_t kScsAbort = 4;
constexpr std::uint8_t kToggle = 0x10;
constexpr std::uint8_t kExpedited = 0x02;
constexpr std::uint8_t kSizeIndicated = 0x01;
constexpr std::uint8_t kLastSegment = 0x01;

CanFrame request(std::uint8_t node, std::uint8_t cs) noexcept {
  CanFrame f = make_frame(cob::sdo_rx(node), 8);
  f.data[0] = cs;
  return f;
}

void put_multiplexer(CanFrame& f, std::uint16_t index, std::uint8_t sub) noexcept {
  put_u16(&f.data[1], index);
  f.data[3] = sub;
}

}  // namespace

const char* sdo_abort_text(std::uint32_t code) noexcept {
  switch (code) {
    case sdo_abort::kToggleBit:
      return "toggle bit not alternated";
    case sdo_abort::kTimeout:
      return "SDO protocol timed out";
    case sdo_abort::kCommandSpecifier:
      return "command specifier not valid or unknown";
    case 0x05040002:
      return "invalid block size";
    case 0x05040003:
      return "invalid sequence number";
    case 0x05040004:
      return "CRC error";
    case sdo_abort::kOutOfMemory:
      return "out of memory";
    case sdo_abort::kUnsupportedAccess:
      return "unsupported access to an object";
    case sdo_abort::kWriteOnly:
      return "attempt to read a write only object";
    case sdo_abort::kReadOnly:
      return "attempt to write a read only object";
    case sdo_abort::kNoObject:
      return "object does not exist in the object dictionary";
    case sdo_abort::kNotMappable:
      return "object cannot be mapped to the PDO";
    case sdo_abort::kPdoLength:
      return "number and length of objects to be mapped exceed PDO length";
    case sdo_abort::kParameterIncompatible:
      return "general parameter incompatibility";
    case sdo_abort::kDeviceIncompatible:
      return "general internal incompatibility in the device";
    case sdo_abort::kHardware:
      return "access failed due to a hardware error";
    case sdo_abort::kLengthMismatch:
      return "data type does not match, length does not match";
    case sdo_abort::kLengthTooHigh:
      return "data type does not match, length too high";
    case sdo_abort::kLengthTooLow:
      return "data type does not match, length too low";
    case sdo_abort::kNoSubIndex:
      return "sub-index does not exist";
    case sdo_abort::kInvalidValue:
      return "invalid value for parameter";
    case sdo_abort::kValueTooHigh:
      return "value of parameter written too high";
    case sdo_abort::kValueTooLow:
      return "value of parameter written too low";
    case sdo_abort::kMaxLessThanMin:
      return "maximum value is less than minimum value";
    case sdo_abort::kNoResource:
      return "resource not available: SDO connection";
    case sdo_abort::kGeneral:
      return "general error";
    case sdo_abort::kCannotStore:
      return "data cannot be transferred or stored to the application";
    case sdo_abort::kLocalControl:
      return "data cannot be transferred or stored because of local control";
    case sdo_abort::kDeviceState:
      return "data cannot be transferred or stored because of the device state";
    case sdo_abort::kNoDictionary:
      return "object dictionary not present or its generation failed";
    case sdo_abort::kNoData:
      return "no data available";
    default:
      return "unknown abort code";
  }
}

SdoClient::SdoClient(const SdoClientConfig& config) : config_(config) {
  if (!cob::valid_node_id(config.node_id))
    throw std::invalid_argument("SdoClientConfig.node_id must be 1..127, got " + std::to_string(config.node_id));
  if (config.timeout_us <= 0)
    throw std::invalid_argument("SdoClientConfig.timeout_us must be > 0, got " + std::to_string(config.timeout_us));
}

SdoEvent SdoClient::start_download(std::uint16_t index, std::uint8_t sub, const std::uint8_t* data, std::size_t n,
                                   std::int64_t now_us, CanFrame& out) noexcept {
  if (busy()) return SdoEvent::kBusy;
  if (data == nullptr || n == 0 || n > 0xFFFFFFFFU) return SdoEvent::kBadArgument;
  index_ = index;
  sub_ = sub;
  tx_data_ = data;
  rx_data_ = nullptr;
  size_ = n;
  toggle_ = 0;
  last_segment_sent_ = false;
  result_ = SdoResult{SdoOutcome::kRunning, 0, 0};
  out = request(config_.node_id, kCcsInitiateDownload | kSizeIndicated);
  put_multiplexer(out, index, sub);
  if (n <= 4) {
    out.data[0] |= static_cast<std::uint8_t>(kExpedited | ((4 - n) << 2));
    for (std::size_t i = 0; i < n; ++i) out.data[4 + i] = data[i];
    result_.bytes = n;
  } else {
    put_u32(&out.data[4], static_cast<std::uint32_t>(n));
  }
  state_ = State::kDownloadInitiate;
  request_us_ = now_us;
  return SdoEvent::kSend;
}

SdoEvent SdoClient::start_upload(std::uint16_t index, std::uint8_t sub, std::uint8_t* buffer, std::size_t capacity,
                                 std::int64_t now_us, CanFrame& out) noexcept {
  if (busy()) return SdoEvent::kBusy;
  if (buffer == nullptr || capacity == 0) return SdoEvent::kBadArgument;
  index_ = index;
  sub_ = sub;
  tx_data_ = nullptr;
  rx_data_ = buffer;
  size_ = capacity;
  indicated_size_ = 0;
  size_indicated_ = false;
  toggle_ = 0;
  result_ = SdoResult{SdoOutcome::kRunning, 0, 0};
  out = request(config_.node_id, kCcsInitiateUpload);
  put_multiplexer(out, index, sub);
  state_ = State::kUploadInitiate;
  request_us_ = now_us;
  return SdoEvent::kSend;
}

SdoEvent SdoClient::on_frame(const CanFrame& frame, std::int64_t now_us, CanFrame& out) noexcept {
  if (frame.id != cob::sdo_tx(config_.node_id) || frame.len != 8 || state_ == State::kIdle) return SdoEvent::kNone;
  const auto scs = static_cast<std::uint8_t>(frame.data[0] >> 5);
  if (scs == kScsAbort) {
    state_ = State::kIdle;
    result_.outcome = SdoOutcome::kServerAbort;
    result_.abort_code = get_u32(&frame.data[4]);
    return SdoEvent::kServerAbort;
  }
  SdoEvent e = SdoEvent::kNone;
  switch (state_) {
    case State::kDownloadInitiate:
      e = scs == kScsInitiateDownload ? on_download_initiate(frame, out)
                                      : fail(sdo_abort::kCommandSpecifier, SdoOutcome::kClientAbort, out);
      break;
    case State::kDownloadSegment:
      e = scs == kScsDownloadSegment ? on_download_segment(frame, out)
                                     : fail(sdo_abort::kCommandSpecifier, SdoOutcome::kClientAbort, out);
      break;
    case State::kUploadInitiate:
      e = scs == kScsInitiateUpload ? on_upload_initiate(frame, out)
                                    : fail(sdo_abort::kCommandSpecifier, SdoOutcome::kClientAbort, out);
      break;
    case State::kUploadSegment:
      e = scs == kScsUploadSegment ? on_upload_segment(frame, out)
                                   : fail(sdo_abort::kCommandSpecifier, SdoOutcome::kClientAbort, out);
      break;
    case State::kIdle:
      break;
  }
  if (e == SdoEvent::kSend) request_us_ = now_us;
  return e;
}

SdoEvent SdoClient::poll(std::int64_t now_us, CanFrame& out) noexcept {
  if (state_ == State::kIdle) return SdoEvent::kNone;
  if (now_us - request_us_ > config_.timeout_us) return fail(sdo_abort::kTimeout, SdoOutcome::kTimeout, out);
  return SdoEvent::kNone;
}

SdoEvent SdoClient::abort(std::uint32_t code, CanFrame& out) noexcept {
  if (state_ == State::kIdle) return SdoEvent::kNone;
  return fail(code, SdoOutcome::kClientAbort, out);
}

SdoEvent SdoClient::fail(std::uint32_t code, SdoOutcome outcome, CanFrame& out) noexcept {
  out = request(config_.node_id, kCsAbort);
  put_multiplexer(out, index_, sub_);
  put_u32(&out.data[4], code);
  state_ = State::kIdle;
  result_.outcome = outcome;
  result_.abort_code = code;
  return outcome == SdoOutcome::kTimeout ? SdoEvent::kTimeout : SdoEvent::kClientAbort;
}

SdoEvent SdoClient::finish_ok() noexcept {
  state_ = State::kIdle;
  result_.outcome = SdoOutcome::kOk;
  return SdoEvent::kDone;
}

bool SdoClient::same_object(const CanFrame& f) const noexcept {
  return get_u16(&f.data[1]) == index_ && f.data[3] == sub_;
}

void SdoClient::build_download_segment(CanFrame& out) noexcept {
  const std::size_t left = size_ - result_.bytes;
  const std::size_t count = left < 7 ? left : 7;
  last_segment_sent_ = count == left;
  out = request(config_.node_id, static_cast<std::uint8_t>(kCcsDownloadSegment | toggle_ | ((7 - count) << 1) |
                                                           (last_segment_sent_ ? kLastSegment : 0)));
  for (std::size_t i = 0; i < count; ++i) out.data[1 + i] = tx_data_[result_.bytes + i];
  result_.bytes += count;
}

SdoEvent SdoClient::on_download_initiate(const CanFrame& f, CanFrame& out) noexcept {
  if (!same_object(f)) return fail(sdo_abort::kParameterIncompatible, SdoOutcome::kClientAbort, out);
  if (size_ <= 4) return finish_ok();
  state_ = State::kDownloadSegment;
  toggle_ = 0;
  build_download_segment(out);
  return SdoEvent::kSend;
}

SdoEvent SdoClient::on_download_segment(const CanFrame& f, CanFrame& out) noexcept {
  if ((f.data[0] & kToggle) != toggle_) return fail(sdo_abort::kToggleBit, SdoOutcome::kClientAbort, out);
  if (last_segment_sent_) return finish_ok();
  toggle_ ^= kToggle;
  build_download_segment(out);
  return SdoEvent::kSend;
}

SdoEvent SdoClient::on_upload_initiate(const CanFrame& f, CanFrame& out) noexcept {
  if (!same_object(f)) return fail(sdo_abort::kParameterIncompatible, SdoOutcome::kClientAbort, out);
  const std::uint8_t b0 = f.data[0];
  const bool size_given = (b0 & kSizeIndicated) != 0;
  if ((b0 & kExpedited) != 0) {
    std::size_t count = 4;
    if (size_given) {
      count = 4 - ((b0 >> 2) & 0x03U);
      if (count > size_) return fail(sdo_abort::kOutOfMemory, SdoOutcome::kClientAbort, out);
    } else if (count > size_) {
      count = size_;  // size not indicated: the caller's buffer says how much of the 4 bytes it wants
    }
    for (std::size_t i = 0; i < count; ++i) rx_data_[i] = f.data[4 + i];
    result_.bytes = count;
    return finish_ok();
  }
  size_indicated_ = size_given;
  if (size_given) {
    indicated_size_ = get_u32(&f.data[4]);
    if (indicated_size_ > size_) return fail(sdo_abort::kOutOfMemory, SdoOutcome::kClientAbort, out);
  }
  state_ = State::kUploadSegment;
  toggle_ = 0;
  out = request(config_.node_id, kCcsUploadSegment | toggle_);
  return SdoEvent::kSend;
}

SdoEvent SdoClient::on_upload_segment(const CanFrame& f, CanFrame& out) noexcept {
  const std::uint8_t b0 = f.data[0];
  if ((b0 & kToggle) != toggle_) return fail(sdo_abort::kToggleBit, SdoOutcome::kClientAbort, out);
  const std::size_t count = 7 - ((b0 >> 1) & 0x07U);
  const std::size_t total = result_.bytes + count;
  if (size_indicated_ && total > indicated_size_) return fail(sdo_abort::kLengthTooHigh, SdoOutcome::kClientAbort, out);
  if (total > size_) return fail(sdo_abort::kOutOfMemory, SdoOutcome::kClientAbort, out);
  for (std::size_t i = 0; i < count; ++i) rx_data_[result_.bytes + i] = f.data[1 + i];
  result_.bytes = total;
  if ((b0 & kLastSegment) != 0) {
    if (size_indicated_ && total != indicated_size_)
      return fail(sdo_abort::kLengthTooLow, SdoOutcome::kClientAbort, out);
    return finish_ok();
  }
  toggle_ ^= kToggle;
  out = request(config_.node_id, kCcsUploadSegment | toggle_);
  return SdoEvent::kSend;
}

}  // namespace tensorhap::canopen
