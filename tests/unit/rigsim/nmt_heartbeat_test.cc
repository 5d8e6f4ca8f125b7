// NMT slave and heartbeat of a DriveNode: boot-up, the NMT commands and what each state answers, the producer's
// period (0x1017), the consumer (0x1016): timeout -> EMCY 0x8130 and the 0x6007 reaction within the consumer time,
// recovery -> "error reset" EMCY. Heartbeats are decoded with the master core's own functions.
#include <gtest/gtest.h>

#include "malloc_guard.h"
#include "rigsim_fixture.h"
#include "tensorhap/canopen/emcy.h"
#include "tensorhap/canopen/heartbeat.h"
#include "tensorhap/canopen/nmt.h"

namespace tensorhap::rigsim::test {
namespace {

namespace od = canopen::od;
using canopen::DriveState;
using canopen::NmtCommand;
using canopen::NmtState;

constexpr std::uint8_t kNode = 3;
constexpr std::uint8_t kMaster = 0x7F;

DriveNodeConfig config() {
  DriveNodeConfig c;
  c.node_id = kNode;
  return c;
}

CanFrame heartbeat(std::uint8_t node, NmtState s) {
  CanFrame f{};
  canopen::make_heartbeat_frame(node, s, f);
  return f;
}

std::vector<canopen::Emcy> emcys(const std::vector<OutFrame>& v) {
  std::vector<canopen::Emcy> out;
  for (const OutFrame& f : v) {
    canopen::Emcy e;
    if (canopen::decode_emcy(f.frame, e) == canopen::EmcyResult::kOk) out.push_back(e);
  }
  return out;
}

void enable(NodeBench& b) {
  for (std::uint16_t cw : {canopen::controlword::kShutdown, canopen::controlword::kSwitchOnCommand,
                           canopen::controlword::kEnableOperation})
    ASSERT_EQ(sdo_write<std::uint16_t>(b, od::kControlword, 0, cw).outcome, canopen::SdoOutcome::kOk);
  ASSERT_EQ(b.node.drive_state(), DriveState::kOperationEnabled);
}

TEST(NmtSlave, BootUpMessageAndPreOperational) {
  NodeBench b(config());
  EXPECT_EQ(b.node.nmt_state(), NmtState::kUnknown);
  b.power_on();
  const auto out = b.take();
  ASSERT_EQ(out.size(), 1U);
  canopen::Heartbeat hb;
  ASSERT_EQ(canopen::decode_heartbeat(out[0].frame, hb), canopen::NmtResult::kOk);
  EXPECT_EQ(hb.node, kNode);
  EXPECT_EQ(hb.state, NmtState::kBootUp);
  EXPECT_EQ(b.node.nmt_state(), NmtState::kPreOperational);
  EXPECT_EQ(b.node.drive_state(), DriveState::kSwitchOnDisabled);
}

TEST(NmtSlave, CommandsMoveTheStateAndStoppedAnswersOnlyNmt) {
  NodeBench b(config());
  b.power_on();
  b.take();
  b.send(nmt(NmtCommand::kStart, kNode));
  EXPECT_EQ(b.node.nmt_state(), NmtState::kOperational);
  b.send(nmt(NmtCommand::kEnterPreOperational, 0));  // 0: all nodes
  EXPECT_EQ(b.node.nmt_state(), NmtState::kPreOperational);
  b.send(nmt(NmtCommand::kStart, kNode + 1));  // another node
  EXPECT_EQ(b.node.nmt_state(), NmtState::kPreOperational);
  b.send(nmt(NmtCommand::kStop, kNode));
  EXPECT_EQ(b.node.nmt_state(), NmtState::kStopped);
  std::uint8_t buf[8];
  canopen::SdoClient client({kNode, 1000});
  CanFrame req{};
  client.start_upload(0x1000, 0, buf, sizeof buf, b.t / 1000, req);
  b.send(req);
  EXPECT_TRUE(b.take().empty()) << "stopped: no SDO";
  CanFrame sync = canopen::make_sync_frame();
  b.send(sync);
  EXPECT_TRUE(b.take().empty());
  b.send(nmt(NmtCommand::kStart, kNode));  // stopped -> operational
  EXPECT_EQ(b.node.nmt_state(), NmtState::kOperational);
  CanFrame bad = nmt(NmtCommand::kStop, kNode);
  bad.len = 1;
  b.send(bad);
  EXPECT_EQ(b.node.nmt_state(), NmtState::kOperational) << "an NMT frame is 2 bytes";
}

TEST(NmtSlave, ResetNodeRestoresEverythingResetCommunicationOnlyTheCommunicationObjects) {
  NodeBench b(config());
  b.power_on();
  b.take();
  ASSERT_EQ(sdo_write<std::uint16_t>(b, od::kProducerHeartbeatTime, 0, 100).outcome, canopen::SdoOutcome::kOk);
  ASSERT_EQ(sdo_write<std::int16_t>(b, od::kQuickStopOptionCode, 0, 6).outcome, canopen::SdoOutcome::kOk);
  ASSERT_EQ(sdo_write<std::uint16_t>(b, od::kControlword, 0, canopen::controlword::kShutdown).outcome,
            canopen::SdoOutcome::kOk);
  b.send(nmt(NmtCommand::kResetCommunication, kNode));
  auto out = b.take();
  ASSERT_EQ(out.size(), 1U);
  EXPECT_EQ(out[0].frame.id, canopen::cob::heartbeat(kNode));
  EXPECT_EQ(out[0].frame.data[0], 0x00);  // boot-up
  EXPECT_EQ(b.node.heartbeat_producer_ms(), 0);
  EXPECT_EQ(sdo_read<std::int16_t>(b, od::kQuickStopOptionCode, 0), 6) << "application objects survive";
  EXPECT_EQ(b.node.drive_state(), DriveState::kReadyToSwitchOn);
  b.send(nmt(NmtCommand::kResetNode, 0));
  out = b.take();
  ASSERT_EQ(out.size(), 1U);
  EXPECT_EQ(out[0].frame.data[0], 0x00);
  EXPECT_EQ(sdo_read<std::int16_t>(b, od::kQuickStopOptionCode, 0), 2);
  EXPECT_EQ(b.node.drive_state(), DriveState::kSwitchOnDisabled);
  EXPECT_EQ(b.node.stats().boot_ups, 3U);
}

TEST(HeartbeatProducer, PeriodFrom0x1017AndStateByte) {
  DriveNodeConfig c = config();
  c.heartbeat_producer_ms = 50;
  NodeBench b(c);
  b.power_on();
  b.take();
  const std::int64_t t_boot = b.t;
  EXPECT_EQ(b.node.next_event_ns(), t_boot + 50 * kMs) << "the first heartbeat one period after boot-up";
  // A consumer from the master core watches it, with a consumer time of 1.5 periods.
  canopen::HeartbeatConsumer watch({kNode, 75000});
  std::vector<std::int64_t> times;
  for (int ms = 1; ms <= 500; ++ms) {
    b.t = t_boot + ms * kMs;
    if (ms == 220) b.send(nmt(NmtCommand::kStart, kNode));
    b.poll();
    for (const OutFrame& f : b.take()) {
      watch.on_frame(f.frame, b.t / 1000);
      times.push_back(b.t);
    }
    EXPECT_NE(watch.poll(b.t / 1000), canopen::HeartbeatEvent::kTimeout) << ms;
  }
  ASSERT_EQ(times.size(), 10U);
  for (std::size_t i = 0; i < times.size(); ++i)
    EXPECT_EQ(times[i], t_boot + static_cast<std::int64_t>(i + 1) * 50 * kMs);
  EXPECT_EQ(watch.state(), NmtState::kOperational);
  // 0x1017 = 0 stops it; a new value restarts it one period after the write.
  ASSERT_EQ(sdo_write<std::uint16_t>(b, od::kProducerHeartbeatTime, 0, 0).outcome, canopen::SdoOutcome::kOk);
  b.t += 200 * kMs;
  b.poll();
  EXPECT_TRUE(b.take().empty());
  ASSERT_EQ(sdo_write<std::uint16_t>(b, od::kProducerHeartbeatTime, 0, 20).outcome, canopen::SdoOutcome::kOk);
  EXPECT_EQ(b.node.next_heartbeat_ns(), b.t + 20 * kMs);
}

TEST(HeartbeatConsumer, TimeoutTorqueOffAndEmcyWithinTheConsumerTime) {
  for (std::int16_t option : {1, 2, 3}) {
    NodeBench b(config());
    b.power_on();
    b.take();
    ASSERT_EQ(sdo_write<std::int16_t>(b, od::kAbortConnectionOptionCode, 0, option).outcome, canopen::SdoOutcome::kOk);
    ASSERT_EQ(
        sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 1, od::consumer_heartbeat_entry(kMaster, 100)).outcome,
        canopen::SdoOutcome::kOk);
    ASSERT_EQ(sdo_write<std::int8_t>(b, od::kModesOfOperation, 0, 10).outcome, canopen::SdoOutcome::kOk);
    enable(b);
    b.send(nmt(NmtCommand::kStart, kNode));
    ASSERT_EQ(sdo_write<std::int16_t>(b, od::kTargetTorque, 0, 300).outcome, canopen::SdoOutcome::kOk);
    EXPECT_EQ(b.node.torque_per_mille(), 300);
    // No heartbeat heard yet: no monitoring, no timeout (CiA 301).
    b.t += 500 * kMs;
    b.poll();
    EXPECT_TRUE(b.take().empty());
    // Master heartbeats every 50 ms, then silence after t_last.
    for (int i = 0; i < 5; ++i) {
      b.t += 50 * kMs;
      b.send(heartbeat(kMaster, NmtState::kOperational));
      b.poll();
    }
    const std::int64_t t_last = b.t;
    EXPECT_TRUE(b.take().empty());
    EXPECT_EQ(b.node.next_event_ns(), t_last + 100 * kMs + 1000);
    b.t = t_last + 100 * kMs;
    b.poll();
    EXPECT_TRUE(b.take().empty()) << "exactly at the consumer time: in time";
    EXPECT_EQ(b.node.torque_per_mille(), 300);
    b.t = t_last + 100 * kMs + 1000;
    b.poll();
    const auto e = emcys(b.take());
    ASSERT_GE(e.size(), 1U);
    EXPECT_EQ(e[0].error_code, canopen::emcy_code::kLifeGuardOrHeartbeat);
    EXPECT_EQ(e[0].error_register & canopen::error_register::kCommunication, canopen::error_register::kCommunication);
    EXPECT_EQ(b.node.torque_per_mille(), 0) << "option " << option << ": torque off at the timeout";
    const DriveState s = b.node.drive_state();
    if (option == 1) {
      EXPECT_TRUE(s == DriveState::kFaultReactionActive || s == DriveState::kFault);
    } else if (option == 2) {
      EXPECT_EQ(s, DriveState::kSwitchOnDisabled);
    } else {  // quick stop; the motor already stands still, so 0x605A = 2 completes it (12) at once
      EXPECT_TRUE(s == DriveState::kQuickStopActive || s == DriveState::kSwitchOnDisabled);
      EXPECT_EQ(b.node.state_machine().last_transition(), 12);
    }
    EXPECT_EQ(b.node.stats().consumer_timeouts, 1U);
    // Recovery clears the communication error; with no other error an "error reset" EMCY follows.
    b.t += 10 * kMs;
    b.send(heartbeat(kMaster, NmtState::kOperational));
    const auto r = emcys(b.take());
    if (option == 1) {
      EXPECT_TRUE(r.empty()) << "the drive fault is still latched";
      EXPECT_EQ(b.node.error_code(), canopen::emcy_code::kLifeGuardOrHeartbeat);
    } else {
      ASSERT_EQ(r.size(), 1U);
      EXPECT_EQ(r[0].error_code, canopen::emcy_code::kErrorReset);
      EXPECT_EQ(r[0].error_register, 0);
    }
  }
}

TEST(HeartbeatConsumer, OptionZeroOnlyReports) {
  NodeBench b(config());
  b.power_on();
  ASSERT_EQ(sdo_write<std::int16_t>(b, od::kAbortConnectionOptionCode, 0, 0).outcome, canopen::SdoOutcome::kOk);
  ASSERT_EQ(
      sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 2, od::consumer_heartbeat_entry(kMaster, 20)).outcome,
      canopen::SdoOutcome::kOk);
  enable(b);
  b.take();
  b.send(heartbeat(kMaster, NmtState::kOperational));
  b.t += 21 * kMs;
  b.poll();
  EXPECT_EQ(emcys(b.take()).size(), 1U);
  EXPECT_EQ(b.node.drive_state(), DriveState::kOperationEnabled);
  EXPECT_NE(b.node.error_register() & canopen::error_register::kCommunication, 0);
}

TEST(HeartbeatConsumer, NoAllocationPerFrameAndPoll) {
  DriveNodeConfig c = config();
  c.heartbeat_producer_ms = 10;
  NodeBench b(c);
  b.power_on();
  ASSERT_EQ(
      sdo_write<std::uint32_t>(b, od::kConsumerHeartbeatTime, 1, od::consumer_heartbeat_entry(kMaster, 30)).outcome,
      canopen::SdoOutcome::kOk);
  b.send(nmt(NmtCommand::kStart, kNode));
  const CanFrame hb = heartbeat(kMaster, NmtState::kOperational);
  const CanFrame sync = canopen::make_sync_frame();
  tensorhap::test::NoAllocScope no_alloc;
  for (int i = 0; i < 2000; ++i) {
    b.t += kMs;
    if (i < 1000 && i % 10 == 0) b.node.on_frame(hb, b.t, b.box);
    b.node.on_frame(sync, b.t, b.box);
    b.node.poll(b.t, b.box);
    b.box.clear();
  }
  EXPECT_EQ(b.node.stats().consumer_timeouts, 1U);
}

}  // namespace
}  // namespace tensorhap::rigsim::test
