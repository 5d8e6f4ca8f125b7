// A full in-memory start-up, written as the master will do it, with the master core's own pieces: NMT reset
// communication and boot-up, SDO configuration of every drive with read-back (heartbeat producer and consumer,
// 0x6007, mode 10, rated and max torque, 0x60C2, the PDO communication and mapping parameters from pdo_map),
// NMT start, then a 1 kHz cycle (SYNC, master heartbeat, RPDO1 with next_controlword) that brings all three drives
// to operation enabled; then a joint torque through JointScaling moves the simulated device, and the TPDO
// positions track it.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <vector>

#include "rigsim_fixture.h"
#include "tensorhap/canopen/cia402.h"
#include "tensorhap/canopen/emcy.h"
#include "tensorhap/canopen/heartbeat.h"
#include "tensorhap/canopen/joint_scaling.h"
#include "tensorhap/canopen/pdo.h"

namespace tensorhap::rigsim::test {
namespace {

namespace od = canopen::od;
using canopen::DriveState;

constexpr std::uint8_t kMaster = 0x7F;

struct Write {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint8_t size;
  std::uint32_t value;
};

std::vector<Write> configuration(std::uint8_t node) {
  std::vector<Write> w;
  w.push_back({od::kProducerHeartbeatTime, 0, 2, 100});
  w.push_back({od::kConsumerHeartbeatTime, 1, 4, od::consumer_heartbeat_entry(kMaster, 300)});
  w.push_back({od::kAbortConnectionOptionCode, 0, 2, 1});
  w.push_back({od::kQuickStopOptionCode, 0, 2, 2});
  w.push_back({od::kModesOfOperation, 0, 1, static_cast<std::uint32_t>(od::kModeCyclicSynchronousTorque)});
  w.push_back({od::kMotorRatedTorque, 0, 4, 100});
  w.push_back({od::kMaxTorque, 0, 2, 1600});
  od::InterpolationPeriod ip{};
  od::interpolation_period(1000, ip);
  w.push_back({od::kInterpolationTimePeriod, od::kInterpolationSubValue, 1, ip.value});
  w.push_back({od::kInterpolationTimePeriod, od::kInterpolationSubIndex, 1, static_cast<std::uint8_t>(ip.index)});
  auto pdo = [&](std::uint16_t comm, std::uint16_t map, std::uint32_t cob, const std::uint32_t* entries,
                 std::uint8_t count) {
    w.push_back({comm, od::kPdoSubCobId, 4, od::kPdoCobIdInvalid | cob});
    w.push_back({map, od::kPdoSubMappingCount, 1, 0});
    for (std::uint8_t i = 0; i < count; ++i) w.push_back({map, static_cast<std::uint8_t>(i + 1), 4, entries[i]});
    w.push_back({map, od::kPdoSubMappingCount, 1, count});
    w.push_back({comm, od::kPdoSubTransmissionType, 1, od::kTransmissionSyncEvery1});
    w.push_back({comm, od::kPdoSubCobId, 4, cob});
  };
  pdo(od::rpdo_communication(1), od::rpdo_mapping(1), canopen::cob::rpdo(1, node), canopen::pdo_map::kRpdo1, 2);
  pdo(od::tpdo_communication(1), od::tpdo_mapping(1), canopen::cob::tpdo(1, node), canopen::pdo_map::kTpdo1, 2);
  pdo(od::tpdo_communication(2), od::tpdo_mapping(2), canopen::cob::tpdo(2, node), canopen::pdo_map::kTpdo2, 2);
  // Unused PDOs off.
  for (int n = 2; n <= 4; ++n)
    w.push_back({od::rpdo_communication(n), od::kPdoSubCobId, 4, od::kPdoCobIdInvalid | canopen::cob::rpdo(n, node)});
  for (int n = 3; n <= 4; ++n)
    w.push_back({od::tpdo_communication(n), od::kPdoSubCobId, 4, od::kPdoCobIdInvalid | canopen::cob::tpdo(n, node)});
  return w;
}

TEST(StartUp, MasterBringsThreeDrivesToOperationEnabledAndTorqueMovesTheDevice) {
  RigBench r;
  r.start();
  // ---- Boot-up of all three, then reset communication and boot-up again.
  auto boot_ups = [&](const std::vector<OutFrame>& v) {
    int n = 0;
    for (const OutFrame& f : v) {
      canopen::Heartbeat hb;
      n += canopen::decode_heartbeat(f.frame, hb) == canopen::NmtResult::kOk && hb.state == canopen::NmtState::kBootUp;
    }
    return n;
  };
  ASSERT_EQ(boot_ups(r.take()), 3);
  r.t += 10 * kMs;
  r.send(nmt(canopen::NmtCommand::kResetCommunication, 0));
  ASSERT_EQ(boot_ups(r.take()), 3);

  // ---- Configure with read-back.
  for (std::uint8_t node = 1; node <= 3; ++node) {
    for (const Write& w : configuration(node)) {
      std::uint8_t bytes[4];
      std::memcpy(bytes, &w.value, 4);
      const canopen::SdoResult wr = r.sdo(node, false, w.index, w.sub, bytes, w.size);
      ASSERT_EQ(wr.outcome, canopen::SdoOutcome::kOk)
          << "node " << int(node) << " " << std::hex << w.index << ":" << int(w.sub) << " abort 0x" << wr.abort_code
          << " " << canopen::sdo_abort_text(wr.abort_code);
      std::uint8_t back[4] = {};
      const canopen::SdoResult rd = r.sdo(node, true, w.index, w.sub, back, sizeof back);
      ASSERT_EQ(rd.outcome, canopen::SdoOutcome::kOk);
      ASSERT_EQ(rd.bytes, w.size);
      EXPECT_EQ(std::memcmp(back, bytes, w.size), 0) << std::hex << w.index << ":" << int(w.sub);
    }
    EXPECT_EQ(r.read<std::int8_t>(node, od::kModesOfOperationDisplay, 0), 10);
  }
  r.take();

  // ---- Start and run the cycle.
  r.send(nmt(canopen::NmtCommand::kStart, 0));
  std::vector<canopen::PdoCodec> codecs;
  std::vector<canopen::HeartbeatConsumer> watch;
  std::vector<canopen::JointScaling> scaling;
  for (std::uint8_t n = 1; n <= 3; ++n) {
    codecs.emplace_back(canopen::PdoCodecConfig{n, true});
    watch.emplace_back(canopen::HeartbeatConsumerConfig{n, 150000});
    canopen::JointScalingConfig jc = r.sim->scaling(n - 1).config();
    jc.rated_torque_Nm = 0.1;
    jc.max_torque_per_mille = 1600;
    scaling.emplace_back(jc);
  }
  std::array<canopen::DriveFeedback, 3> fb{};
  std::array<std::uint16_t, 3> cw{};
  std::array<std::int16_t, 3> torque{};
  canopen::HeartbeatProducer master_hb({kMaster, 100000});
  master_hb.start(r.t / 1000);
  int enabled_at = -1;
  rt::Vec3 q_enabled = rt::Vec3::Zero();
  for (int tick = 0; tick < 1500; ++tick) {
    r.t += kMs;
    CanFrame hb{};
    if (master_hb.poll(r.t / 1000, canopen::NmtState::kOperational, hb)) r.send(hb);
    for (std::size_t i = 0; i < 3; ++i) {
      cw[i] = canopen::next_controlword(canopen::decode_statusword(fb[i].statusword),
                                        canopen::DriveGoal::kEnableOperation, cw[i]);
      r.send(codecs[i].pack_command({cw[i], torque[i]}));
    }
    r.send(canopen::make_sync_frame());
    r.poll();
    for (const OutFrame& f : r.take()) {
      for (std::size_t i = 0; i < 3; ++i) {
        const canopen::PdoResult res = codecs[i].decode_feedback(f.frame, fb[i]);
        EXPECT_NE(res, canopen::PdoResult::kBadLength);
        watch[i].on_frame(f.frame, r.t / 1000);
      }
      canopen::Emcy e;
      EXPECT_NE(canopen::decode_emcy(f.frame, e), canopen::EmcyResult::kOk)
          << "unexpected EMCY " << std::hex << e.error_code;
    }
    bool all = true;
    for (std::size_t i = 0; i < 3; ++i) {
      all = all && canopen::decode_statusword(fb[i].statusword) == DriveState::kOperationEnabled;
      EXPECT_NE(watch[i].poll(r.t / 1000), canopen::HeartbeatEvent::kTimeout);
    }
    if (all && enabled_at < 0) {
      enabled_at = tick;
      q_enabled = r.sim->sim().q();
      // Joint torques: +0.05 N m on joint 1, -0.05 on joint 3 (through the master's scaling).
      EXPECT_EQ(scaling[0].torque_per_mille(0.05, torque[0]), canopen::TorqueStatus::kOk);
      EXPECT_EQ(scaling[2].torque_per_mille(-0.05, torque[2]), canopen::TorqueStatus::kOk);
    }
  }
  ASSERT_GE(enabled_at, 0) << "not all drives reached operation enabled";
  EXPECT_LT(enabled_at, 10) << "shutdown, switch on, enable operation: a few cycles";
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_TRUE(watch[i].active());
    EXPECT_EQ(watch[i].state(), canopen::NmtState::kOperational);
  }
  const rt::Vec3 q = r.sim->sim().q();
  EXPECT_GT(q[0] - q_enabled[0], 0.01) << "joint 1 moved with its torque";
  EXPECT_LT(q[2] - q_enabled[2], -0.01) << "joint 3 moved the other way";
  // The master's view of the positions matches the sim (within a count, one cycle late at most).
  for (std::size_t i = 0; i < 3; ++i) {
    const double step = 2 * 3.14159265358979 / (4000.0 * scaling[i].config().gear_ratio);
    EXPECT_NEAR(scaling[i].angle_rad(fb[i].position_counts), q[static_cast<int>(i)],
                std::abs(r.sim->sim().qd()[static_cast<int>(i)]) * 2e-3 + step)
        << i;
  }
  // The torque actual value says what the drives apply.
  EXPECT_EQ(fb[0].torque_actual_per_mille, torque[0]);
  EXPECT_EQ(fb[2].torque_actual_per_mille, torque[2]);
  EXPECT_NEAR(scaling[0].joint_torque_Nm(fb[0].torque_actual_per_mille), 0.05, 1e-3);
}

}  // namespace
}  // namespace tensorhap::rigsim::test
