// The SDO server of a DriveNode against the MASTER's SdoClient (drivers/canopen): expedited and segmented
// uploads and downloads round trip; every abort the server produces (unknown object / sub-index, read-only, wrong
// size, value range, PDO mapping rules, toggle error, unknown command specifier, timeout); the client's abort ends a
// transfer; no allocation per frame.
#include "tensorhap/rigsim/sdo_server.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "malloc_guard.h"
#include "rigsim_fixture.h"
#include "tensorhap/canopen/pdo.h"

namespace tensorhap::rigsim::test {
namespace {

namespace od = canopen::od;
namespace ab = canopen::sdo_abort;
using canopen::SdoOutcome;

constexpr std::uint8_t kNode = 5;

DriveNodeConfig config() {
  DriveNodeConfig c;
  c.node_id = kNode;
  c.sdo_timeout_ns = 50 * kMs;
  return c;
}

struct SdoServerTest : ::testing::Test {
  SdoServerTest() {
    b.power_on();
    b.take();
  }
  NodeBench b{config()};
};

CanFrame request(std::uint8_t b0, std::uint16_t index, std::uint8_t sub) {
  CanFrame f = canopen::make_frame(canopen::cob::sdo_rx(kNode), 8);
  f.data[0] = b0;
  canopen::put_u16(&f.data[1], index);
  f.data[3] = sub;
  return f;
}

// The one response to a raw request.
CanFrame exchange(NodeBench& b, const CanFrame& req) {
  b.send(req);
  const auto out = frames_with_id(b.take(), canopen::cob::sdo_tx(kNode));
  EXPECT_EQ(out.size(), 1U);
  return out.empty() ? CanFrame{} : out[0];
}

std::uint32_t abort_of(const CanFrame& f) {
  EXPECT_EQ(f.data[0], 0x80) << "not an abort";
  return canopen::get_u32(&f.data[4]);
}

TEST(SdoServer, ConfigIsValidated) {
  EXPECT_THROW(SdoServer(SdoServerConfig{0, 1}), std::invalid_argument);
  EXPECT_THROW(SdoServer(SdoServerConfig{1, 0}), std::invalid_argument);
  DriveNodeConfig c;
  c.node_id = 128;
  try {
    DriveNode n(c);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("DriveNodeConfig.node_id"), std::string::npos) << e.what();
  }
}

TEST_F(SdoServerTest, ExpeditedUploadOfEveryWidth) {
  EXPECT_EQ(sdo_read<std::uint32_t>(b, 0x1000, 0), 0x00020192U);
  EXPECT_EQ(sdo_read<std::uint8_t>(b, 0x1018, 0), 4);
  EXPECT_EQ(sdo_read<std::uint32_t>(b, 0x1018, 4), kNode);  // serial defaults to the node-ID
  EXPECT_EQ(sdo_read<std::uint32_t>(b, od::rpdo_communication(1), 1), canopen::cob::rpdo(1, kNode));
  EXPECT_EQ(sdo_read<std::uint32_t>(b, od::tpdo_mapping(1), 1), canopen::pdo_map::kTpdo1[0]);
  EXPECT_EQ(sdo_read<std::uint16_t>(b, od::kStatusword, 0), 0x0240);  // switch on disabled
  EXPECT_EQ(sdo_read<std::int8_t>(b, od::kInterpolationTimePeriod, 2), -3);
  EXPECT_EQ(sdo_read<std::uint32_t>(b, 0x1014, 0), 0x80U + kNode);
}

TEST_F(SdoServerTest, ExpeditedDownloadRoundTrips) {
  EXPECT_EQ(sdo_write<std::uint16_t>(b, od::kProducerHeartbeatTime, 0, 250).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_read<std::uint16_t>(b, od::kProducerHeartbeatTime, 0), 250);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kMotorRatedTorque, 0, 123).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_read<std::uint32_t>(b, od::kMotorRatedTorque, 0), 123U);
  EXPECT_EQ(sdo_write<std::int8_t>(b, od::kModesOfOperation, 0, 10).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_read<std::int8_t>(b, od::kModesOfOperationDisplay, 0), 10);
  EXPECT_EQ(sdo_write<std::int16_t>(b, od::kQuickStopOptionCode, 0, 6).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_read<std::int16_t>(b, od::kQuickStopOptionCode, 0), 6);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 1, od::consumer_heartbeat_entry(0x7F, 300)).outcome,
            SdoOutcome::kOk);
  EXPECT_EQ(sdo_read<std::uint32_t>(b, od::kConsumerHeartbeatTime, 1), 0x007F012CU);
  od::InterpolationPeriod ip{};
  ASSERT_TRUE(od::interpolation_period(500, ip));
  EXPECT_EQ(sdo_write<std::uint8_t>(b, od::kInterpolationTimePeriod, 1, ip.value).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_write<std::int8_t>(b, od::kInterpolationTimePeriod, 2, ip.index).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_read<std::uint8_t>(b, od::kInterpolationTimePeriod, 1), 5);
  EXPECT_EQ(sdo_read<std::int8_t>(b, od::kInterpolationTimePeriod, 2), -4);
}

TEST_F(SdoServerTest, ExpeditedDownloadWithoutSizeUsesTheObjectLength) {
  CanFrame req = request(0x22, od::kProducerHeartbeatTime, 0);  // e = 1, s = 0
  canopen::put_u16(&req.data[4], 77);
  const CanFrame r = exchange(b, req);
  EXPECT_EQ(r.data[0], 0x60);
  EXPECT_EQ(b.node.heartbeat_producer_ms(), 77);
}

TEST_F(SdoServerTest, SegmentedUploadOfTheDeviceName) {
  std::uint8_t buf[64] = {};
  const canopen::SdoResult r = sdo_upload(b, 0x1008, 0, buf, sizeof buf);
  ASSERT_EQ(r.outcome, SdoOutcome::kOk) << std::hex << r.abort_code;
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(buf), r.bytes), config().device_name);
  EXPECT_GT(r.bytes, 7U) << "needs more than one segment";
}

TEST_F(SdoServerTest, SegmentedDownloadRoundTrips) {
  const std::string note = "segmented: 27 bytes of text";
  ASSERT_EQ(sdo_download(b, 0x2000, 0, note.data(), note.size()).outcome, SdoOutcome::kOk);
  std::uint8_t buf[64] = {};
  const canopen::SdoResult r = sdo_upload(b, 0x2000, 0, buf, sizeof buf);
  ASSERT_EQ(r.outcome, SdoOutcome::kOk);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(buf), r.bytes), note);
  // Exactly 7 and 14 bytes (segment boundaries), and 32 (the capacity).
  for (std::size_t n : {5U, 7U, 14U, 32U}) {
    const std::string s(n, 'x');
    EXPECT_EQ(sdo_download(b, 0x2000, 0, s.data(), n).outcome, SdoOutcome::kOk) << n;
  }
  const std::string too_long(33, 'y');
  const canopen::SdoResult t = sdo_download(b, 0x2000, 0, too_long.data(), too_long.size());
  EXPECT_EQ(t.outcome, SdoOutcome::kServerAbort);
  EXPECT_EQ(t.abort_code, ab::kLengthTooHigh);
}

TEST_F(SdoServerTest, AbortsUnknownObjectAndSubIndex) {
  std::uint8_t buf[8];
  EXPECT_EQ(sdo_upload(b, 0x5000, 0, buf, 8).abort_code, ab::kNoObject);
  EXPECT_EQ(sdo_upload(b, 0x1018, 5, buf, 8).abort_code, ab::kNoSubIndex);
  EXPECT_EQ(sdo_upload(b, od::tpdo_communication(1), 4, buf, 8).abort_code, ab::kNoSubIndex);  // reserved sub 4
  EXPECT_EQ(sdo_upload(b, od::rpdo_communication(5), 1, buf, 8).abort_code, ab::kNoObject);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, 0x5000, 0, 1).abort_code, ab::kNoObject);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 5, 1).abort_code, ab::kNoSubIndex);
}

TEST_F(SdoServerTest, AbortsWritesToReadOnlyObjects) {
  EXPECT_EQ(sdo_write<std::uint32_t>(b, 0x1000, 0, 1).abort_code, ab::kReadOnly);
  EXPECT_EQ(sdo_write<std::uint16_t>(b, od::kStatusword, 0, 1).abort_code, ab::kReadOnly);
  EXPECT_EQ(sdo_write<std::int32_t>(b, od::kPositionActualValue, 0, 1).abort_code, ab::kReadOnly);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, od::kConsumerHeartbeatTime, 0, 1).abort_code, ab::kReadOnly);
  const std::string name = "renamed drive";
  EXPECT_EQ(sdo_download(b, 0x1008, 0, name.data(), name.size()).abort_code, ab::kReadOnly);  // at initiate
}

TEST_F(SdoServerTest, AbortsWrongSizes) {
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kProducerHeartbeatTime, 0, 100).abort_code, ab::kLengthTooHigh);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, od::kProducerHeartbeatTime, 0, 100).abort_code, ab::kLengthTooLow);
  EXPECT_EQ(sdo_write<std::uint16_t>(b, od::kMotorRatedTorque, 0, 100).abort_code, ab::kLengthTooLow);
  const std::uint8_t six[6] = {1, 2, 3, 4, 5, 6};
  EXPECT_EQ(sdo_download(b, od::kMotorRatedTorque, 0, six, 6).abort_code, ab::kLengthTooHigh);  // segmented
}

TEST_F(SdoServerTest, AbortsValuesOutOfRange) {
  EXPECT_EQ(sdo_write<std::int8_t>(b, od::kModesOfOperation, 0, 8).abort_code, ab::kInvalidValue);  // CST only
  EXPECT_EQ(sdo_read<std::int8_t>(b, od::kModesOfOperationDisplay, 0), 0);
  EXPECT_EQ(sdo_write<std::int16_t>(b, od::kAbortConnectionOptionCode, 0, 4).abort_code, ab::kValueTooHigh);
  EXPECT_EQ(sdo_write<std::int16_t>(b, od::kQuickStopOptionCode, 0, -1).abort_code, ab::kValueTooLow);
  EXPECT_EQ(sdo_write<std::int16_t>(b, od::kFaultReactionOptionCode, 0, 5).abort_code, ab::kValueTooHigh);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kMotorRatedTorque, 0, 0).abort_code, ab::kValueTooLow);
  EXPECT_EQ(sdo_write<std::uint16_t>(b, od::kMaxTorque, 0, 40000).abort_code, ab::kValueTooHigh);
  EXPECT_EQ(sdo_write<std::int8_t>(b, od::kInterpolationTimePeriod, 2, 1).abort_code, ab::kValueTooHigh);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, od::tpdo_communication(1), 2, 241).abort_code, ab::kInvalidValue);
  // Two consumer entries for the same node.
  ASSERT_EQ(sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 1, od::consumer_heartbeat_entry(9, 100)).outcome,
            SdoOutcome::kOk);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 2, od::consumer_heartbeat_entry(9, 200)).abort_code,
            ab::kParameterIncompatible);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 2, 0x01000064U).abort_code, ab::kInvalidValue);
}

TEST_F(SdoServerTest, PdoMappingRules) {
  const std::uint16_t map = od::tpdo_mapping(2), comm = od::tpdo_communication(2);
  // Valid PDO: mapping is locked; a valid COB-ID cannot move to another valid one.
  EXPECT_EQ(sdo_write<std::uint8_t>(b, map, 0, 0).abort_code, ab::kUnsupportedAccess);
  EXPECT_EQ(sdo_write<std::uint32_t>(b, comm, 1, 0x300U + kNode).abort_code, ab::kInvalidValue);
  ASSERT_EQ(sdo_write<std::uint32_t>(b, comm, 1, od::kPdoCobIdInvalid | canopen::cob::tpdo(2, kNode)).outcome,
            SdoOutcome::kOk);
  // Entries only while sub 0 is 0.
  EXPECT_EQ(sdo_write<std::uint32_t>(b, map, 2, canopen::pdo_map::kTpdo2[1]).abort_code, ab::kUnsupportedAccess);
  ASSERT_EQ(sdo_write<std::uint8_t>(b, map, 0, 0).outcome, SdoOutcome::kOk);
  ASSERT_EQ(sdo_write<std::uint32_t>(b, map, 2, canopen::pdo_map::kTpdo2[1]).outcome, SdoOutcome::kOk);
  ASSERT_EQ(sdo_write<std::uint8_t>(b, map, 0, 2).outcome, SdoOutcome::kOk);
  // Not mappable (an RPDO object in a TPDO, a wrong length, a missing object), too long.
  ASSERT_EQ(sdo_write<std::uint8_t>(b, map, 0, 0).outcome, SdoOutcome::kOk);
  ASSERT_EQ(sdo_write<std::uint32_t>(b, map, 3, od::pdo_mapping_entry(od::kControlword, 0, 16)).outcome,
            SdoOutcome::kOk);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, map, 0, 3).abort_code, ab::kNotMappable);
  ASSERT_EQ(sdo_write<std::uint32_t>(b, map, 3, od::pdo_mapping_entry(od::kStatusword, 0, 32)).outcome,
            SdoOutcome::kOk);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, map, 0, 3).abort_code, ab::kNotMappable);
  ASSERT_EQ(sdo_write<std::uint32_t>(b, map, 3, od::pdo_mapping_entry(0x6099, 0, 16)).outcome, SdoOutcome::kOk);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, map, 0, 3).abort_code, ab::kNotMappable);
  for (std::uint8_t s = 1; s <= 3; ++s)
    ASSERT_EQ(sdo_write<std::uint32_t>(b, map, s, od::pdo_mapping_entry(od::kPositionActualValue, 0, 32)).outcome,
              SdoOutcome::kOk);
  EXPECT_EQ(sdo_write<std::uint8_t>(b, map, 0, 3).abort_code, ab::kPdoLength);  // 96 bits
  EXPECT_EQ(sdo_write<std::uint8_t>(b, map, 0, 9).abort_code, ab::kValueTooHigh);
}

TEST_F(SdoServerTest, AbortsToggleErrors) {
  // Segmented upload: initiate, then a segment request with the wrong toggle.
  CanFrame r = exchange(b, request(0x40, 0x1008, 0));
  ASSERT_EQ(r.data[0], 0x41);            // segmented, size indicated
  r = exchange(b, request(0x60, 0, 0));  // toggle 0: fine
  EXPECT_EQ(r.data[0] & 0xE0, 0x00);
  r = exchange(b, request(0x60, 0, 0));  // toggle 0 again: error
  EXPECT_EQ(abort_of(r), ab::kToggleBit);
  EXPECT_EQ(canopen::get_u16(&r.data[1]), 0x1008);
  // Segmented download: initiate, segment with toggle 1 first.
  CanFrame init = request(0x21, 0x2000, 0);
  canopen::put_u32(&init.data[4], 10);
  r = exchange(b, init);
  ASSERT_EQ(r.data[0], 0x60);
  r = exchange(b, request(0x10, 0, 0));
  EXPECT_EQ(abort_of(r), ab::kToggleBit);
  EXPECT_FALSE(b.node.sdo_server().busy());
}

TEST_F(SdoServerTest, AbortsUnknownCommandSpecifiersAndStraySegments) {
  EXPECT_EQ(abort_of(exchange(b, request(0xC0, 0x1000, 0))), ab::kCommandSpecifier);  // block upload
  EXPECT_EQ(abort_of(exchange(b, request(0xA0, 0x1000, 0))), ab::kCommandSpecifier);  // block download
  EXPECT_EQ(abort_of(exchange(b, request(0x60, 0, 0))), ab::kCommandSpecifier);       // segment, no transfer
  EXPECT_EQ(abort_of(exchange(b, request(0x00, 0, 0))), ab::kCommandSpecifier);
}

TEST_F(SdoServerTest, MismatchedSegmentedLengthsAbort) {
  CanFrame init = request(0x21, 0x2000, 0);
  canopen::put_u32(&init.data[4], 10);
  ASSERT_EQ(exchange(b, init).data[0], 0x60);
  CanFrame seg = request(0x00 | (0 << 1), 0, 0);  // 7 bytes, not last
  ASSERT_EQ(exchange(b, seg).data[0], 0x20);
  CanFrame last = request(0x10 | (5 << 1) | 0x01, 0, 0);  // 2 bytes, last: 9 != 10
  EXPECT_EQ(abort_of(exchange(b, last)), ab::kLengthTooLow);
  ASSERT_EQ(exchange(b, init).data[0], 0x60);
  ASSERT_EQ(exchange(b, seg).data[0], 0x20);
  CanFrame over = request(0x10, 0, 0);  // 7 more bytes: 14 > 10
  EXPECT_EQ(abort_of(exchange(b, over)), ab::kLengthTooHigh);
}

TEST_F(SdoServerTest, ServerTimesOutASilentClient) {
  ASSERT_EQ(exchange(b, request(0x40, 0x1008, 0)).data[0], 0x41);
  EXPECT_TRUE(b.node.sdo_server().busy());
  EXPECT_EQ(b.node.next_event_ns(), b.t + 50 * kMs + 1);
  b.t += 50 * kMs;
  b.poll();
  EXPECT_TRUE(frames_with_id(b.take(), canopen::cob::sdo_tx(kNode)).empty()) << "exactly at the limit: in time";
  b.t += 1;
  b.poll();
  const auto out = frames_with_id(b.take(), canopen::cob::sdo_tx(kNode));
  ASSERT_EQ(out.size(), 1U);
  EXPECT_EQ(abort_of(out[0]), ab::kTimeout);
  EXPECT_FALSE(b.node.sdo_server().busy());
}

TEST_F(SdoServerTest, ClientAbortEndsTheTransferSilently) {
  ASSERT_EQ(exchange(b, request(0x40, 0x1008, 0)).data[0], 0x41);
  CanFrame a = request(0x80, 0x1008, 0);
  canopen::put_u32(&a.data[4], ab::kGeneral);
  b.send(a);
  EXPECT_TRUE(b.take().empty());
  EXPECT_FALSE(b.node.sdo_server().busy());
}

TEST_F(SdoServerTest, RequestsOfOtherLengthsOrNodesAreIgnored) {
  CanFrame r = request(0x40, 0x1000, 0);
  r.len = 7;
  b.send(r);
  CanFrame other = request(0x40, 0x1000, 0);
  other.id = canopen::cob::sdo_rx(kNode + 1);
  b.send(other);
  EXPECT_TRUE(b.take().empty());
}

TEST_F(SdoServerTest, NoAllocationPerFrame) {
  canopen::SdoClient client({kNode, 500000});
  std::uint8_t buf[64];
  const std::uint8_t note[20] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20};
  tensorhap::test::NoAllocScope no_alloc;
  for (int i = 0; i < 100; ++i) {
    CanFrame out{};
    auto e = client.start_upload(0x1008, 0, buf, sizeof buf, b.t / 1000, out);
    const canopen::SdoResult r = run_sdo(b, client, e, out);
    ASSERT_EQ(r.outcome, SdoOutcome::kOk);
    e = client.start_download(0x2000, 0, note, sizeof note, b.t / 1000, out);
    ASSERT_EQ(run_sdo(b, client, e, out).outcome, SdoOutcome::kOk);
    e = client.start_upload(0x5000, 0, buf, sizeof buf, b.t / 1000, out);
    ASSERT_EQ(run_sdo(b, client, e, out).abort_code, ab::kNoObject);
  }
}

}  // namespace
}  // namespace tensorhap::rigsim::test
