// The CANopen master and the can rig against three simulated CiA 402 drives (drivers/rigsim's DriveNode, the other
// side's code) on an in-memory bus, with synthetic time: the start-up sequence with read-back, cyclic torque and
// feedback, heartbeat loss in both directions, drive faults, bus-off and recovery, send-queue refusals, bad
// configurations, and no allocation on the cyclic path.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "malloc_guard.h"
#include "tensorhap/can/can_rig.h"
#include "tensorhap/can/master.h"
#include "tensorhap/can/transport.h"
#include "tensorhap/canopen/cia402.h"
#include "tensorhap/canopen/object_dictionary.h"
#include "tensorhap/rigsim/drive_node.h"
#include "tensorhap/rigsim/outbox.h"

namespace tensorhap::can {
namespace {

using canopen::CanFrame;
using canopen::DriveState;

constexpr std::int64_t kPeriodUs = 1000;
constexpr std::uint32_t kRatedMNm[3] = {125, 150, 150};

MasterConfig master_config() {
  MasterConfig m;
  m.master_node_id = 100;
  for (int j = 0; j < 3; ++j) {
    DriveConfig d;
    d.node_id = static_cast<std::uint8_t>(j + 1);
    d.scaling.counts_per_motor_rev = 4000;
    d.scaling.gear_ratio = 10 + j;
    d.scaling.direction = j == 1 ? -1 : 1;
    d.scaling.offset_rad = 0.1 * j;
    d.scaling.rated_torque_Nm = kRatedMNm[j] / 1000.0;
    d.scaling.max_torque_per_mille = 900;
    m.drives.push_back(d);
  }
  m.sync_period_us = kPeriodUs;
  m.deadman_drive = 0;
  m.deadman_statusword_bit = 14;
  return m;
}

rigsim::DriveNodeConfig drive_config(int j, std::uint32_t rated_mNm) {
  rigsim::DriveNodeConfig c;
  c.node_id = static_cast<std::uint8_t>(j + 1);
  c.rated_torque_mNm = rated_mNm;
  c.deadman_statusword_bit = 14;
  return c;
}

// Master (a CanRig on one endpoint) and N drives (on another), stepped in 50 us slices of synthetic time.
struct Bench {
  explicit Bench(MasterConfig m = master_config(), int num_drives = 3, std::uint32_t rated1 = kRatedMNm[1]) {
    bus.record(true);
    master_ep = bus.add_endpoint();
    drive_ep = bus.add_endpoint();
    CanRigConfig rc;
    rc.master = std::move(m);
    rig = std::make_unique<CanRig>(rc, std::make_unique<TransportRef>(*master_ep));
    for (int j = 0; j < num_drives; ++j)
      drives.push_back(std::make_unique<rigsim::DriveNode>(drive_config(j, j == 1 ? rated1 : kRatedMNm[j])));
    for (auto& d : drives) {
      d->set_digital_inputs(rigsim::kDigitalInputEnable);
      d->power_on(t_ns(), box);
    }
    pump_drives();
  }

  std::int64_t t_ns() const { return t_us * 1000; }

  // Drives see every frame on the bus, run their timers and transmit.
  void pump_drives() {
    CanFrame f;
    while (drive_ep->receive(&f))
      for (auto& d : drives) d->on_frame(f, t_ns(), box);
    for (auto& d : drives) d->poll(t_ns(), box);
    rigsim::OutFrame o;
    while (box.pop(o))
      if (!o.error_frame) drive_ep->send(o.frame);
  }

  // Runs the start-up to its end (or the time limit); returns the final phase.
  MasterPhase start_up(std::int64_t limit_us = 5'000'000) {
    rig->begin_startup(t_us);
    MasterPhase ph = MasterPhase::kBooting;
    for (std::int64_t end = t_us + limit_us; t_us < end; t_us += 50) {
      pump_drives();
      ph = rig->startup_step(t_us);
      pump_drives();
      if (ph == MasterPhase::kRunning || ph == MasterPhase::kFailed) break;
    }
    return ph;
  }

  // One loop period: read, then write the command; the drives run in between.
  rt::RigState tick(const rt::RigCommand& cmd) {
    rt::RigState s;
    pump_drives();
    rig->read(t_ns(), &s);
    rig->write(t_ns(), cmd);
    pump_drives();
    for (int k = 0; k < static_cast<int>(kPeriodUs / 50) - 1; ++k) {
      t_us += 50;
      pump_drives();
    }
    t_us += 50;
    return s;
  }

  MemoryBus bus;
  MemoryBus::Endpoint* master_ep = nullptr;
  MemoryBus::Endpoint* drive_ep = nullptr;
  std::unique_ptr<CanRig> rig;
  std::vector<std::unique_ptr<rigsim::DriveNode>> drives;
  rigsim::Outbox box{4096};
  std::int64_t t_us = 1'000'000;
};

rt::RigCommand command(double t0, double t1, double t2, bool enable = true) {
  rt::RigCommand c;
  c.motor_torque = rt::Vec3(t0, t1, t2);
  c.enable = enable;
  return c;
}

TEST(Master, StartUpConfiguresReadsBackAndEnablesEveryDrive) {
  Bench b;
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  for (const auto& d : b.drives) {
    EXPECT_EQ(d->drive_state(), DriveState::kOperationEnabled) << int(d->node_id());
    EXPECT_EQ(d->nmt_state(), canopen::NmtState::kOperational);
    EXPECT_EQ(d->mode_display(), canopen::od::kModeCyclicSynchronousTorque);
    EXPECT_EQ(d->heartbeat_producer_ms(), 10);
  }
  // The order on the wire: NMT reset of each node, then (per node) every SDO download followed by an upload of the
  // same object before the next download, NMT start, then the CiA 402 walk 0x06 -> 0x07 -> 0x0F in the RPDOs.
  const auto& log = b.bus.log();
  std::vector<CanFrame> nmt;
  for (const CanFrame& f : log)
    if (f.id == 0) nmt.push_back(f);
  ASSERT_EQ(nmt.size(), 6u);  // reset communication, then start, for each node
  for (int j = 0; j < 6; ++j) {
    EXPECT_EQ(nmt[static_cast<std::size_t>(j)].data[0], j < 3 ? 0x82 : 0x01) << j;
    EXPECT_EQ(nmt[static_cast<std::size_t>(j)].data[1], j % 3 + 1) << j;
  }
  for (int node = 1; node <= 3; ++node) {
    std::vector<CanFrame> req;
    for (const CanFrame& f : log)
      if (f.id == 0x600u + static_cast<unsigned>(node)) req.push_back(f);
    int downloads = 0;
    for (std::size_t k = 0; k < req.size(); ++k) {
      const std::uint8_t cs = req[k].data[0] >> 5;
      if (cs != 1) continue;  // an initiate download
      ++downloads;
      ASSERT_LT(k + 1, req.size());
      EXPECT_EQ(req[k + 1].data[0] >> 5, 2) << "node " << node << " request " << k << ": no read-back after a write";
      EXPECT_TRUE(std::equal(req[k].data + 1, req[k].data + 4, req[k + 1].data + 1)) << "read back another object";
    }
    EXPECT_GE(downloads, 20) << node;
  }
  std::vector<std::uint16_t> cw;
  for (const CanFrame& f : log)
    if (f.id == 0x201 && f.len == 4) {
      const std::uint16_t c = canopen::get_u16(f.data);
      if (cw.empty() || cw.back() != c) cw.push_back(c);
    }
  // Before the first TPDO the state is unknown and the master sends disable voltage (0x0000): harmless.
  if (!cw.empty() && cw.front() == canopen::controlword::kDisableVoltage) cw.erase(cw.begin());
  ASSERT_EQ(cw.size(), 3u);
  EXPECT_EQ(cw[0], canopen::controlword::kShutdown);
  EXPECT_EQ(cw[1], canopen::controlword::kSwitchOnCommand);
  EXPECT_EQ(cw[2], canopen::controlword::kEnableOperation);
}

TEST(Master, CyclicTorqueAndFeedbackAreScaled) {
  Bench b;
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  b.drives[0]->set_feedback(4000 * 10 / 4, 800);  // a quarter joint turn through the 10:1 gear
  b.drives[1]->set_feedback(-2000, 0);
  b.drives[2]->set_feedback(0, 0);
  rt::RigState s;
  for (int k = 0; k < 5; ++k) s = b.tick(command(0.05, -0.03, 1.0));
  EXPECT_TRUE(s.ok);
  EXPECT_TRUE(s.enable);
  EXPECT_NEAR(s.q(0), M_PI / 2, 1e-12);
  EXPECT_NEAR(s.q(1), -1.0 * -2000 * 2 * M_PI / (4000 * 11) + 0.1, 1e-12);
  EXPECT_NEAR(s.qd(0), 800 * 2 * M_PI / 40000, 1e-12);
  EXPECT_EQ(b.drives[0]->torque_per_mille(), 400);   // 0.05 N m of 0.125
  EXPECT_EQ(b.drives[1]->torque_per_mille(), -200);  // -0.03 of 0.150
  EXPECT_EQ(b.drives[2]->torque_per_mille(), 900);   // 1 N m saturates at 0x6072
  EXPECT_GT(b.rig->master().counters().saturated, 0u);
  // enable = false: zero torque, the drives stay enabled.
  s = b.tick(command(0.05, 0.05, 0.05, false));
  b.tick(command(0.05, 0.05, 0.05, false));
  for (const auto& d : b.drives) {
    EXPECT_EQ(d->torque_per_mille(), 0);
    EXPECT_EQ(d->drive_state(), DriveState::kOperationEnabled);
  }
  // The dead-man input travels in statusword bit 14 of drive 1.
  b.drives[0]->set_digital_inputs(0);
  for (int k = 0; k < 3; ++k) s = b.tick(command(0, 0, 0));
  EXPECT_FALSE(s.enable);
}

TEST(Master, DriveHeartbeatLossQuickStopsEveryDriveWithinOneCycle) {
  Bench b;
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  for (int k = 0; k < 50; ++k) b.tick(command(0.01, 0.01, 0.01));
  const std::size_t mark = b.bus.log().size();
  b.drives[1]->suppress_heartbeat(true);
  const std::int64_t silent_from = b.t_us;
  rt::RigState s;
  std::int64_t fault_at = -1;
  for (int k = 0; k < 80 && fault_at < 0; ++k) {
    s = b.tick(command(0.01, 0.01, 0.01));
    if (b.rig->master().faults() & kHeartbeatLost) fault_at = b.t_us;
  }
  ASSERT_GE(fault_at, 0);
  EXPECT_FALSE(s.ok);  // read() polls the heartbeat consumers: the tick that sees the timeout reports it
  // Node 2's last heartbeat came at most one producer period before the silence; the timeout is 30 ms after it.
  EXPECT_LE(fault_at - silent_from, 30'000 + 2 * kPeriodUs);
  EXPECT_EQ(b.rig->master().drive(1).faults & kHeartbeatLost, kHeartbeatLost);
  // From the tick that saw it on, every RPDO asks for a quick stop with zero torque, for all drives.
  b.tick(command(0.01, 0.01, 0.01));
  int checked = 0;
  const auto& log = b.bus.log();
  for (std::size_t k = log.size(); k-- > mark;) {
    const CanFrame& f = log[k];
    if ((f.id & 0x780) != 0x200 || f.len != 4) continue;
    if (++checked > 3) break;
    EXPECT_EQ(canopen::get_u16(f.data) & 0x0086, canopen::controlword::kQuickStop) << std::hex << f.id;
    EXPECT_EQ(canopen::get_i16(f.data + 2), 0);
  }
  EXPECT_EQ(checked, 4);
  for (const auto& d : b.drives) EXPECT_EQ(d->torque_per_mille(), 0);
}

TEST(Master, SilentMasterTakesTheDrivesTorqueOffByTheirOwnHeartbeatConsumer) {
  Bench b;
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  for (int k = 0; k < 20; ++k) b.tick(command(0.05, 0.05, 0.05));
  ASSERT_NE(b.drives[0]->torque_per_mille(), 0);
  // The master dies: nothing more from it. 0x1016 = 60 ms, 0x6007 = 2 (disable voltage).
  const std::int64_t t_dead = b.t_us;
  std::int64_t off_at = -1;
  while (b.t_us - t_dead < 200'000 && off_at < 0) {
    b.t_us += 100;
    b.pump_drives();
    bool all_off = true;
    for (const auto& d : b.drives) all_off = all_off && d->torque_per_mille() == 0;
    if (all_off) off_at = b.t_us;
  }
  ASSERT_GE(off_at, 0);
  EXPECT_LE(off_at - t_dead, 60'000 + 20'000 + 1000);  // consumer time after the last master heartbeat
  EXPECT_GE(off_at - t_dead, 60'000 - 20'000);
  for (const auto& d : b.drives) EXPECT_NE(d->drive_state(), DriveState::kOperationEnabled);
}

TEST(Master, DriveFaultLatchesAndIsNotResetBehindTheControllersBack) {
  Bench b;
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  for (int k = 0; k < 10; ++k) b.tick(command(0.01, 0.01, 0.01));
  b.drives[2]->force_fault(0x2310, /*persistent=*/false, b.t_ns(), b.box);
  rt::RigState s;
  for (int k = 0; k < 10; ++k) s = b.tick(command(0.01, 0.01, 0.01));
  EXPECT_FALSE(s.ok);
  EXPECT_TRUE(b.rig->master().faults() & kDriveFault);
  EXPECT_EQ(b.rig->master().drive(2).last_emcy.error_code, 0x2310);
  for (int k = 0; k < 50; ++k) b.tick(command(0.01, 0.01, 0.01));
  EXPECT_EQ(b.drives[2]->drive_state(), DriveState::kFault);  // no automatic fault reset while latched
  for (const auto& d : b.drives) EXPECT_EQ(d->torque_per_mille(), 0);
}

TEST(Master, BusOffLatchesOrRecoversAsConfigured) {
  for (BusOffRecovery policy : {BusOffRecovery::kLatch, BusOffRecovery::kRestart}) {
    MasterConfig m = master_config();
    m.bus_off_recovery = policy;
    Bench b(m);
    ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
    for (int k = 0; k < 10; ++k) b.tick(command(0.01, 0.01, 0.01));
    b.bus.set_condition(BusCondition::kBusOff);
    rt::RigState s;
    for (int k = 0; k < 150; ++k) s = b.tick(command(0.01, 0.01, 0.01));  // long enough for the drives to notice
    EXPECT_FALSE(s.ok);
    EXPECT_TRUE(b.rig->master().faults() & kBusOff);
    for (const auto& d : b.drives) EXPECT_EQ(d->torque_per_mille(), 0);
    b.bus.set_condition(BusCondition::kOk);
    for (int k = 0; k < 500 && !s.ok; ++k) s = b.tick(command(0.01, 0.01, 0.01));
    if (policy == BusOffRecovery::kLatch) {
      EXPECT_FALSE(s.ok);
      EXPECT_TRUE(b.rig->master().faults() & kBusOff);
    } else {
      EXPECT_TRUE(s.ok) << b.rig->master().faults();
      EXPECT_EQ(b.rig->master().counters().recoveries, 1u);
      for (int k = 0; k < 3; ++k) b.tick(command(0.05, 0.05, 0.05));
      EXPECT_EQ(b.drives[0]->torque_per_mille(), 400);
    }
  }
}

TEST(Master, RefusedSendsBecomeAFaultAfterTheConfiguredStreak) {
  Bench b;
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  b.bus.set_refuse(b.master_ep, true);
  for (int k = 0; k < 10; ++k) b.tick(command(0, 0, 0));
  EXPECT_FALSE(b.rig->master().faults() & kSendBlocked);  // 10 in a row: not more than the streak yet
  b.tick(command(0, 0, 0));
  EXPECT_TRUE(b.rig->master().faults() & kSendBlocked);
  EXPECT_GT(b.rig->master().counters().send_refused, 0u);
}

TEST(Master, StartUpFailuresSayWhichNodeAndWhy) {
  {
    Bench b(master_config(), /*num_drives=*/2);
    ASSERT_EQ(b.start_up(), MasterPhase::kFailed);
    EXPECT_NE(b.rig->master().error().find("no boot-up message from node(s) 3"), std::string::npos)
        << b.rig->master().error();
  }
  {
    Bench b(master_config(), 3, /*rated1=*/200);  // node 2 says 0x6076 = 200 mN m, the config 150
    ASSERT_EQ(b.start_up(), MasterPhase::kFailed);
    const std::string& e = b.rig->master().error();
    EXPECT_NE(e.find("node 2"), std::string::npos) << e;
    EXPECT_NE(e.find("0x6076"), std::string::npos) << e;
    EXPECT_NE(e.find("200"), std::string::npos) << e;
  }
}

TEST(Master, ConfigIsValidated) {
  auto rejects = [](auto edit, const char* what) {
    MasterConfig m = master_config();
    edit(m);
    try {
      m.validate();
      ADD_FAILURE() << "accepted: " << what;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  rejects([](MasterConfig& m) { m.drives[2].node_id = 1; }, "listed twice");
  rejects([](MasterConfig& m) { m.drives[0].node_id = 100; }, "master's own node id");
  rejects([](MasterConfig& m) { m.drives[0].node_id = 0; }, "drives[0].node_id");
  rejects([](MasterConfig& m) { m.master_heartbeat_timeout_us = 20000; }, "master_heartbeat_timeout_us");
  rejects([](MasterConfig& m) { m.abort_connection_option = 0; }, "abort_connection_option");
  rejects([](MasterConfig& m) { m.sync_period_us = 333; }, "0x60C2");
  rejects([](MasterConfig& m) { m.drive_heartbeat_period_us = 1500; }, "whole number of ms");
  // 3 drives at 4 kHz need ~1.3 Mbit/s of classic CAN at worst-case stuffing: more than a 1 Mbit/s bus.
  rejects([](MasterConfig& m) { m.sync_period_us = 250; }, "bits per 250 us");
  MasterConfig ok = master_config();
  ok.sync_period_us = 250;
  ok.bitrate = 0;  // vcan: no bit rate
  EXPECT_NO_THROW(ok.validate());
  // 1 kHz with velocity: most of a 1 Mbit/s bus, which the warnings say.
  MasterConfig busy = master_config();
  EXPECT_GT(busy.bus_load(), 0.7);
  EXPECT_LT(busy.bus_load(), 1.0);
  EXPECT_FALSE(busy.warnings().empty());
  busy.velocity_pdo = false;
  EXPECT_LT(busy.bus_load(), 0.85);
  // The figures docs/config.md quotes (bitrate): 995 and 710 bits per 1 ms period at 1 Mbit/s.
  busy.velocity_pdo = true;
  EXPECT_EQ(busy.bits_per_cycle(), 995);
  busy.velocity_pdo = false;
  EXPECT_EQ(busy.bits_per_cycle(), 710);
  std::printf("[ figures  ] 3 drives at 1 kHz on 1 Mbit/s: %.1f%% without the velocity PDO\n", 100 * busy.bus_load());
}

TEST(Master, CyclicPathAllocatesNothing) {
  Bench b;
  b.bus.record(false);
  ASSERT_EQ(b.start_up(), MasterPhase::kRunning) << b.rig->master().error();
  rt::RigState s;
  const rt::RigCommand c = command(0.02, -0.02, 0.01);
  for (int k = 0; k < 2000; ++k) {
    b.pump_drives();
    {
      test::NoAllocScope guard;
      b.rig->read(b.t_ns(), &s);
      b.rig->write(b.t_ns(), c);
    }
    b.pump_drives();
    b.t_us += kPeriodUs;
  }
  EXPECT_TRUE(s.ok);
}

}  // namespace
}  // namespace tensorhap::can
