// NMT command frames, SYNC and heartbeat / boot-up decode.
#include "tensorhap/canopen/nmt.h"

#include <gtest/gtest.h>

#include "malloc_guard.h"

namespace tensorhap::canopen {
namespace {

CanFrame frame(std::uint32_t id, std::uint8_t len, std::uint8_t b0 = 0) {
  CanFrame f = make_frame(id, len);
  f.data[0] = b0;
  return f;
}

TEST(Nmt, CommandFrameBytes) {
  // CiA 301 7.2.8.3.1: COB-ID 0, DLC 2, byte 0 command specifier, byte 1 node-ID (0 = all nodes).
  struct Case {
    NmtCommand cmd;
    std::uint8_t cs;
  };
  const Case cases[] = {{NmtCommand::kStart, 0x01},
                        {NmtCommand::kStop, 0x02},
                        {NmtCommand::kEnterPreOperational, 0x80},
                        {NmtCommand::kResetNode, 0x81},
                        {NmtCommand::kResetCommunication, 0x82}};
  for (const Case& c : cases) {
    CanFrame f{};
    ASSERT_EQ(make_nmt_frame(c.cmd, 0x05, f), NmtResult::kOk);
    EXPECT_EQ(f.id, 0x000U);
    EXPECT_EQ(f.len, 2);
    EXPECT_EQ(f.data[0], c.cs);
    EXPECT_EQ(f.data[1], 0x05);
  }
  CanFrame all{};
  ASSERT_EQ(make_nmt_frame(NmtCommand::kResetCommunication, 0, all), NmtResult::kOk);
  EXPECT_EQ(all.data[1], 0);
  EXPECT_EQ(make_nmt_frame(NmtCommand::kStart, 128, all), NmtResult::kBadNodeId);
}

TEST(Nmt, SyncFrame) {
  const CanFrame s = make_sync_frame();
  EXPECT_EQ(s.id, 0x080U);
  EXPECT_EQ(s.len, 0);
}

TEST(Heartbeat, BuildAndDecodeRoundTrip) {
  for (NmtState st : {NmtState::kBootUp, NmtState::kStopped, NmtState::kOperational, NmtState::kPreOperational}) {
    CanFrame f{};
    ASSERT_EQ(make_heartbeat_frame(0x11, st, f), NmtResult::kOk);
    EXPECT_EQ(f.id, 0x711U);
    EXPECT_EQ(f.len, 1);
    Heartbeat hb;
    ASSERT_EQ(decode_heartbeat(f, hb), NmtResult::kOk);
    EXPECT_EQ(hb.node, 0x11);
    EXPECT_EQ(hb.state, st);
  }
  CanFrame f{};
  EXPECT_EQ(make_heartbeat_frame(0, NmtState::kOperational, f), NmtResult::kBadNodeId);
  EXPECT_EQ(make_heartbeat_frame(3, NmtState::kUnknown, f), NmtResult::kBadState);
}

TEST(Heartbeat, WireValues) {
  // CiA 301 7.2.8.3.2.2: 0x00 boot-up, 0x04 stopped, 0x05 operational, 0x7F pre-operational.
  Heartbeat hb;
  ASSERT_EQ(decode_heartbeat(frame(0x703, 1, 0x00), hb), NmtResult::kOk);
  EXPECT_EQ(hb.state, NmtState::kBootUp);
  ASSERT_EQ(decode_heartbeat(frame(0x703, 1, 0x04), hb), NmtResult::kOk);
  EXPECT_EQ(hb.state, NmtState::kStopped);
  ASSERT_EQ(decode_heartbeat(frame(0x703, 1, 0x05), hb), NmtResult::kOk);
  EXPECT_EQ(hb.state, NmtState::kOperational);
  ASSERT_EQ(decode_heartbeat(frame(0x703, 1, 0x7F), hb), NmtResult::kOk);
  EXPECT_EQ(hb.state, NmtState::kPreOperational);
  // Bit 7 is the node-guarding toggle; a heartbeat has it 0 but it does not change the state.
  ASSERT_EQ(decode_heartbeat(frame(0x703, 1, 0x85), hb), NmtResult::kOk);
  EXPECT_EQ(hb.state, NmtState::kOperational);
}

TEST(Heartbeat, RejectsMalformed) {
  Heartbeat hb{9, NmtState::kStopped};
  EXPECT_EQ(decode_heartbeat(frame(0x703, 0), hb), NmtResult::kBadLength);
  EXPECT_EQ(decode_heartbeat(frame(0x703, 2, 0x05), hb), NmtResult::kBadLength);
  EXPECT_EQ(decode_heartbeat(frame(0x703, 1, 0x01), hb), NmtResult::kBadState);
  EXPECT_EQ(decode_heartbeat(frame(0x700, 1, 0x05), hb), NmtResult::kNotHeartbeat);  // node 0
  EXPECT_EQ(decode_heartbeat(frame(0x603, 1, 0x05), hb), NmtResult::kNotHeartbeat);
  EXPECT_EQ(decode_heartbeat(frame(0x7E5, 1, 0x05), hb), NmtResult::kNotHeartbeat);
  EXPECT_EQ(hb.node, 9);  // untouched
  EXPECT_EQ(hb.state, NmtState::kStopped);
  EXPECT_STREQ(to_string(NmtState::kPreOperational), "pre-operational");
}

TEST(Nmt, NoAllocation) {
  test::NoAllocScope guard;
  CanFrame f{};
  Heartbeat hb;
  for (int i = 0; i < 1000; ++i) {
    (void)make_nmt_frame(NmtCommand::kStart, static_cast<std::uint8_t>(i & 0x7F), f);
    (void)make_heartbeat_frame(1, NmtState::kOperational, f);
    (void)decode_heartbeat(f, hb);
    f = make_sync_frame();
  }
  EXPECT_EQ(hb.state, NmtState::kOperational);
}

}  // namespace
}  // namespace tensorhap::canopen
