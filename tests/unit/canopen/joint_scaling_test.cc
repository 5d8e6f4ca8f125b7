// Encoder counts -> joint angle and velocity, joint torque -> per mille of rated motor torque.
#include "tensorhap/canopen/joint_scaling.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "malloc_guard.h"

namespace tensorhap::canopen {
namespace {

constexpr double kPi = std::numbers::pi;

JointScalingConfig config() {
  JointScalingConfig c;
  c.counts_per_motor_rev = 4000;  // 1000-line encoder, quadrature
  c.gear_ratio = 10;              // 10 motor revolutions per joint revolution
  c.direction = 1;
  c.offset_rad = 0;
  c.rated_torque_Nm = 0.1;  // 0x6076 = 100 mN m
  c.max_torque_per_mille = 2000;
  return c;
}

void expect_rejected(JointScalingConfig c, const char* field) {
  try {
    JointScaling s(c);
    FAIL() << field << " accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(std::string("JointScalingConfig.") + field), std::string::npos) << e.what();
  }
}

TEST(JointScaling, ConfigIsValidated) {
  JointScalingConfig c = config();
  c.counts_per_motor_rev = 0;
  expect_rejected(c, "counts_per_motor_rev");
  c = config();
  c.gear_ratio = -1;
  expect_rejected(c, "gear_ratio");
  c = config();
  c.direction = 0;
  expect_rejected(c, "direction");
  c = config();
  c.offset_rad = std::numeric_limits<double>::quiet_NaN();
  expect_rejected(c, "offset_rad");
  c = config();
  c.rated_torque_Nm = 0;
  expect_rejected(c, "rated_torque_Nm");
  c = config();
  c.max_torque_per_mille = 40000;
  expect_rejected(c, "max_torque_per_mille");
  c.max_torque_per_mille = 0;
  expect_rejected(c, "max_torque_per_mille");
}

TEST(JointScaling, AngleAndVelocity) {
  JointScalingConfig c = config();
  const JointScaling s(c);
  EXPECT_DOUBLE_EQ(s.angle_rad(0), 0.0);
  EXPECT_DOUBLE_EQ(s.angle_rad(40000), 2 * kPi);  // one joint revolution = 4000 * 10 counts
  EXPECT_DOUBLE_EQ(s.angle_rad(-10000), -kPi / 2);
  EXPECT_DOUBLE_EQ(s.velocity_rad_s(40000), 2 * kPi);
  c.direction = -1;
  c.offset_rad = 0.25;
  const JointScaling r(c);
  EXPECT_DOUBLE_EQ(r.angle_rad(0), 0.25);
  EXPECT_DOUBLE_EQ(r.angle_rad(10000), 0.25 - kPi / 2);
  EXPECT_DOUBLE_EQ(r.velocity_rad_s(20000), -kPi);
  for (std::int32_t n : {-123456, -1, 0, 7, 99999}) EXPECT_EQ(r.counts(r.angle_rad(n)), n);
  EXPECT_EQ(r.counts(1e30), INT32_MIN);  // direction -1: a huge positive angle is a huge negative count
  EXPECT_EQ(r.counts(-1e30), INT32_MAX);
  EXPECT_EQ(r.counts(std::numeric_limits<double>::quiet_NaN()), 0);
}

TEST(JointScaling, TorquePerMilleThroughTheGear) {
  const JointScaling s(config());
  std::int16_t pm = 0;
  // 0.5 N m at the joint = 0.05 N m at the motor (gear 10) = 500 per mille of 0.1 N m.
  ASSERT_EQ(s.torque_per_mille(0.5, pm), TorqueStatus::kOk);
  EXPECT_EQ(pm, 500);
  ASSERT_EQ(s.torque_per_mille(-0.0123, pm), TorqueStatus::kOk);
  EXPECT_EQ(pm, -12);  // -12.3 rounds to nearest
  ASSERT_EQ(s.torque_per_mille(0.00126, pm), TorqueStatus::kOk);
  EXPECT_EQ(pm, 1);  // 1.26 -> 1
  EXPECT_DOUBLE_EQ(s.joint_torque_Nm(500), 0.5);
  JointScalingConfig c = config();
  c.direction = -1;
  const JointScaling r(c);
  ASSERT_EQ(r.torque_per_mille(0.5, pm), TorqueStatus::kOk);
  EXPECT_EQ(pm, -500);
  EXPECT_DOUBLE_EQ(r.joint_torque_Nm(-500), 0.5);
}

TEST(JointScaling, TorqueSaturation) {
  const JointScaling s(config());  // limit 2000 per mille = 2 N m at the joint
  std::int16_t pm = 0;
  ASSERT_EQ(s.torque_per_mille(2.0, pm), TorqueStatus::kOk);  // exactly at the limit
  EXPECT_EQ(pm, 2000);
  ASSERT_EQ(s.torque_per_mille(2.0004, pm), TorqueStatus::kOk);  // 2000.4 rounds to the limit: not clipped
  EXPECT_EQ(pm, 2000);
  ASSERT_EQ(s.torque_per_mille(2.0006, pm), TorqueStatus::kSaturated);  // 2000.6 would round to 2001
  EXPECT_EQ(pm, 2000);
  ASSERT_EQ(s.torque_per_mille(-1e300, pm), TorqueStatus::kSaturated);
  EXPECT_EQ(pm, -2000);
  ASSERT_EQ(s.torque_per_mille(std::numeric_limits<double>::infinity(), pm), TorqueStatus::kNotFinite);
  EXPECT_EQ(pm, 0);
  ASSERT_EQ(s.torque_per_mille(std::numeric_limits<double>::quiet_NaN(), pm), TorqueStatus::kNotFinite);
  EXPECT_EQ(pm, 0);
  // The int16 limit: with max 32767 the command saturates at the type's range, symmetric.
  JointScalingConfig c = config();
  c.max_torque_per_mille = 32767;
  const JointScaling wide(c);
  ASSERT_EQ(wide.torque_per_mille(1e6, pm), TorqueStatus::kSaturated);
  EXPECT_EQ(pm, 32767);
  ASSERT_EQ(wide.torque_per_mille(-1e6, pm), TorqueStatus::kSaturated);
  EXPECT_EQ(pm, -32767);
  ASSERT_EQ(wide.torque_per_mille(32.767, pm), TorqueStatus::kOk);  // 32767.000000000004 in binary: rounds to 32767
  EXPECT_EQ(pm, 32767);
  ASSERT_EQ(wide.torque_per_mille(-3.2767, pm), TorqueStatus::kOk);
  EXPECT_EQ(pm, -3277);  // -3276.7, round half away from zero
}

TEST(JointScaling, NoAllocation) {
  const JointScaling s(config());
  double sum = 0;
  int saturated = 0;
  test::NoAllocScope guard;
  for (int i = -1000; i < 1000; ++i) {
    sum += s.angle_rad(i) + s.velocity_rad_s(i) + s.joint_torque_Nm(static_cast<std::int16_t>(i));
    std::int16_t pm;
    if (s.torque_per_mille(i * 0.01, pm) == TorqueStatus::kSaturated) ++saturated;
    sum += s.counts(i * 1e-3);
  }
  EXPECT_EQ(saturated, 1000 - 201 + 1000 - 200);  // |i * 0.01| > 2 N m (2000 per mille)
  EXPECT_TRUE(std::isfinite(sum));
}

}  // namespace
}  // namespace tensorhap::canopen
