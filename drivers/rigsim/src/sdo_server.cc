#include "tensorhap/rigsim/sdo_server.h"

#include <limits>
#include <stdexcept>
#include <string>

#include "tensorhap/canopen/object_dictionary.h"
#include "tensorhap/canopen/sdo_client.h"

// Byte 0 of an SDO frame: bits 7..5 command specifier; for initiate: n in bits 3..2, e bit 1, s bit 0; for
// segments: t bit 4, n in bits 3..1, c bit 0 (CiA 301 7.2.4.3). Written from the specification; the master's
// SdoClient (drivers/canopen) is the peer the tests run it against.

namespace tensorhap::rigsim {
namespace {

using canopen::CanFrame;
namespace abort_code = canopen::sdo_abort;

constexpr std::uint8_t kCcsDownloadSegment = 0;
constexpr std::uint8_t kCcsInitiateDownload = 1;
constexpr std::uint8_t kCcsInitiateUpload = 2;
constexpr std::uint8_t kCcsUploadSegment = 3;
constexpr std::uint8_t kCsAbort = 4;
constexpr std::uint8_t kScsUploadSegment = 0x00;
constexpr std::uint8_t kScsDownloadSegment = 0x20;
constexpr std::uint8_t kScsInitiateUpload = 0x40;
constexpr std::uint8_t kScsInitiateDownload = 0x60;
constexpr std::uint8_t kScsAbort = 0x80;
constexpr std::uint8_t kToggle = 0x10;

}  // namespace

SdoServer::SdoServer(const SdoServerConfig& config) : config_(config) {
  if (!canopen::cob::valid_node_id(config.node_id))
    throw std::invalid_argument("SdoServerConfig.node_id must be 1..127, got " + std::to_string(config.node_id));
  if (config.timeout_ns <= 0)
    throw std::invalid_argument("SdoServerConfig.timeout_ns must be > 0, got " + std::to_string(config.timeout_ns));
}

CanFrame SdoServer::response(std::uint8_t b0) const noexcept {
  CanFrame f = canopen::make_frame(canopen::cob::sdo_tx(config_.node_id), 8);
  f.data[0] = b0;
  return f;
}

SdoServerEvent SdoServer::abort(std::uint16_t index, std::uint8_t sub, std::uint32_t code, CanFrame& out) noexcept {
  out = response(kScsAbort);
  canopen::put_u16(&out.data[1], index);
  out.data[3] = sub;
  canopen::put_u32(&out.data[4], code);
  state_ = State::kIdle;
  last_abort_ = code;
  ++aborts_sent_;
  return SdoServerEvent::kAbortSent;
}

SdoServerEvent SdoServer::on_frame(const CanFrame& f, std::int64_t now_ns, ObjectAccess& od, CanFrame& out) noexcept {
  if (f.id != canopen::cob::sdo_rx(config_.node_id) || f.len != 8) return SdoServerEvent::kNone;
  last_ns_ = now_ns;
  const auto ccs = static_cast<std::uint8_t>(f.data[0] >> 5);
  switch (ccs) {
    case kCcsInitiateDownload:
      return initiate_download(f, od, out);  // a new initiate replaces a running transfer
    case kCcsInitiateUpload:
      return initiate_upload(f, od, out);
    case kCcsDownloadSegment:
      if (state_ != State::kDownloading) return abort(index_, sub_, abort_code::kCommandSpecifier, out);
      return download_segment(f, od, out);
    case kCcsUploadSegment:
      if (state_ != State::kUploading) return abort(index_, sub_, abort_code::kCommandSpecifier, out);
      return upload_segment(f, out);
    case kCsAbort:
      if (state_ == State::kIdle) return SdoServerEvent::kNone;
      state_ = State::kIdle;
      return SdoServerEvent::kClientAbort;
    default:  // 5, 6 block transfers; 7 reserved
      return abort(canopen::get_u16(&f.data[1]), f.data[3], abort_code::kCommandSpecifier, out);
  }
}

SdoServerEvent SdoServer::initiate_download(const CanFrame& f, ObjectAccess& od, CanFrame& out) noexcept {
  state_ = State::kIdle;
  const std::uint8_t b0 = f.data[0];
  const std::uint16_t index = canopen::get_u16(&f.data[1]);
  const std::uint8_t sub = f.data[3];
  const bool expedited = (b0 & 0x02U) != 0;
  const bool size_given = (b0 & 0x01U) != 0;
  if (expedited) {
    // Size not indicated: the object's own length decides; pass 0 and let sdo_write see all 4 bytes.
    const std::size_t n = size_given ? 4U - ((b0 >> 2) & 0x03U) : 0U;
    if (const std::uint32_t code = od.sdo_check_download(index, sub, n)) return abort(index, sub, code, out);
    std::size_t len = n;
    if (!size_given) {
      std::uint8_t probe[kMaxValueBytes];
      std::size_t current = 0;
      len = od.sdo_read(index, sub, probe, sizeof probe, current) == 0 && current <= 4 ? current : 4;
    }
    if (const std::uint32_t code = od.sdo_write(index, sub, &f.data[4], len)) return abort(index, sub, code, out);
    out = response(kScsInitiateDownload);
    canopen::put_u16(&out.data[1], index);
    out.data[3] = sub;
    ++transfers_done_;
    return SdoServerEvent::kRespond;
  }
  const std::size_t indicated = size_given ? canopen::get_u32(&f.data[4]) : 0U;
  if (size_given && indicated > kMaxValueBytes) return abort(index, sub, abort_code::kLengthTooHigh, out);
  if (const std::uint32_t code = od.sdo_check_download(index, sub, indicated)) return abort(index, sub, code, out);
  state_ = State::kDownloading;
  index_ = index;
  sub_ = sub;
  size_ = indicated;
  position_ = 0;
  toggle_ = 0;
  out = response(kScsInitiateDownload);
  canopen::put_u16(&out.data[1], index);
  out.data[3] = sub;
  return SdoServerEvent::kRespond;
}

SdoServerEvent SdoServer::download_segment(const CanFrame& f, ObjectAccess& od, CanFrame& out) noexcept {
  const std::uint8_t b0 = f.data[0];
  if ((b0 & kToggle) != toggle_) return abort(index_, sub_, abort_code::kToggleBit, out);
  const std::size_t n = 7U - ((b0 >> 1) & 0x07U);
  if (position_ + n > kMaxValueBytes || (size_ != 0 && position_ + n > size_))
    return abort(index_, sub_, abort_code::kLengthTooHigh, out);
  for (std::size_t i = 0; i < n; ++i) buffer_[position_ + i] = f.data[1 + i];
  position_ += n;
  out = response(static_cast<std::uint8_t>(kScsDownloadSegment | toggle_));
  toggle_ ^= kToggle;
  if ((b0 & 0x01U) != 0) {  // last segment
    if (size_ != 0 && position_ != size_) return abort(index_, sub_, abort_code::kLengthTooLow, out);
    if (const std::uint32_t code = od.sdo_write(index_, sub_, buffer_, position_))
      return abort(index_, sub_, code, out);
    state_ = State::kIdle;
    ++transfers_done_;
  }
  return SdoServerEvent::kRespond;
}

SdoServerEvent SdoServer::initiate_upload(const CanFrame& f, ObjectAccess& od, CanFrame& out) noexcept {
  state_ = State::kIdle;
  const std::uint16_t index = canopen::get_u16(&f.data[1]);
  const std::uint8_t sub = f.data[3];
  std::size_t n = 0;
  if (const std::uint32_t code = od.sdo_read(index, sub, buffer_, sizeof buffer_, n))
    return abort(index, sub, code, out);
  if (n == 0) return abort(index, sub, abort_code::kNoData, out);
  if (n <= 4) {
    out = response(static_cast<std::uint8_t>(kScsInitiateUpload | ((4U - n) << 2) | 0x02U | 0x01U));
    canopen::put_u16(&out.data[1], index);
    out.data[3] = sub;
    for (std::size_t i = 0; i < n; ++i) out.data[4 + i] = buffer_[i];
    ++transfers_done_;
    return SdoServerEvent::kRespond;
  }
  state_ = State::kUploading;
  index_ = index;
  sub_ = sub;
  size_ = n;
  position_ = 0;
  toggle_ = 0;
  out = response(static_cast<std::uint8_t>(kScsInitiateUpload | 0x01U));
  canopen::put_u16(&out.data[1], index);
  out.data[3] = sub;
  canopen::put_u32(&out.data[4], static_cast<std::uint32_t>(n));
  return SdoServerEvent::kRespond;
}

SdoServerEvent SdoServer::upload_segment(const CanFrame& f, CanFrame& out) noexcept {
  if ((f.data[0] & kToggle) != toggle_) return abort(index_, sub_, abort_code::kToggleBit, out);
  const std::size_t left = size_ - position_;
  const std::size_t n = left < 7 ? left : 7;
  const bool last = n == left;
  out = response(static_cast<std::uint8_t>(kScsUploadSegment | toggle_ | ((7U - n) << 1) | (last ? 0x01U : 0U)));
  for (std::size_t i = 0; i < n; ++i) out.data[1 + i] = buffer_[position_ + i];
  position_ += n;
  toggle_ ^= kToggle;
  if (last) {
    state_ = State::kIdle;
    ++transfers_done_;
  }
  return SdoServerEvent::kRespond;
}

SdoServerEvent SdoServer::poll(std::int64_t now_ns, CanFrame& out) noexcept {
  if (state_ == State::kIdle || now_ns - last_ns_ <= config_.timeout_ns) return SdoServerEvent::kNone;
  return abort(index_, sub_, abort_code::kTimeout, out);
}

std::int64_t SdoServer::next_deadline_ns() const noexcept {
  return state_ == State::kIdle ? std::numeric_limits<std::int64_t>::max() : last_ns_ + config_.timeout_ns + 1;
}

}  // namespace tensorhap::rigsim
