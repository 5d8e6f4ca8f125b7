// Heartbeat consumer timeout edges and events; producer schedule.
#include "tensorhap/canopen/heartbeat.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "malloc_guard.h"

namespace tensorhap::canopen {
namespace {

constexpr std::uint8_t kNode = 3;
constexpr std::int64_t kTimeUs = 100000;  // 100 ms consumer time

CanFrame hb(std::uint8_t node, std::uint8_t state) {
  CanFrame f = make_frame(0x700U + node, 1);
  f.data[0] = state;
  return f;
}

HeartbeatConsumer consumer() { return HeartbeatConsumer({kNode, kTimeUs}); }

TEST(HeartbeatConsumer, ConfigIsValidated) {
  try {
    HeartbeatConsumer c({0, kTimeUs});
    FAIL() << "node 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("node_id"), std::string::npos) << e.what();
  }
  try {
    HeartbeatConsumer c({kNode, 0});
    FAIL() << "time 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("consumer_time_us"), std::string::npos) << e.what();
  }
  EXPECT_THROW(HeartbeatConsumer({128, kTimeUs}), std::invalid_argument);
  EXPECT_THROW(HeartbeatConsumer({kNode, 65535LL * 1000 + 1}), std::invalid_argument);
  EXPECT_NO_THROW(HeartbeatConsumer({kNode, 65535LL * 1000}));
}

TEST(HeartbeatConsumer, NoTimeoutBeforeFirstHeartbeat) {
  HeartbeatConsumer c = consumer();
  EXPECT_EQ(c.poll(10 * kTimeUs), HeartbeatEvent::kNone);
  EXPECT_FALSE(c.active());
  EXPECT_EQ(c.state(), NmtState::kUnknown);
}

TEST(HeartbeatConsumer, TimeoutEdgeExactlyAtLimitIsInTime) {
  HeartbeatConsumer c = consumer();
  const std::int64_t t0 = 1'000'000;
  EXPECT_EQ(c.on_frame(hb(kNode, 0x7F), t0), HeartbeatEvent::kFirst);
  EXPECT_EQ(c.poll(t0 + kTimeUs), HeartbeatEvent::kNone);  // exactly at the limit: still in time
  EXPECT_FALSE(c.timed_out());
  EXPECT_EQ(c.poll(t0 + kTimeUs + 1), HeartbeatEvent::kTimeout);  // one microsecond later: timeout
  EXPECT_TRUE(c.timed_out());
  EXPECT_EQ(c.poll(t0 + kTimeUs + 2), HeartbeatEvent::kNone);  // reported once
  EXPECT_EQ(c.timeout_count(), 1U);
}

TEST(HeartbeatConsumer, HeartbeatAtTheLimitRearms) {
  HeartbeatConsumer c = consumer();
  EXPECT_EQ(c.on_frame(hb(kNode, 0x05), 0), HeartbeatEvent::kFirst);
  EXPECT_EQ(c.on_frame(hb(kNode, 0x05), kTimeUs), HeartbeatEvent::kNone);  // in time, same state
  EXPECT_EQ(c.poll(2 * kTimeUs), HeartbeatEvent::kNone);
  EXPECT_EQ(c.poll(2 * kTimeUs + 1), HeartbeatEvent::kTimeout);
}

TEST(HeartbeatConsumer, EventsStateChangeRecoveryAndBootUp) {
  HeartbeatConsumer c = consumer();
  EXPECT_EQ(c.on_frame(hb(kNode, 0x7F), 0), HeartbeatEvent::kFirst);
  EXPECT_EQ(c.on_frame(hb(kNode, 0x05), 10), HeartbeatEvent::kStateChanged);
  EXPECT_EQ(c.state(), NmtState::kOperational);
  EXPECT_EQ(c.poll(10 + kTimeUs + 1), HeartbeatEvent::kTimeout);
  EXPECT_EQ(c.on_frame(hb(kNode, 0x05), 500000), HeartbeatEvent::kRecovered);
  EXPECT_FALSE(c.timed_out());
  EXPECT_EQ(c.on_frame(hb(kNode, 0x00), 500010), HeartbeatEvent::kBootUp);  // the drive reset itself
  EXPECT_EQ(c.state(), NmtState::kBootUp);
  EXPECT_EQ(c.last_heartbeat_us(), 500010);
}

TEST(HeartbeatConsumer, IgnoresOtherNodesAndCountsMalformed) {
  HeartbeatConsumer c = consumer();
  EXPECT_EQ(c.on_frame(hb(kNode + 1, 0x05), 0), HeartbeatEvent::kNone);
  EXPECT_EQ(c.on_frame(make_frame(0x185, 1), 0), HeartbeatEvent::kNone);
  EXPECT_FALSE(c.active());
  EXPECT_EQ(c.on_frame(hb(kNode, 0x33), 0), HeartbeatEvent::kMalformed);
  EXPECT_EQ(c.on_frame(make_frame(0x700U + kNode, 2), 0), HeartbeatEvent::kMalformed);
  EXPECT_EQ(c.malformed_count(), 2U);
  EXPECT_FALSE(c.active());  // a malformed frame is not a sign of life
}

TEST(HeartbeatConsumer, ClockSteppingBackIsNoTimeout) {
  HeartbeatConsumer c = consumer();
  c.on_frame(hb(kNode, 0x05), 5'000'000);
  EXPECT_EQ(c.poll(0), HeartbeatEvent::kNone);
  c.reset();
  EXPECT_FALSE(c.active());
  EXPECT_EQ(c.poll(100'000'000), HeartbeatEvent::kNone);
}

TEST(HeartbeatProducer, ScheduleIsDriftFreeAndSkipsBursts) {
  EXPECT_THROW(HeartbeatProducer({0, 1000}), std::invalid_argument);
  EXPECT_THROW(HeartbeatProducer({1, 0}), std::invalid_argument);
  HeartbeatProducer p({0x7F, 50000});
  CanFrame f{};
  EXPECT_FALSE(p.poll(0, NmtState::kOperational, f));  // not started
  p.start(1000);
  EXPECT_FALSE(p.due(999));
  ASSERT_TRUE(p.poll(1000, NmtState::kOperational, f));
  EXPECT_EQ(f.id, 0x77FU);
  EXPECT_EQ(f.len, 1);
  EXPECT_EQ(f.data[0], 0x05);
  EXPECT_EQ(p.next_due_us(), 51000);
  EXPECT_FALSE(p.poll(50999, NmtState::kOperational, f));
  ASSERT_TRUE(p.poll(51200, NmtState::kOperational, f));         // late by 200 us
  EXPECT_EQ(p.next_due_us(), 101000);                            // no drift
  ASSERT_TRUE(p.poll(1'000'000, NmtState::kPreOperational, f));  // a long stall
  EXPECT_EQ(f.data[0], 0x7F);
  EXPECT_EQ(p.next_due_us(), 1'050'000);  // restarts from now: one heartbeat, not a burst
  EXPECT_FALSE(p.poll(1'000'001, NmtState::kPreOperational, f));
}

TEST(Heartbeat, PerTickMethodsDoNotAllocate) {
  HeartbeatConsumer c = consumer();
  HeartbeatProducer p({1, 10000});
  p.start(0);
  const CanFrame in = hb(kNode, 0x05);
  CanFrame out{};
  int sent = 0;
  {
    test::NoAllocScope guard;
    for (std::int64_t t = 0; t < 1'000'000; t += 1000) {
      if (t % 50000 == 0) c.on_frame(in, t);
      c.poll(t);
      if (p.poll(t, NmtState::kOperational, out)) ++sent;
    }
  }
  EXPECT_EQ(sent, 100);
  EXPECT_EQ(c.timeout_count(), 0U);
}

}  // namespace
}  // namespace tensorhap::canopen
