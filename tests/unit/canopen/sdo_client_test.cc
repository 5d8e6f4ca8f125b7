// SDO client against an in-test fake SDO server (CiA 301 7.2.4), with exact request bytes checked by hand and
// injected protocol faults: toggle errors, wrong command specifiers, server aborts, silence, oversize data.
#include "tensorhap/canopen/sdo_client.h"

#include <gtest/gtest.h>

#include <array>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "malloc_guard.h"
#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::canopen {
namespace {

constexpr std::uint8_t kNode = 0x0C;
constexpr std::int64_t kTimeoutUs = 20000;

using Bytes = std::array<std::uint8_t, 8>;

Bytes bytes_of(const CanFrame& f) {
  Bytes b{};
  std::memcpy(b.data(), f.data, 8);
  return b;
}

// A minimal SDO server, written from CiA 301 independently of the client, with fault injection.
class FakeServer {
 public:
  std::map<std::pair<std::uint16_t, std::uint8_t>, std::vector<std::uint8_t>> od;
  // Fault injection, by 0-based segment number within the transfer (-1: off).
  int abort_at_segment = -1;
  std::uint32_t abort_code = sdo_abort::kDeviceState;
  int bad_toggle_at_segment = -1;
  int wrong_scs_at_segment = -1;
  int silent_at_segment = -1;
  bool wrong_scs_on_initiate = false;
  bool wrong_index_on_initiate = false;
  bool indicate_size = true;
  bool expedited = true;       // expedited upload for <= 4 bytes
  int extra_upload_bytes = 0;  // send this many bytes more than indicated (negative: fewer)
  // Observations.
  int segments = 0;
  std::uint32_t last_client_abort = 0;
  int client_aborts = 0;

  // Returns whether it answers; fills resp.
  bool handle(const CanFrame& req, CanFrame& resp) {
    if (req.id != 0x600U + kNode || req.len != 8) return false;
    const std::uint8_t b0 = req.data[0];
    resp = make_frame(0x580U + kNode, 8);
    switch (b0 >> 5) {
      case 1: {  // initiate download
        key_ = {get_u16(&req.data[1]), req.data[3]};
        segments = 0;
        toggle_ = 0;
        if (b0 & 0x02) {
          const std::size_t n = (b0 & 0x01) ? 4 - ((b0 >> 2) & 3) : 4;
          od[key_].assign(req.data + 4, req.data + 4 + n);
        } else {
          buffer_.clear();
          expected_ = (b0 & 0x01) ? get_u32(&req.data[4]) : 0;
        }
        return initiate_reply(resp, 0x60);
      }
      case 0: {  // download segment
        if (segment_fault(resp)) return resp.id != 0;
        if ((b0 & 0x10) != toggle_) return abort(resp, sdo_abort::kToggleBit);
        const std::size_t n = 7 - ((b0 >> 1) & 7);
        buffer_.insert(buffer_.end(), req.data + 1, req.data + 1 + n);
        if (b0 & 0x01) {
          if (expected_ != 0 && buffer_.size() != expected_) return abort(resp, sdo_abort::kLengthMismatch);
          od[key_] = buffer_;
        }
        resp.data[0] = static_cast<std::uint8_t>(0x20 | toggle_);
        finish_segment(resp);
        return true;
      }
      case 2: {  // initiate upload
        key_ = {get_u16(&req.data[1]), req.data[3]};
        segments = 0;
        toggle_ = 0;
        const auto it = od.find(key_);
        if (it == od.end()) return abort(resp, sdo_abort::kNoObject);
        upload_ = it->second;
        pos_ = 0;
        if (expedited && upload_.size() <= 4) {
          std::uint8_t cs = 0x42;
          if (indicate_size) cs |= static_cast<std::uint8_t>(0x01 | ((4 - upload_.size()) << 2));
          std::memcpy(resp.data + 4, upload_.data(), upload_.size());
          return initiate_reply(resp, cs);
        }
        initiate_reply(resp, indicate_size ? 0x41 : 0x40);
        if (indicate_size) put_u32(&resp.data[4], static_cast<std::uint32_t>(upload_.size()));
        upload_.resize(static_cast<std::size_t>(static_cast<long>(upload_.size()) + extra_upload_bytes), 0xAA);
        return true;
      }
      case 3: {  // upload segment
        if (segment_fault(resp)) return resp.id != 0;
        if ((b0 & 0x10) != toggle_) return abort(resp, sdo_abort::kToggleBit);
        const std::size_t left = upload_.size() - pos_;
        const std::size_t n = left < 7 ? left : 7;
        const bool last = n == left;
        resp.data[0] = static_cast<std::uint8_t>(toggle_ | ((7 - n) << 1) | (last ? 1 : 0));
        std::memcpy(resp.data + 1, upload_.data() + pos_, n);
        pos_ += n;
        finish_segment(resp);
        return true;
      }
      case 4:  // abort from the client: no answer
        last_client_abort = get_u32(&req.data[4]);
        ++client_aborts;
        return false;
      default:
        return abort(resp, sdo_abort::kCommandSpecifier);
    }
  }

 private:
  bool initiate_reply(CanFrame& resp, std::uint8_t cs) {
    resp.data[0] = wrong_scs_on_initiate ? static_cast<std::uint8_t>(cs ^ 0x20) : cs;  // 0x60 <-> 0x40
    put_u16(&resp.data[1], wrong_index_on_initiate ? static_cast<std::uint16_t>(key_.first + 1) : key_.first);
    resp.data[3] = key_.second;
    return true;
  }
  bool abort(CanFrame& resp, std::uint32_t code) {
    resp.data[0] = 0x80;
    put_u16(&resp.data[1], key_.first);
    resp.data[3] = key_.second;
    put_u32(&resp.data[4], code);
    return true;
  }
  // Injected faults that replace the whole answer; resp.id == 0 means "say nothing".
  bool segment_fault(CanFrame& resp) {
    if (segments == abort_at_segment) return abort(resp, abort_code);
    if (segments == silent_at_segment) {
      resp.id = 0;
      return true;
    }
    return false;
  }
  void finish_segment(CanFrame& resp) {
    if (segments == bad_toggle_at_segment) resp.data[0] ^= 0x10;
    if (segments == wrong_scs_at_segment) resp.data[0] ^= 0x60;  // scs 0 <-> 3, 1 <-> 2
    ++segments;
    toggle_ ^= 0x10;
  }

  std::pair<std::uint16_t, std::uint8_t> key_{};
  std::vector<std::uint8_t> buffer_, upload_;
  std::size_t expected_ = 0, pos_ = 0;
  std::uint8_t toggle_ = 0;
};

struct Transcript {
  SdoEvent last = SdoEvent::kNone;
  std::vector<Bytes> requests;  // every frame the client sent, in order
};

// Shuttles frames between client and server until the client has nothing more to send or the server is silent.
Transcript pump(SdoClient& client, FakeServer& server, CanFrame first, std::int64_t now_us = 0) {
  Transcript run;
  CanFrame req = first;
  for (int i = 0; i < 1000; ++i) {
    run.requests.push_back(bytes_of(req));
    CanFrame resp{};
    if (!server.handle(req, resp)) return run;
    CanFrame out{};
    run.last = client.on_frame(resp, now_us, out);
    if (!must_send(run.last)) return run;
    req = out;
    if (run.last != SdoEvent::kSend) {  // an abort: deliver it, then stop
      run.requests.push_back(bytes_of(req));
      server.handle(req, resp);
      return run;
    }
  }
  ADD_FAILURE() << "transfer did not end";
  return run;
}

std::vector<std::uint8_t> pattern(std::size_t n) {
  std::vector<std::uint8_t> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = static_cast<std::uint8_t>(0xA0 + i);
  return v;
}

SdoClient client() { return SdoClient({kNode, kTimeoutUs}); }

TEST(SdoClient, ConfigIsValidated) {
  try {
    SdoClient c({0, kTimeoutUs});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("SdoClientConfig.node_id"), std::string::npos) << e.what();
  }
  try {
    SdoClient c({kNode, 0});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("SdoClientConfig.timeout_us"), std::string::npos) << e.what();
  }
}

TEST(SdoClient, ExpeditedDownloadRequestBytes) {
  // CiA 301 7.2.4.3.3 initiate SDO download: ccs=1 (0x20) | n<<2 (unused of 4) | e=1 (0x02) | s=1 (0x01);
  // index little-endian in bytes 1..2, sub-index in byte 3, data in 4..7. Sent to 0x600 + node.
  SdoClient c = client();
  CanFrame out{};
  const std::uint8_t u8[] = {10};
  ASSERT_EQ(c.start_download(0x6060, 0x00, u8, 1, 0, out), SdoEvent::kSend);
  EXPECT_EQ(out.id, 0x60CU);
  EXPECT_EQ(out.len, 8);
  EXPECT_EQ(bytes_of(out), (Bytes{0x2F, 0x60, 0x60, 0x00, 0x0A, 0, 0, 0}));  // n=3
  ASSERT_EQ(c.abort(sdo_abort::kGeneral, out), SdoEvent::kClientAbort);

  const std::uint8_t u16[] = {0x64, 0x00};  // 0x1017 = 100 ms
  ASSERT_EQ(c.start_download(0x1017, 0x00, u16, 2, 0, out), SdoEvent::kSend);
  EXPECT_EQ(bytes_of(out), (Bytes{0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}));  // n=2
  c.abort(sdo_abort::kGeneral, out);

  const std::uint8_t u24[] = {1, 2, 3};
  ASSERT_EQ(c.start_download(0x2000, 0x05, u24, 3, 0, out), SdoEvent::kSend);
  EXPECT_EQ(bytes_of(out), (Bytes{0x27, 0x00, 0x20, 0x05, 1, 2, 3, 0}));  // n=1
  c.abort(sdo_abort::kGeneral, out);

  const std::uint8_t u32[] = {0x64, 0x00, 0x7F, 0x00};  // 0x1016:1 = node 0x7F, 100 ms
  ASSERT_EQ(c.start_download(0x1016, 0x01, u32, 4, 0, out), SdoEvent::kSend);
  EXPECT_EQ(bytes_of(out), (Bytes{0x23, 0x16, 0x10, 0x01, 0x64, 0x00, 0x7F, 0x00}));  // n=0
}

TEST(SdoClient, ExpeditedDownloadCompletesOnResponse) {
  SdoClient c = client();
  FakeServer s;
  const std::uint8_t v[] = {0xE8, 0x03};
  CanFrame out{};
  ASSERT_EQ(c.start_download(od::kMaxTorque, 0, v, 2, 0, out), SdoEvent::kSend);
  const Transcript r = pump(c, s, out);
  EXPECT_EQ(r.last, SdoEvent::kDone);
  EXPECT_EQ(r.requests.size(), 1U);
  EXPECT_TRUE(c.done());
  EXPECT_FALSE(c.busy());
  EXPECT_EQ(c.result().outcome, SdoOutcome::kOk);
  EXPECT_EQ(c.result().bytes, 2U);
  EXPECT_EQ((s.od[{0x6072, 0}]), (std::vector<std::uint8_t>{0xE8, 0x03}));
}

TEST(SdoClient, ExpeditedUploadRequestAndResponse) {
  SdoClient c = client();
  std::uint8_t buf[4] = {};
  CanFrame out{};
  ASSERT_EQ(c.start_upload(0x6041, 0x00, buf, sizeof buf, 0, out), SdoEvent::kSend);
  // CiA 301 7.2.4.3.6 initiate SDO upload request: ccs=2 (0x40), rest of byte 0 and bytes 4..7 reserved (0).
  EXPECT_EQ(bytes_of(out), (Bytes{0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0}));
  // Response scs=2 | n=2 | e | s = 0x4B: two data bytes.
  CanFrame resp = make_frame(0x58C, 8);
  const Bytes rb{0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0xFF, 0xFF};
  std::memcpy(resp.data, rb.data(), 8);
  EXPECT_EQ(c.on_frame(resp, 10, out), SdoEvent::kDone);
  EXPECT_EQ(c.result().bytes, 2U);
  EXPECT_EQ(get_u16(buf), 0x0237);
}

TEST(SdoClient, ExpeditedUploadWithoutSizeFillsTheBuffer) {
  SdoClient c = client();
  FakeServer s;
  s.od[{0x6061, 0}] = {0x0A, 0, 0, 0};
  s.indicate_size = false;  // 0x42: e=1, s=0 -> 4 bytes, the caller's buffer says how many it wants
  std::uint8_t buf[1] = {};
  CanFrame out{};
  c.start_upload(0x6061, 0, buf, 1, 0, out);
  EXPECT_EQ(pump(c, s, out).last, SdoEvent::kDone);
  EXPECT_EQ(c.result().bytes, 1U);
  EXPECT_EQ(buf[0], 0x0A);
}

TEST(SdoClient, SegmentedDownloadFrames) {
  SdoClient c = client();
  FakeServer s;
  const std::vector<std::uint8_t> data = pattern(20);
  CanFrame out{};
  ASSERT_EQ(c.start_download(0x2100, 0x02, data.data(), data.size(), 0, out), SdoEvent::kSend);
  const Transcript r = pump(c, s, out);
  ASSERT_EQ(r.last, SdoEvent::kDone);
  ASSERT_EQ(r.requests.size(), 4U);
  // Initiate, segmented with size indicated: ccs=1, e=0, s=1 -> 0x21; bytes 4..7 = size 20 (u32 LE).
  EXPECT_EQ(r.requests[0], (Bytes{0x21, 0x00, 0x21, 0x02, 20, 0, 0, 0}));
  // CiA 301 7.2.4.3.4 download segment: ccs=0, t (bit 4) alternates from 0, n<<1 = unused of 7, c (bit 0) = last.
  EXPECT_EQ(r.requests[1], (Bytes{0x00, 0xA0, 0xA1, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6}));
  EXPECT_EQ(r.requests[2], (Bytes{0x10, 0xA7, 0xA8, 0xA9, 0xAA, 0xAB, 0xAC, 0xAD}));
  EXPECT_EQ(r.requests[3], (Bytes{0x03, 0xAE, 0xAF, 0xB0, 0xB1, 0xB2, 0xB3, 0x00}));  // t=0, n=1, c=1
  EXPECT_EQ((s.od[{0x2100, 2}]), data);
  EXPECT_EQ(c.result().bytes, 20U);
}

TEST(SdoClient, SegmentedDownloadOfExactlySevenAndFiveBytes) {
  for (std::size_t n : {std::size_t{5}, std::size_t{7}, std::size_t{14}, std::size_t{15}}) {
    SdoClient c = client();
    FakeServer s;
    const std::vector<std::uint8_t> data = pattern(n);
    CanFrame out{};
    c.start_download(0x2001, 0, data.data(), n, 0, out);
    const Transcript r = pump(c, s, out);
    ASSERT_EQ(r.last, SdoEvent::kDone) << n;
    EXPECT_EQ(r.requests.size(), 1 + (n + 6) / 7) << n;
    EXPECT_EQ(r.requests.back()[0] & 0x01, 1) << n;  // c=1 only on the last
    EXPECT_EQ((s.od[{0x2001, 0}]), data) << n;
  }
  // 7 bytes: one segment, t=0, n=0, c=1.
  SdoClient c = client();
  FakeServer s;
  const std::vector<std::uint8_t> data = pattern(7);
  CanFrame out{};
  c.start_download(0x2001, 0, data.data(), 7, 0, out);
  EXPECT_EQ(pump(c, s, out).requests[1][0], 0x01);
}

TEST(SdoClient, SegmentedUploadWithAndWithoutSize) {
  for (bool indicate : {true, false}) {
    SdoClient c = client();
    FakeServer s;
    s.indicate_size = indicate;
    const std::vector<std::uint8_t> data = pattern(20);
    s.od[{0x1008, 0}] = data;  // manufacturer device name
    std::uint8_t buf[32] = {};
    CanFrame out{};
    c.start_upload(0x1008, 0, buf, sizeof buf, 0, out);
    const Transcript r = pump(c, s, out);
    ASSERT_EQ(r.last, SdoEvent::kDone) << indicate;
    ASSERT_EQ(r.requests.size(), 4U);
    // CiA 301 7.2.4.3.7 upload segment request: ccs=3 (0x60) | t<<4, toggling from 0.
    EXPECT_EQ(r.requests[1], (Bytes{0x60, 0, 0, 0, 0, 0, 0, 0}));
    EXPECT_EQ(r.requests[2], (Bytes{0x70, 0, 0, 0, 0, 0, 0, 0}));
    EXPECT_EQ(r.requests[3], (Bytes{0x60, 0, 0, 0, 0, 0, 0, 0}));
    EXPECT_EQ(c.result().bytes, 20U);
    EXPECT_EQ(std::vector<std::uint8_t>(buf, buf + 20), data);
  }
}

TEST(SdoClient, SegmentedUploadOfFourBytesWhenServerChoosesSegmented) {
  SdoClient c = client();
  FakeServer s;
  s.expedited = false;
  s.od[{0x6064, 0}] = {1, 2, 3, 4};
  std::uint8_t buf[4] = {};
  CanFrame out{};
  c.start_upload(0x6064, 0, buf, 4, 0, out);
  EXPECT_EQ(pump(c, s, out).last, SdoEvent::kDone);
  EXPECT_EQ(get_u32(buf), 0x04030201U);
}

void expect_abort_frame(const Bytes& b, std::uint16_t index, std::uint8_t sub, std::uint32_t code) {
  // CiA 301 7.2.4.3.17 abort SDO transfer: cs=4 (0x80), multiplexer, abort code u32 LE in bytes 4..7.
  const Bytes want{0x80,
                   static_cast<std::uint8_t>(index & 0xFF),
                   static_cast<std::uint8_t>(index >> 8),
                   sub,
                   static_cast<std::uint8_t>(code & 0xFF),
                   static_cast<std::uint8_t>((code >> 8) & 0xFF),
                   static_cast<std::uint8_t>((code >> 16) & 0xFF),
                   static_cast<std::uint8_t>(code >> 24)};
  EXPECT_EQ(b, want);
}

TEST(SdoClient, ToggleErrorInUploadSegmentAborts) {
  SdoClient c = client();
  FakeServer s;
  s.od[{0x1008, 0}] = pattern(30);
  s.bad_toggle_at_segment = 2;
  std::uint8_t buf[32];
  CanFrame out{};
  c.start_upload(0x1008, 0, buf, sizeof buf, 0, out);
  const Transcript r = pump(c, s, out);
  EXPECT_EQ(r.last, SdoEvent::kClientAbort);
  EXPECT_EQ(c.result().outcome, SdoOutcome::kClientAbort);
  EXPECT_EQ(c.result().abort_code, sdo_abort::kToggleBit);
  expect_abort_frame(r.requests.back(), 0x1008, 0, 0x05030000);
  EXPECT_EQ(s.last_client_abort, 0x05030000U);
  EXPECT_EQ(c.result().bytes, 14U);  // two good segments
  EXPECT_FALSE(c.busy());
}

TEST(SdoClient, ToggleErrorInDownloadSegmentResponseAborts) {
  SdoClient c = client();
  FakeServer s;
  s.bad_toggle_at_segment = 0;
  const std::vector<std::uint8_t> data = pattern(12);
  CanFrame out{};
  c.start_download(0x2002, 1, data.data(), data.size(), 0, out);
  const Transcript r = pump(c, s, out);
  EXPECT_EQ(r.last, SdoEvent::kClientAbort);
  EXPECT_EQ(c.result().abort_code, sdo_abort::kToggleBit);
  expect_abort_frame(r.requests.back(), 0x2002, 1, 0x05030000);
}

TEST(SdoClient, WrongCommandSpecifierAborts) {
  {  // initiate download answered with an upload response (0x40 instead of 0x60)
    SdoClient c = client();
    FakeServer s;
    s.wrong_scs_on_initiate = true;
    const std::uint8_t v[] = {1};
    CanFrame out{};
    c.start_download(0x6060, 0, v, 1, 0, out);
    const Transcript r = pump(c, s, out);
    EXPECT_EQ(r.last, SdoEvent::kClientAbort);
    EXPECT_EQ(c.result().abort_code, sdo_abort::kCommandSpecifier);
    expect_abort_frame(r.requests.back(), 0x6060, 0, 0x05040001);
  }
  {  // an upload segment answered with scs=3
    SdoClient c = client();
    FakeServer s;
    s.od[{0x1008, 0}] = pattern(10);
    s.wrong_scs_at_segment = 1;
    std::uint8_t buf[16];
    CanFrame out{};
    c.start_upload(0x1008, 0, buf, sizeof buf, 0, out);
    EXPECT_EQ(pump(c, s, out).last, SdoEvent::kClientAbort);
    EXPECT_EQ(c.result().abort_code, sdo_abort::kCommandSpecifier);
  }
}

TEST(SdoClient, ResponseForAnotherObjectAborts) {
  SdoClient c = client();
  FakeServer s;
  s.wrong_index_on_initiate = true;
  const std::uint8_t v[] = {1, 0};
  CanFrame out{};
  c.start_download(0x6072, 0, v, 2, 0, out);
  EXPECT_EQ(pump(c, s, out).last, SdoEvent::kClientAbort);
  EXPECT_EQ(c.result().abort_code, sdo_abort::kParameterIncompatible);
}

TEST(SdoClient, ServerAbortMidTransfer) {
  SdoClient c = client();
  FakeServer s;
  s.abort_at_segment = 1;
  s.abort_code = sdo_abort::kDeviceState;
  const std::vector<std::uint8_t> data = pattern(30);
  CanFrame out{};
  c.start_download(0x2003, 0, data.data(), data.size(), 0, out);
  const Transcript r = pump(c, s, out);
  EXPECT_EQ(r.last, SdoEvent::kServerAbort);
  EXPECT_EQ(c.result().outcome, SdoOutcome::kServerAbort);
  EXPECT_EQ(c.result().abort_code, 0x08000022U);
  EXPECT_STREQ(sdo_abort_text(c.result().abort_code),
               "data cannot be transferred or stored because of the device state");
  EXPECT_EQ(s.client_aborts, 0);  // a server abort is not answered
  EXPECT_FALSE(c.busy());
  // The client is free again: a frame for the old transfer is ignored, a new one can start.
  CanFrame late = make_frame(0x58C, 8);
  late.data[0] = 0x20;
  EXPECT_EQ(c.on_frame(late, 5, out), SdoEvent::kNone);
  EXPECT_EQ(c.start_upload(0x6041, 0, reinterpret_cast<std::uint8_t*>(&late.data), 2, 6, out), SdoEvent::kSend);
}

TEST(SdoClient, ServerAbortOnMissingObject) {
  SdoClient c = client();
  FakeServer s;
  std::uint8_t buf[4];
  CanFrame out{};
  c.start_upload(0x6077, 0, buf, 4, 0, out);
  EXPECT_EQ(pump(c, s, out).last, SdoEvent::kServerAbort);
  EXPECT_EQ(c.result().abort_code, sdo_abort::kNoObject);
  EXPECT_EQ(sdo_abort::kNoObject, 0x06020000U);
}

TEST(SdoClient, TimeoutEdgeAndAbortFrame) {
  SdoClient c = client();
  std::uint8_t buf[4];
  CanFrame out{};
  const std::int64_t t0 = 7'000'000;
  c.start_upload(0x6041, 0, buf, 4, t0, out);
  EXPECT_EQ(c.poll(t0 + kTimeoutUs, out), SdoEvent::kNone);  // exactly at the limit: still waiting
  EXPECT_TRUE(c.busy());
  EXPECT_EQ(c.poll(t0 + kTimeoutUs + 1, out), SdoEvent::kTimeout);
  expect_abort_frame(bytes_of(out), 0x6041, 0, 0x05040000);
  EXPECT_EQ(out.id, 0x60CU);
  EXPECT_EQ(c.result().outcome, SdoOutcome::kTimeout);
  EXPECT_EQ(c.result().abort_code, sdo_abort::kTimeout);
  EXPECT_EQ(c.poll(t0 + 10 * kTimeoutUs, out), SdoEvent::kNone);  // reported once
}

TEST(SdoClient, TimeoutMidTransferCountsFromLastRequest) {
  SdoClient c = client();
  FakeServer s;
  s.od[{0x1008, 0}] = pattern(30);
  s.silent_at_segment = 2;
  std::uint8_t buf[32];
  CanFrame out{};
  c.start_upload(0x1008, 0, buf, sizeof buf, 0, out);
  pump(c, s, out, /*now_us=*/50000);  // the last request (segment 2) went out at 50 ms
  EXPECT_TRUE(c.busy());
  EXPECT_EQ(c.poll(50000 + kTimeoutUs, out), SdoEvent::kNone);
  EXPECT_EQ(c.poll(50000 + kTimeoutUs + 1, out), SdoEvent::kTimeout);
  EXPECT_EQ(c.result().bytes, 14U);
}

TEST(SdoClient, UploadLargerThanBufferAborts) {
  {  // size indicated up front
    SdoClient c = client();
    FakeServer s;
    s.od[{0x1008, 0}] = pattern(20);
    std::uint8_t buf[8];
    CanFrame out{};
    c.start_upload(0x1008, 0, buf, sizeof buf, 0, out);
    const Transcript r = pump(c, s, out);
    EXPECT_EQ(r.last, SdoEvent::kClientAbort);
    EXPECT_EQ(c.result().abort_code, sdo_abort::kOutOfMemory);
    EXPECT_EQ(r.requests.size(), 2U);  // initiate, then straight the abort
  }
  {  // size not indicated: found at the segment that would overflow; nothing is written past the buffer
    SdoClient c = client();
    FakeServer s;
    s.indicate_size = false;
    s.od[{0x1008, 0}] = pattern(20);
    std::uint8_t buf[10 + 4] = {};
    buf[10] = 0x5A;
    CanFrame out{};
    c.start_upload(0x1008, 0, buf, 10, 0, out);
    EXPECT_EQ(pump(c, s, out).last, SdoEvent::kClientAbort);
    EXPECT_EQ(c.result().abort_code, sdo_abort::kOutOfMemory);
    EXPECT_EQ(c.result().bytes, 7U);
    EXPECT_EQ(buf[10], 0x5A);
  }
  {  // expedited with size 4 into a 2-byte buffer
    SdoClient c = client();
    FakeServer s;
    s.od[{0x6064, 0}] = {1, 2, 3, 4};
    std::uint8_t buf[2];
    CanFrame out{};
    c.start_upload(0x6064, 0, buf, 2, 0, out);
    EXPECT_EQ(pump(c, s, out).last, SdoEvent::kClientAbort);
    EXPECT_EQ(c.result().abort_code, sdo_abort::kOutOfMemory);
  }
}

TEST(SdoClient, UploadLengthDisagreesWithIndicatedSize) {
  for (int extra : {+3, -3}) {
    SdoClient c = client();
    FakeServer s;
    s.od[{0x1008, 0}] = pattern(12);
    s.extra_upload_bytes = extra;
    std::uint8_t buf[32];
    CanFrame out{};
    c.start_upload(0x1008, 0, buf, sizeof buf, 0, out);
    EXPECT_EQ(pump(c, s, out).last, SdoEvent::kClientAbort) << extra;
    EXPECT_EQ(c.result().abort_code, extra > 0 ? sdo_abort::kLengthTooHigh : sdo_abort::kLengthTooLow) << extra;
  }
}

TEST(SdoClient, BusyBadArgumentsAndForeignFrames) {
  SdoClient c = client();
  CanFrame out{};
  std::uint8_t buf[4];
  EXPECT_EQ(c.start_download(0x6040, 0, buf, 0, 0, out), SdoEvent::kBadArgument);
  EXPECT_EQ(c.start_download(0x6040, 0, nullptr, 2, 0, out), SdoEvent::kBadArgument);
  EXPECT_EQ(c.start_upload(0x6040, 0, buf, 0, 0, out), SdoEvent::kBadArgument);
  EXPECT_FALSE(c.done());
  EXPECT_EQ(c.poll(1'000'000, out), SdoEvent::kNone);  // idle: no timeout
  ASSERT_EQ(c.start_upload(0x6041, 0, buf, 4, 0, out), SdoEvent::kSend);
  EXPECT_EQ(c.start_upload(0x6041, 0, buf, 4, 0, out), SdoEvent::kBusy);
  EXPECT_EQ(c.start_download(0x6041, 0, buf, 4, 0, out), SdoEvent::kBusy);
  CanFrame other = make_frame(0x58D, 8);  // another node's response
  other.data[0] = 0x80;
  EXPECT_EQ(c.on_frame(other, 1, out), SdoEvent::kNone);
  CanFrame short_frame = make_frame(0x58C, 4);  // SDO frames are always 8 bytes
  short_frame.data[0] = 0x80;
  EXPECT_EQ(c.on_frame(short_frame, 1, out), SdoEvent::kNone);
  EXPECT_TRUE(c.busy());
  EXPECT_EQ(c.abort(sdo_abort::kGeneral, out), SdoEvent::kClientAbort);
  expect_abort_frame(bytes_of(out), 0x6041, 0, 0x08000000);
  EXPECT_EQ(c.abort(sdo_abort::kGeneral, out), SdoEvent::kNone);
}

TEST(SdoClient, AbortTexts) {
  EXPECT_STREQ(sdo_abort_text(0x05030000), "toggle bit not alternated");
  EXPECT_STREQ(sdo_abort_text(0x05040000), "SDO protocol timed out");
  EXPECT_STREQ(sdo_abort_text(0x06090011), "sub-index does not exist");
  EXPECT_STREQ(sdo_abort_text(0x06090030), "invalid value for parameter");
  EXPECT_STREQ(sdo_abort_text(0x12345678), "unknown abort code");
}

TEST(SdoClient, SegmentedTransfersDoNotAllocate) {
  // Scripted server responses, built before the guard: a 20-byte segmented upload and a 20-byte download.
  SdoClient c = client();
  const std::vector<std::uint8_t> data = pattern(20);
  std::vector<CanFrame> up(4, make_frame(0x58C, 8));
  up[0].data[0] = 0x41;
  put_u16(&up[0].data[1], 0x1008);
  put_u32(&up[0].data[4], 20);
  const std::uint8_t seg_cs[3] = {0x00, 0x10, 0x03};  // t=0, t=1, t=0 n=1 c=1
  for (int i = 0; i < 3; ++i) {
    up[1 + i].data[0] = seg_cs[i];
    std::memcpy(up[1 + i].data + 1, data.data() + 7 * i, i < 2 ? 7 : 6);
  }
  std::vector<CanFrame> down(4, make_frame(0x58C, 8));
  down[0].data[0] = 0x60;
  put_u16(&down[0].data[1], 0x2000);
  down[1].data[0] = 0x20;
  down[2].data[0] = 0x30;
  down[3].data[0] = 0x20;
  std::uint8_t buf[20];
  int ok = 0;
  {
    test::NoAllocScope guard;
    CanFrame out{};
    for (int rep = 0; rep < 200; ++rep) {
      c.start_upload(0x1008, 0, buf, sizeof buf, rep, out);
      for (const CanFrame& f : up) c.on_frame(f, rep, out);
      if (c.result().outcome == SdoOutcome::kOk && c.result().bytes == 20) ++ok;
      c.start_download(0x2000, 0, data.data(), data.size(), rep, out);
      for (const CanFrame& f : down) c.on_frame(f, rep, out);
      if (c.result().outcome == SdoOutcome::kOk) ++ok;
      c.poll(rep + 1, out);
    }
  }
  EXPECT_EQ(ok, 400);
  EXPECT_EQ(std::memcmp(buf, data.data(), 20), 0);
}

}  // namespace
}  // namespace tensorhap::canopen
