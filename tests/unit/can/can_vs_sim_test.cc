// The can rig against the in-process sim rig on the same script: tensorhap-rigsim's simulation (the same SimRig
// dynamics and hand behind three simulated CiA 402 drives) on an in-memory bus, driven through the CANopen master by
// a joint-space spring-damper, and the same law on a SimRig directly. The CAN path reports the state sampled at
// the previous SYNC and quantizes the torque to per mille of the rated torque, so the reference reads its state one
// tick late and rounds its torque the same way; what is left is the encoder rounding (the drive rounds to nearest
// count, the sim rig's encoder truncates): the torque commands must agree within what one count can change.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "tensorhap/can/can_rig.h"
#include "tensorhap/can/transport.h"
#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rigsim/rig_simulation.h"
#include "tensorhap/rt/device.h"

namespace tensorhap::can {
namespace {

using canopen::CanFrame;

constexpr std::int64_t kPeriodUs = 1000;
const rt::Vec3 kKp(0.20, 0.20, 0.15);       // N m / rad at the motor
const rt::Vec3 kKd(0.002, 0.002, 0.0015);   // N m s / rad
const rt::Vec3 kTarget(0.15, 0.25, -0.20);  // joint angles (rad)

// The law both rigs get, in motor torque (the device's transmission maps joints to motors).
rt::Vec3 law(const rt::Device& dev, const rt::RigState& s) {
  const rt::Vec3 tau_joint = (kKp.array() * (kTarget - s.q).array() - kKd.array() * s.qd.array()).matrix();
  return dev.motor_torque(tau_joint);
}

rt::Vec3 per_mille(const rt::Vec3& tau, double rated_Nm, double max_pm) {
  rt::Vec3 out;
  for (int j = 0; j < 3; ++j)
    out(j) = std::clamp(std::round(tau(j) * 1000 / rated_Nm), -max_pm, max_pm) * rated_Nm / 1000;
  return out;
}

TEST(CanVsSim, TorqueCommandsMatchTheInProcessRigWithinQuantization) {
  const auto device = rt::make_device(rt::default_phantom_config());
  drivers::SimRigConfig sim = drivers::default_sim_config(rt::DeviceKind::kPhantom);
  sim.hand_waypoints.clear();  // nobody holds the handle: the law alone moves the device
  sim.enable_held = {drivers::TimeInterval{}};

  // The CAN side: the simulated drives on one endpoint, the master on another.
  rigsim::RigSimulationConfig rc = rigsim::default_rig_simulation_config(*device);
  rigsim::RigSimulation drives(*device, sim, rc);
  MemoryBus bus;
  MemoryBus::Endpoint* master_ep = bus.add_endpoint();
  MemoryBus::Endpoint* drive_ep = bus.add_endpoint();
  CanRigConfig cfg;
  for (int j = 0; j < 3; ++j) {
    DriveConfig d;
    d.node_id = rc.nodes[static_cast<std::size_t>(j)].node_id;
    d.scaling = rc.joints[static_cast<std::size_t>(j)];
    cfg.master.drives.push_back(d);
  }
  cfg.master.sync_period_us = kPeriodUs;
  cfg.master.bitrate = 0;
  CanRig rig(cfg, std::make_unique<TransportRef>(*master_ep));
  std::int64_t t_us = 1'000'000;
  auto pump = [&] {
    CanFrame f;
    while (drive_ep->receive(&f)) drives.on_frame(f, t_us * 1000);
    drives.poll(t_us * 1000);
    rigsim::OutFrame o;
    while (drives.outbox().pop(o))
      if (!o.error_frame) drive_ep->send(o.frame);
  };
  drives.start(t_us * 1000);
  pump();
  rig.begin_startup(t_us);
  MasterPhase ph = MasterPhase::kBooting;
  for (int k = 0; k < 200000 && ph != MasterPhase::kRunning && ph != MasterPhase::kFailed; ++k) {
    t_us += 50;
    pump();
    ph = rig.startup_step(t_us);
    pump();
  }
  ASSERT_EQ(ph, MasterPhase::kRunning) << rig.master().error();

  // The reference starts where the simulated device is now (the start-up took a few ms of simulated time).
  drivers::SimRigConfig ref_cfg = sim;
  ref_cfg.q0 = drives.sim().q();
  ref_cfg.qd0 = drives.sim().qd();
  drivers::SimRig ref(*device, ref_cfg);
  ref.start(t_us * 1000);
  rt::RigState ref_state;
  ref.read(t_us * 1000, &ref_state);

  const double rated = 0.1, max_pm = 1600;
  // One encoder count at the joint, and what it changes in the law's motor torque.
  double max_dtau = 0, max_dq = 0;
  rt::Vec3 count;
  for (int j = 0; j < 3; ++j)
    count(j) = 2 * M_PI /
               (rc.joints[static_cast<std::size_t>(j)].counts_per_motor_rev *
                rc.joints[static_cast<std::size_t>(j)].gear_ratio);
  int compared = 0;
  for (int k = 0; k < 1500; ++k) {
    pump();
    rt::RigState s;  // the CAN rig's state: sampled by the drives at the last SYNC, t_{k-1}
    ASSERT_TRUE(rig.read(t_us * 1000, &s)) << "tick " << k << ": " << rig.report();
    const rt::Vec3 tau_can = per_mille(law(*device, s), rated, max_pm);
    rt::RigCommand cmd;
    cmd.motor_torque = law(*device, s);
    cmd.enable = true;
    rig.write(t_us * 1000, cmd);  // the drives apply it from this SYNC on
    pump();
    // The reference: integrate to t_k under the last torque, then the same law on the state of t_{k-1}.
    rt::RigState now;
    ref.read(t_us * 1000, &now);
    const rt::Vec3 tau_ref = per_mille(law(*device, ref_state), rated, max_pm);
    rt::RigCommand rcmd;
    rcmd.motor_torque = tau_ref;
    rcmd.enable = true;
    ref.write(t_us * 1000, rcmd);
    if (k >= 2) {
      // What a difference of one count in q can change (twice, for the rounding of both encoders), plus one per
      // mille of torque rounding either side.
      const rt::Vec3 bound =
          (device->motor_torque((kKp.array() * count.array()).matrix()).cwiseAbs().array() * 2 + 2 * rated / 1000)
              .matrix();
      for (int j = 0; j < 3; ++j) {
        max_dtau = std::max(max_dtau, std::fabs(tau_can(j) - tau_ref(j)) / bound(j));
        max_dq = std::max(max_dq, std::fabs(s.q(j) - ref_state.q(j)) / count(j));
      }
      ++compared;
    }
    ref_state = now;
    t_us += kPeriodUs;
  }
  // The device moved: the law is doing work, not idling at zero.
  EXPECT_GT((drives.sim().q() - rt::Vec3(ref_cfg.q0)).norm(), 0.1);
  EXPECT_GT(compared, 1000);
  EXPECT_LE(max_dq, 3.0) << "positions apart by more than 3 counts";
  EXPECT_LE(max_dtau, 1.0) << "torque commands apart by more than the quantization allows";
  std::printf("[ figures  ] max |q_can - q_ref| %.2f counts, max torque difference %.2f of the quantization bound\n",
              max_dq, max_dtau);
}

}  // namespace
}  // namespace tensorhap::can
