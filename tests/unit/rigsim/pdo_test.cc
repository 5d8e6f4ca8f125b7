// Process data through RigSimulation: SYNC -> TPDOs decoded with the master's PdoCodec (canopen/pdo.h) and
// scaled back with its JointScaling to the sim's joint angles (inverse direction, offset); RPDO controlword +
// target torque -> the sim's motor torque (per mille of 0x6076, clamped by 0x6072, only in operation enabled
// with mode 10, applied at the SYNC after reception); a remapped TPDO2 with the torque actual value; RPDO length
// errors; no allocation per cycle.
#include <gtest/gtest.h>

#include <cmath>

#include "malloc_guard.h"
#include "rigsim_fixture.h"
#include "tensorhap/canopen/cia402.h"
#include "tensorhap/canopen/emcy.h"
#include "tensorhap/canopen/pdo.h"

namespace tensorhap::rigsim::test {
namespace {

namespace od = canopen::od;
using canopen::DriveState;
using canopen::PdoCodec;

void all_operational(RigBench& r) {
  r.send(nmt(canopen::NmtCommand::kStart, 0));
  for (std::size_t i = 0; i < r.sim->node_count(); ++i)
    ASSERT_EQ(r.sim->node(i).nmt_state(), canopen::NmtState::kOperational);
}

void enable_all(RigBench& r) {
  for (std::uint8_t n = 1; n <= 3; ++n) {
    ASSERT_TRUE(r.write<std::int8_t>(n, od::kModesOfOperation, 0, 10));
    for (std::uint16_t cw : {canopen::controlword::kShutdown, canopen::controlword::kSwitchOnCommand,
                             canopen::controlword::kEnableOperation})
      ASSERT_TRUE(r.write<std::uint16_t>(n, od::kControlword, 0, cw));
    ASSERT_EQ(r.sim->find_node(n)->drive_state(), DriveState::kOperationEnabled);
  }
}

TEST(RigSimulationPdo, SyncSendsTpdosThatTheMasterDecodesToTheSimsJointAngles) {
  RigBench r([](const rt::Device&, drivers::SimRigConfig& sc, RigSimulationConfig& rc) {
    sc.q0 = rt::Vec3(0.1, 0.2, -0.15);
    rc.joints[1].direction = -1;  // an encoder counting the other way
    rc.joints[2].offset_rad = 0.05;
  });
  r.start();
  const auto boot = r.take();
  ASSERT_EQ(boot.size(), 3U);  // three boot-up messages
  all_operational(r);
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  const auto out = r.take();
  ASSERT_EQ(out.size(), 6U);  // TPDO1 + TPDO2 of each node
  for (std::uint8_t n = 1; n <= 3; ++n) {
    const PdoCodec codec({n, false});
    canopen::DriveFeedback fb;
    int tpdo1 = 0, tpdo2 = 0;
    for (const OutFrame& f : out) {
      const canopen::PdoResult res = codec.decode_feedback(f.frame, fb);
      tpdo1 += res == canopen::PdoResult::kTpdo1;
      tpdo2 += res == canopen::PdoResult::kTpdo2;
      EXPECT_NE(res, canopen::PdoResult::kBadLength);
    }
    EXPECT_EQ(tpdo1, 1);
    EXPECT_EQ(tpdo2, 1);
    EXPECT_EQ(canopen::decode_statusword(fb.statusword), DriveState::kSwitchOnDisabled);
    const canopen::JointScaling master(r.sim->scaling(n - 1).config());
    const double q = r.sim->sim().q()[n - 1];
    const double step = 2 * 3.14159265358979 / (4000.0 * master.config().gear_ratio);
    EXPECT_NEAR(master.angle_rad(fb.position_counts), q, 0.51 * step) << "node " << int(n);
    EXPECT_EQ(fb.velocity_counts_s, 0);
  }
  EXPECT_LT(r.sim->find_node(2)->state_machine().statusword(), 0x0300);
}

TEST(RigSimulationPdo, NoTpdosOutsideOperational) {
  RigBench r;
  r.start();
  r.take();
  r.send(canopen::make_sync_frame());
  EXPECT_TRUE(r.take().empty());
}

TEST(RigSimulationPdo, RpdoTorqueBecomesMotorTorqueScaledAndClamped) {
  RigBench r;
  r.start();
  r.take();
  enable_all(r);
  all_operational(r);
  const double rated_Nm = 0.1;                       // 0x6076 = 100 mN m
  const std::int16_t targets[] = {500, -250, 2000};  // node 3 asks beyond 0x6072 = 1600
  for (std::uint8_t n = 1; n <= 3; ++n)
    r.send(PdoCodec({n, false}).pack_command({canopen::controlword::kEnableOperation, targets[n - 1]}));
  EXPECT_EQ(r.sim->commanded_motor_torque_Nm(), rt::Vec3::Zero()) << "synchronous RPDOs wait for the SYNC";
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  const rt::Vec3 tau = r.sim->commanded_motor_torque_Nm();
  EXPECT_NEAR(tau[0], 0.5 * rated_Nm, 1e-12);
  EXPECT_NEAR(tau[1], -0.25 * rated_Nm, 1e-12);
  EXPECT_NEAR(tau[2], 1.6 * rated_Nm, 1e-12);
  EXPECT_EQ(r.sim->find_node(3)->statusword() & canopen::statusword::kInternalLimitActive,
            canopen::statusword::kInternalLimitActive);
  EXPECT_EQ(r.sim->find_node(1)->statusword() & canopen::statusword::kInternalLimitActive, 0);
  // The physics sees it: joint 1 accelerates in the commanded direction, joint 2 the other way.
  for (int i = 0; i < 20; ++i) {
    r.t += kMs;
    r.send(canopen::make_sync_frame());
  }
  EXPECT_GT(r.sim->sim().qd()[0], 0.0);
  EXPECT_LT(r.sim->sim().qd()[1], 0.0);
  // A new 0x6072 clamps harder; disable operation (0x07) takes the torque away.
  ASSERT_TRUE(r.write<std::uint16_t>(1, od::kMaxTorque, 0, 100));
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  EXPECT_NEAR(r.sim->commanded_motor_torque_Nm()[0], 0.1 * rated_Nm, 1e-12);
  r.send(PdoCodec({1, false}).pack_command({canopen::controlword::kSwitchOnCommand, 500}));
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  EXPECT_EQ(r.sim->find_node(1)->drive_state(), DriveState::kSwitchedOn);
  EXPECT_EQ(r.sim->commanded_motor_torque_Nm()[0], 0.0);
}

TEST(RigSimulationPdo, TorqueNeedsModeTenAndOperationEnabled) {
  RigBench r;
  r.start();
  r.take();
  all_operational(r);
  const PdoCodec codec({1, false});
  // Walk node 1 up by RPDO (no mode set yet).
  for (std::uint16_t cw : {canopen::controlword::kShutdown, canopen::controlword::kSwitchOnCommand,
                           canopen::controlword::kEnableOperation}) {
    r.send(codec.pack_command({cw, 400}));
    r.t += kMs;
    r.send(canopen::make_sync_frame());
  }
  EXPECT_EQ(r.sim->find_node(1)->drive_state(), DriveState::kOperationEnabled);
  EXPECT_EQ(r.sim->commanded_motor_torque_Nm()[0], 0.0) << "0x6061 is not 10 yet";
  ASSERT_TRUE(r.write<std::int8_t>(1, od::kModesOfOperation, 0, 10));
  r.send(codec.pack_command({canopen::controlword::kEnableOperation, 400}));
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  EXPECT_NEAR(r.sim->commanded_motor_torque_Nm()[0], 0.04, 1e-12);
}

TEST(RigSimulationPdo, RemappedTpdo2CarriesTheTorqueActualValue) {
  RigBench r;
  r.start();
  r.take();
  const std::uint16_t comm = od::tpdo_communication(2), map = od::tpdo_mapping(2);
  ASSERT_TRUE(r.write<std::uint32_t>(2, comm, 1, od::kPdoCobIdInvalid | canopen::cob::tpdo(2, 2)));
  ASSERT_TRUE(r.write<std::uint8_t>(2, map, 0, 0));
  ASSERT_TRUE(r.write<std::uint32_t>(2, map, 1, canopen::pdo_map::kTpdo2[0]));
  ASSERT_TRUE(r.write<std::uint32_t>(2, map, 2, canopen::pdo_map::kTpdo2[1]));
  ASSERT_TRUE(r.write<std::uint8_t>(2, map, 0, 2));
  ASSERT_TRUE(r.write<std::uint32_t>(2, comm, 1, canopen::cob::tpdo(2, 2)));
  enable_all(r);
  all_operational(r);
  const PdoCodec codec({2, true});
  r.send(codec.pack_command({canopen::controlword::kEnableOperation, -700}));
  r.t += kMs;
  r.send(canopen::make_sync_frame());  // applies the RPDO (after sending the TPDOs)
  r.take();
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  canopen::DriveFeedback fb;
  int decoded = 0;
  for (const OutFrame& f : r.take()) decoded += codec.decode_feedback(f.frame, fb) == canopen::PdoResult::kTpdo2;
  EXPECT_EQ(decoded, 1);
  EXPECT_EQ(fb.torque_actual_per_mille, -700);
}

TEST(RigSimulationPdo, EveryNthSyncForTransmissionTypeN) {
  RigBench r;
  r.start();
  ASSERT_TRUE(r.write<std::uint8_t>(1, od::tpdo_communication(2), 2, 3));
  all_operational(r);
  r.take();
  int tpdo2 = 0;
  for (int i = 0; i < 9; ++i) {
    r.t += kMs;
    r.send(canopen::make_sync_frame());
    tpdo2 += static_cast<int>(frames_with_id(r.take(), canopen::cob::tpdo(2, 1)).size());
  }
  EXPECT_EQ(tpdo2, 3);
}

TEST(RigSimulationPdo, RpdoLengthErrorIsReportedAndIgnored) {
  RigBench r;
  r.start();
  enable_all(r);
  all_operational(r);
  r.take();
  CanFrame f = PdoCodec({1, false}).pack_command({canopen::controlword::kEnableOperation, 900});
  f.len = 3;
  r.send(f);
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  canopen::Emcy e;
  int emcy = 0;
  for (const OutFrame& o : r.take())
    if (canopen::decode_emcy(o.frame, e) == canopen::EmcyResult::kOk) {
      ++emcy;
      EXPECT_EQ(e.error_code, canopen::emcy_code::kPdoLengthError);
    }
  EXPECT_EQ(emcy, 1);
  EXPECT_EQ(r.sim->commanded_motor_torque_Nm()[0], 0.0);
  EXPECT_EQ(r.sim->find_node(1)->stats().rpdo_length_errors, 1U);
}

TEST(RigSimulationPdo, NoAllocationPerCycle) {
  RigBench r;
  r.start();
  enable_all(r);
  all_operational(r);
  r.take();
  const PdoCodec codecs[] = {PdoCodec({1, false}), PdoCodec({2, false}), PdoCodec({3, false})};
  const CanFrame sync = canopen::make_sync_frame();
  OutFrame o;
  tensorhap::test::NoAllocScope no_alloc;
  for (int i = 0; i < 3000; ++i) {
    r.t += kMs;
    for (const PdoCodec& c : codecs)
      r.sim->on_frame(c.pack_command({canopen::controlword::kEnableOperation, static_cast<std::int16_t>(i % 200)}),
                      r.t);
    r.sim->on_frame(sync, r.t);
    r.sim->poll(r.t);
    while (r.sim->outbox().pop(o)) {
    }
  }
  EXPECT_EQ(r.sim->find_node(3)->stats().syncs, 3000U);
}

}  // namespace
}  // namespace tensorhap::rigsim::test
