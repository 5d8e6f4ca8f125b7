// What the loop sees of the sim: encoder quantization, the drive's velocity estimate, torque saturation and
// torque-off, the dead-man schedule, injected faults, timestamps, and config validation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <set>
#include <stdexcept>
#include <string>

#include "sim_fixture.h"

namespace tensorhap::drivers::test {
namespace {

using rt::DeviceKind;

TEST(Encoder, ReportedPositionIsQuantized) {
  SimRigConfig c = frictionless(DeviceKind::kPhantom);
  const double step1 = 2 * M_PI / c.encoder_counts_per_rev[1];
  c.q0 = Vec3(0.5, 1.5, -0.5).cwiseProduct(2 * M_PI * c.encoder_counts_per_rev.cwiseInverse());
  auto rig = make_rig(DeviceKind::kPhantom, c);
  rt::RigState s;
  rig->read(kT0, &s);
  EXPECT_EQ(s.q[0], 0.0);
  EXPECT_NEAR(s.q[1], step1, 1e-15);
  EXPECT_LT(s.q[2], 0.0);                                         // floor: half a count below zero reads as -1 count
  EXPECT_NEAR(rig->encoder_step_rad()[1] * 0.209, 2.9e-5, 1e-6);  // ~29 um at the handle
}

TEST(Encoder, SlowMotionShowsWholeSteps) {
  SimRigConfig c = frictionless(DeviceKind::kGantry);
  c.qd0 = Vec3(0.01, 0.0, 0.0);  // rad/s, constant: no forces act
  auto rig = make_rig(DeviceKind::kGantry, c);
  const double step = rig->encoder_step_rad()[0];
  std::set<double> seen;
  run(*rig, 1.0, [&](const rt::RigState& s) {
    const double counts = s.q[0] / step;
    EXPECT_NEAR(counts, std::round(counts), 1e-9);
    EXPECT_LE(s.q[0], rig->q()[0] + 1e-15);
    EXPECT_GT(s.q[0], rig->q()[0] - step);
    seen.insert(s.q[0]);
    return rt::RigCommand{};
  });
  EXPECT_EQ(seen.size(), static_cast<std::size_t>(std::floor(0.01 / step)) + 1);
}

TEST(Encoder, VelocityEstimateIsAFilteredDifference) {
  SimRigConfig c = frictionless(DeviceKind::kGantry);
  c.qd0 = Vec3(1.0, -0.5, 0.0);
  auto rig = make_rig(DeviceKind::kGantry, c);
  run(*rig, 0.05, [](const rt::RigState&) { return rt::RigCommand{}; });  // 10 filter time constants
  Vec3 mean = Vec3::Zero();
  double ripple = 0.0;
  run(*rig, 0.5, [&](const rt::RigState& s) {
    mean += s.qd / 500.0;
    ripple = std::max(ripple, std::abs(s.qd[0] - 1.0));
    return rt::RigCommand{};
  });
  EXPECT_NEAR(mean[0], 1.0, 0.005);
  EXPECT_NEAR(mean[1], -0.5, 0.005);
  EXPECT_EQ(mean[2], 0.0);  // at rest: exactly zero
  // Quantization noise is there, as on a real drive, and about one encoder step times the filter's 2 pi f_c.
  const double noise_scale = rig->encoder_step_rad()[0] * 2 * M_PI * c.velocity_filter_hz;
  RecordProperty("ripple_over_step_omega_c", fmt_g(ripple / noise_scale));
  EXPECT_GT(ripple, 0.1 * noise_scale);
  EXPECT_LT(ripple, 1.5 * noise_scale);
}

TEST(Drive, SaturatesPerMotorAndCounts) {
  auto rig = make_rig(DeviceKind::kPhantom, default_sim_config(DeviceKind::kPhantom));  // limit 0.16 N m
  rt::RigState s;
  EXPECT_TRUE(rig->write(kT0, torque(Vec3(1.0, -0.5, 0.1))));
  EXPECT_EQ(rig->applied_motor_torque_Nm(), Vec3(0.16, -0.16, 0.1));
  EXPECT_EQ(rig->saturation_count()[0], 1u);
  EXPECT_EQ(rig->saturation_count()[1], 1u);
  EXPECT_EQ(rig->saturation_count()[2], 0u);
  rig->read(kT0 + kTick, &s);
  EXPECT_TRUE(s.status & kSimStatusSaturated);
  rig->write(kT0 + kTick, torque(Vec3(0.01, NAN, 0.0)));
  EXPECT_EQ(rig->applied_motor_torque_Nm(), Vec3(0.01, 0.0, 0.0));
  EXPECT_EQ(rig->non_finite_command_count(), 1u);
  rig->read(kT0 + 2 * kTick, &s);
  EXPECT_FALSE(s.status & kSimStatusSaturated);
  // Torque-off: nothing reaches the device whatever motor_torque says.
  rig->write(kT0 + 2 * kTick, rt::RigCommand{Vec3::Constant(0.1), false});
  EXPECT_EQ(rig->applied_motor_torque_Nm(), Vec3::Zero());
  rig->read(kT0 + 3 * kTick, &s);
  EXPECT_TRUE(s.status & kSimStatusTorqueOff);
}

TEST(Drive, SaturatedTorqueIsWhatMoves) {
  auto rig = make_rig(DeviceKind::kGantry, frictionless(DeviceKind::kGantry));  // limit 0.1 N m
  run(*rig, 0.01, [](const rt::RigState&) { return torque(Vec3(5.0, 0.0, 0.0)); });
  EXPECT_NEAR(rig->qd()[0], 0.1 / (5e-6 + 0.05 * 25e-6) * 0.01, 1e-6);
  EXPECT_EQ(rig->saturation_count()[0], 10u);
}

TEST(Drive, NothingBeforeStart) {
  SimRig rig(rt::make_device(rt::default_gantry_config()), default_sim_config(DeviceKind::kGantry));
  rt::RigState s;
  s.ok = true;
  EXPECT_FALSE(rig.read(kT0, &s));
  EXPECT_FALSE(s.ok);
  EXPECT_FALSE(rig.write(kT0, torque(Vec3::Zero())));
  EXPECT_STREQ(rig.name(), "sim");
}

TEST(Timing, SampleTimeIsTheLastSubstepAndNeverGoesBack) {
  auto rig = make_rig(DeviceKind::kGantry, default_sim_config(DeviceKind::kGantry));  // 100 us substeps
  rt::RigState s;
  rig->read(kT0 + 1'234'567, &s);
  EXPECT_EQ(s.t_ns, kT0 + 1'200'000);
  EXPECT_NEAR(rig->time_s(), 1.2e-3, 1e-15);
  rig->read(kT0 + 500'000, &s);  // earlier: nothing advances
  EXPECT_EQ(s.t_ns, kT0 + 1'200'000);
}

TEST(Timing, ClockFromFirstReadStartsTheScriptAtTheFirstTick) {
  // tensorhapd's set-up: start() well before the loop's first tick (mlock, SCHED_FIFO). The script (here the
  // dead-man, pressed 0.1 s .. 0.3 s) counts from the first read, not from start().
  SimRigConfig c = default_sim_config(DeviceKind::kGantry);
  c.enable_held = {{0.1, 0.3}};
  c.clock_from_first_read = true;
  auto rig = make_rig(DeviceKind::kGantry, c);   // start(kT0)
  const std::int64_t first = kT0 + 700'000'000;  // 0.7 s later: past the whole press on start()'s clock
  rt::RigState s;
  rig->read(first, &s);
  EXPECT_EQ(s.t_ns, first);
  EXPECT_EQ(rig->time_s(), 0.0);
  EXPECT_FALSE(s.enable);
  rig->read(first + 150'000'000, &s);
  EXPECT_TRUE(s.enable);  // 0.15 s after the first tick: pressed
  EXPECT_NEAR(rig->time_s(), 0.15, 1e-12);
  rig->read(first + 350'000'000, &s);
  EXPECT_FALSE(s.enable);
  // A restart picks a new origin at its own first read.
  rig->start(first + 400'000'000);
  rig->read(first + 900'000'000, &s);
  EXPECT_EQ(rig->time_s(), 0.0);
  rig->read(first + 1'000'000'000, &s);
  EXPECT_TRUE(s.enable);
}

TEST(DeadMan, ScheduleShowsUpInEnable) {
  SimRigConfig c = default_sim_config(DeviceKind::kGantry);
  c.enable_held = {{0.1, 0.3}, {0.5, INFINITY}};
  auto rig = make_rig(DeviceKind::kGantry, c);
  rt::RigState s;
  auto enable_at = [&](double t) {
    rig->read(kT0 + static_cast<std::int64_t>(t * 1e9), &s);
    return s.enable;
  };
  EXPECT_FALSE(enable_at(0.05));
  EXPECT_TRUE(enable_at(0.1));
  EXPECT_TRUE(enable_at(0.2999));
  EXPECT_FALSE(enable_at(0.3));
  EXPECT_TRUE(enable_at(10.0));

  auto held = make_rig(DeviceKind::kGantry, default_sim_config(DeviceKind::kGantry));
  held->read(kT0 + kTick, &s);
  EXPECT_TRUE(s.enable);  // default: held throughout
  SimRigConfig never = default_sim_config(DeviceKind::kGantry);
  never.enable_held.clear();
  auto off = make_rig(DeviceKind::kGantry, never);
  off->read(kT0 + kTick, &s);
  EXPECT_FALSE(s.enable);
}

TEST(Faults, NanEncoder) {
  auto rig = make_rig(DeviceKind::kPhantom, default_sim_config(DeviceKind::kPhantom));
  rig->inject_nan_encoder(0.1);
  rt::RigState s;
  rig->read(kT0 + 99 * kTick, &s);
  EXPECT_TRUE(s.q.allFinite());
  rig->read(kT0 + 100 * kTick, &s);
  EXPECT_TRUE(std::isnan(s.q[0]) && std::isnan(s.q[1]) && std::isnan(s.q[2]));
  EXPECT_TRUE(std::isnan(s.qd[0]));
  EXPECT_TRUE(s.ok);  // the drive does not know its encoder lies: catching NaN is the loop's job
  EXPECT_TRUE(s.status & kSimStatusEncoderNan);
  rig->clear_faults();
  rig->read(kT0 + 101 * kTick, &s);
  EXPECT_TRUE(s.q.allFinite() && s.qd.allFinite());
}

TEST(Faults, DriveFaultReportsNotOkAndDropsTorque) {
  auto rig = make_rig(DeviceKind::kGantry, frictionless(DeviceKind::kGantry));
  rig->inject_drive_fault(0.2005);  // mid-tick, so no tick sits on the boundary
  bool ok_before = true, ok_after = false;
  Vec3 qd_at_fault = Vec3::Zero();
  run(*rig, 0.3, [&](const rt::RigState& s) {
    if (rig->time_s() < 0.2005) {
      ok_before = ok_before && s.ok;
    } else {
      ok_after = ok_after || s.ok;
      EXPECT_TRUE(s.status & kSimStatusDriveFault);
      if (qd_at_fault[0] == 0.0) qd_at_fault = rig->qd();
    }
    return torque(Vec3(0.01, 0.0, 0.0));
  });
  EXPECT_TRUE(ok_before);
  EXPECT_FALSE(ok_after);
  EXPECT_GT(qd_at_fault[0], 0.0);
  EXPECT_EQ(rig->qd(), qd_at_fault);  // frictionless, undamped: nothing accelerates it after the fault
  rt::RigState s;
  EXPECT_FALSE(rig->read(kT0 + 301 * kTick, &s));
}

TEST(Faults, FrozenEncoder) {
  SimRigConfig c = frictionless(DeviceKind::kGantry);
  c.qd0 = Vec3(1.0, 0.0, 0.0);
  auto rig = make_rig(DeviceKind::kGantry, c);
  rig->inject_frozen_encoder(0.1);
  rt::RigState s;
  rig->read(kT0 + 100 * kTick, &s);
  const double frozen = s.q[0];
  EXPECT_NEAR(s.qd[0], 1.0, 1.0);  // moving (the estimate carries quantization noise)
  rig->read(kT0 + 200 * kTick, &s);
  EXPECT_EQ(s.q[0], frozen);
  EXPECT_GT(rig->q()[0] - frozen, 0.09);  // the device kept moving
  EXPECT_LT(std::abs(s.qd[0]), 1e-6);     // the estimate decayed to zero
  EXPECT_TRUE(s.status & kSimStatusEncoderFrozen);
}

std::string message_of(const std::function<void(SimRigConfig&)>& edit) {
  SimRigConfig c = default_sim_config(DeviceKind::kPhantom);
  edit(c);
  try {
    SimRig rig(rt::make_device(rt::default_phantom_config()), c);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST(Config, RejectsBadParametersByName) {
  EXPECT_EQ(message_of([](auto& c) { c.joint_inertia_kg_m2[1] = 0; }), "sim.joint_inertia_kg_m2[1] must be > 0, got 0");
  EXPECT_EQ(message_of([](auto& c) { c.handle_mass_kg = -0.01; }), "sim.handle_mass_kg must be >= 0, got -0.01");
  EXPECT_EQ(message_of([](auto& c) { c.breakaway_friction_Nm[2] = 1e-3; }),
            "sim.breakaway_friction_Nm[2] must be >= sim.coulomb_friction_Nm, got 0.001");
  EXPECT_EQ(message_of([](auto& c) { c.encoder_counts_per_rev[0] = NAN; }),
            "sim.encoder_counts_per_rev[0] must be finite, got nan");
  EXPECT_EQ(message_of([](auto& c) { c.physics_rate_hz = 100; }), "sim.physics_rate_hz must be in [1e3, 1e6], got 100");
  EXPECT_EQ(message_of([](auto& c) {
              c.hand_waypoints = {{0.0, Vec3::Zero()}, {0.0, Vec3::Zero()}};
            }),
            "sim.hand_waypoints[1].t_s must be > the previous waypoint's t_s, got 0");
  EXPECT_EQ(message_of([](auto& c) {
              c.enable_held = {{0.5, 0.2}};
            }),
            "sim.enable_held[0].end_s must be > begin_s, got 0.2");
  EXPECT_EQ(message_of([](auto&) {}), "(no exception)");
}

}  // namespace
}  // namespace tensorhap::drivers::test
