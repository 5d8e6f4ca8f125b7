// tensorhapd's configuration: every key of a rig file, the defaults, the [[tool]] tables of a scene, and the
// messages of every kind of error (one line, "<file>:<line>: <key>...").
#include "tensorhapd/config.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <string>

#include "tensorhap/drivers/sim_rig.h"

namespace tensorhap::daemon {
namespace {

const std::filesystem::path kRig = "/etc/tensorhap/rig.toml";
const std::filesystem::path kScene = "/data/scenes/organ.toml";
const std::filesystem::path kSource = TENSORHAP_SOURCE_DIR;

std::string rig_error(const std::string& text) {
  try {
    parse_rig_config(text, kRig);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

std::string tools_error(const std::string& text) {
  try {
    parse_scene_tools(text, kScene);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

// The message starts with "<file>:<line>: ", names `key` and is one line.
void expect_at(const std::string& msg, const std::filesystem::path& file, int line, const std::string& key) {
  const std::string at = file.string() + ":" + std::to_string(line) + ": ";
  EXPECT_EQ(msg.rfind(at, 0), 0u) << "expected '" << at << "' first, got: " << msg;
  EXPECT_NE(msg.find(key), std::string::npos) << "'" << key << "' not in: " << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line: " << msg;
}

void expect_vec(const rt::Vec3& v, double x, double y, double z) {
  EXPECT_DOUBLE_EQ(v[0], x);
  EXPECT_DOUBLE_EQ(v[1], y);
  EXPECT_DOUBLE_EQ(v[2], z);
}

// Every key of a rig file, none at its default.
const std::string kFullRig = R"(name = "bench-rig"
[realtime]
policy = "ignore"
priority = 70
cpu = 1
rate_hz = 2000.0
overrun_fault_streak = 5
stack_prefault_bytes = 65536
lock_memory = false
dma_latency = false

[device]
kind = "phantom"
[device.phantom]
l1_m = 0.2
l2_m = 0.19
offset_m = [0.0, 0.01, 0.0]
elbow_min_rad = -1.0
elbow_max_rad = 1.1
[device.transmission]
gear_ratio = [10.0, 11.0, 12.0]
direction = [1.0, -1.0, 1.0]
[device.limits]
q_min_rad = [-0.9, -0.3, -0.7]
q_max_rad = [0.9, 1.1, 1.0]

[mount]
rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
translation_m = [0.01, 0.02, 0.03]

[safety]
max_force_N = 6.0
max_motor_torque_Nm = [0.2, 0.3, 0.4]
max_torque_rate_Nm_per_s = [40.0, 41.0, 42.0]
workspace_min_m = [-0.09, -0.02, -0.07]
workspace_max_m = [0.09, 0.11, 0.07]
rig_timeout_ticks = 20
[safety.passivity]
enabled = false
max_damping_Ns_per_m = 30.0
min_speed_m_s = 2e-4

[contact]
law = "coulomb"
mu = 0.5
max_points = 16
max_iterations = 8
regularization = 1e-9
footprint_samples = false

[rig]
kind = "sim"
[rig.sim]
joint_inertia_kg_m2 = [2e-3, 1e-3, 1e-3]
handle_mass_kg = 0.02
viscous_damping_Nms = [1e-3, 1e-3, 1e-3]
coulomb_friction_Nm = [5e-3, 5e-3, 5e-3]
breakaway_friction_Nm = [6e-3, 6e-3, 6e-3]
gravity_m_s2 = [0.0, -9.81, 0.0]
q0_rad = [0.0, 0.1, 0.2]
qd0_rad_s = [0.0, 0.0, 0.5]
encoder_counts_per_rev = [1000.0, 2000.0, 3000.0]
velocity_filter_hz = 50.0
motor_torque_limit_Nm = [0.1, 0.1, 0.1]
physics_rate_hz = 20000.0
hand_stiffness_N_m = 500.0
hand_damping_Ns_m = 5.0
enable = [[0.2, 1.0], [1.5, "inf"], [3.0], [4.0, inf]]
[[rig.sim.hand]]
t_s = 0.0
x_m = [0.0, 0.0, 0.0]
[[rig.sim.hand]]
t_s = 1.5
x_m = [0.0, -0.02, 0.01]

[telemetry]
name = "/bench.telemetry"
capacity = 4096
)";

TEST(RigConfig, EveryKeyRoundTrips) {
  const RigConfig c = parse_rig_config(kFullRig, kRig);
  EXPECT_EQ(c.path, kRig);
  EXPECT_EQ(c.name, "bench-rig");

  EXPECT_EQ(c.realtime.policy, rt::RealtimePolicy::kIgnore);
  EXPECT_EQ(c.realtime.priority, 70);
  EXPECT_EQ(c.realtime.cpu, 1);
  EXPECT_EQ(c.realtime.rate_hz, 2000.0);
  EXPECT_EQ(c.realtime.overrun_fault_streak, 5u);
  EXPECT_EQ(c.realtime.stack_prefault_bytes, 65536u);
  EXPECT_FALSE(c.realtime.lock_memory);
  EXPECT_FALSE(c.realtime.dma_latency);

  EXPECT_EQ(c.device.kind, rt::DeviceKind::kPhantom);
  EXPECT_EQ(c.device.phantom.l1_m, 0.2);
  EXPECT_EQ(c.device.phantom.l2_m, 0.19);
  expect_vec(c.device.phantom.offset_m, 0, 0.01, 0);
  EXPECT_EQ(c.device.phantom.elbow_min_rad, -1.0);
  EXPECT_EQ(c.device.phantom.elbow_max_rad, 1.1);
  expect_vec(c.device.transmission.gear_ratio, 10, 11, 12);
  expect_vec(c.device.transmission.direction, 1, -1, 1);
  expect_vec(c.device.limits.q_min, -0.9, -0.3, -0.7);
  expect_vec(c.device.limits.q_max, 0.9, 1.1, 1.0);

  rt::Mat3 r;
  r << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  EXPECT_EQ(c.R_scene_device, r);  // rows as written
  expect_vec(c.t_scene_device_m, 0.01, 0.02, 0.03);

  EXPECT_EQ(c.safety.max_force_N, 6.0);
  expect_vec(c.safety.max_motor_torque_Nm, 0.2, 0.3, 0.4);
  expect_vec(c.safety.max_torque_rate_Nm_per_s, 40, 41, 42);
  expect_vec(c.safety.workspace_min_m, -0.09, -0.02, -0.07);
  expect_vec(c.safety.workspace_max_m, 0.09, 0.11, 0.07);
  EXPECT_EQ(c.safety.rig_timeout_ticks, 20u);
  EXPECT_FALSE(c.safety.passivity.enabled);
  EXPECT_EQ(c.safety.passivity.max_damping_Ns_per_m, 30.0);
  EXPECT_EQ(c.safety.passivity.min_speed_m_s, 2e-4);

  EXPECT_EQ(c.contact.law, rt::ContactLaw::kCoulomb);
  EXPECT_EQ(c.contact.mu, 0.5);
  EXPECT_EQ(c.contact.max_points, 16);
  EXPECT_EQ(c.contact.max_iterations, 8);
  EXPECT_EQ(c.contact.regularization, 1e-9);
  EXPECT_FALSE(c.contact.footprint_samples);

  EXPECT_EQ(c.rig_kind, "sim");
  const drivers::SimRigConfig& s = c.sim;
  expect_vec(s.joint_inertia_kg_m2, 2e-3, 1e-3, 1e-3);
  EXPECT_EQ(s.handle_mass_kg, 0.02);
  expect_vec(s.viscous_damping_Nms, 1e-3, 1e-3, 1e-3);
  expect_vec(s.coulomb_friction_Nm, 5e-3, 5e-3, 5e-3);
  expect_vec(s.breakaway_friction_Nm, 6e-3, 6e-3, 6e-3);
  expect_vec(s.gravity_m_s2, 0, -9.81, 0);
  expect_vec(s.q0, 0, 0.1, 0.2);
  expect_vec(s.qd0, 0, 0, 0.5);
  expect_vec(s.encoder_counts_per_rev, 1000, 2000, 3000);
  EXPECT_EQ(s.velocity_filter_hz, 50.0);
  expect_vec(s.motor_torque_limit_Nm, 0.1, 0.1, 0.1);
  EXPECT_EQ(s.physics_rate_hz, 20000.0);
  EXPECT_EQ(s.hand_stiffness_N_m, 500.0);
  EXPECT_EQ(s.hand_damping_Ns_m, 5.0);
  ASSERT_EQ(s.hand_waypoints.size(), 2u);
  EXPECT_EQ(s.hand_waypoints[1].t_s, 1.5);
  expect_vec(s.hand_waypoints[1].x_device_m, 0, -0.02, 0.01);
  const double inf = std::numeric_limits<double>::infinity();
  ASSERT_EQ(s.enable_held.size(), 4u);
  EXPECT_EQ(s.enable_held[0].begin_s, 0.2);
  EXPECT_EQ(s.enable_held[0].end_s, 1.0);
  EXPECT_EQ(s.enable_held[1].end_s, inf);  // "inf"
  EXPECT_EQ(s.enable_held[2].begin_s, 3.0);
  EXPECT_EQ(s.enable_held[2].end_s, inf);  // omitted
  EXPECT_EQ(s.enable_held[3].end_s, inf);  // TOML's own inf

  EXPECT_EQ(c.telemetry.name, "/bench.telemetry");
  EXPECT_EQ(c.telemetry.capacity, 4096u);
}

TEST(RigConfig, AnEmptyFileGivesTheStructAndPhantomDefaults) {
  const RigConfig c = parse_rig_config("", kRig);
  EXPECT_EQ(c.name, "rig");  // the file's stem
  const rt::RtConfig rt_default;
  EXPECT_EQ(c.realtime.policy, rt::RealtimePolicy::kEnforce);
  EXPECT_EQ(c.realtime.priority, rt_default.priority);
  EXPECT_EQ(c.realtime.rate_hz, rt_default.rate_hz);
  EXPECT_TRUE(c.realtime.lock_memory);

  const rt::DeviceConfig d = rt::default_phantom_config();
  EXPECT_EQ(c.device.kind, rt::DeviceKind::kPhantom);
  EXPECT_EQ(c.device.transmission.gear_ratio, d.transmission.gear_ratio);
  EXPECT_EQ(c.device.limits.q_min, d.limits.q_min);
  EXPECT_EQ(c.device.limits.q_max, d.limits.q_max);
  EXPECT_EQ(c.device.phantom.l1_m, d.phantom.l1_m);

  EXPECT_EQ(c.R_scene_device, rt::Mat3::Identity());
  EXPECT_EQ(c.t_scene_device_m, rt::Vec3::Zero());

  const rt::WorkspaceBox box = rt::default_workspace_box(rt::DeviceKind::kPhantom);
  const rt::SafetyConfig sd;
  EXPECT_EQ(c.safety.workspace_min_m, box.min_m);
  EXPECT_EQ(c.safety.workspace_max_m, box.max_m);
  EXPECT_EQ(c.safety.max_force_N, sd.max_force_N);
  EXPECT_EQ(c.safety.max_motor_torque_Nm, sd.max_motor_torque_Nm);
  EXPECT_TRUE(c.safety.passivity.enabled);

  const rt::ContactConfig cd;
  EXPECT_EQ(c.contact.law, cd.law);
  EXPECT_EQ(c.contact.max_points, cd.max_points);

  const drivers::SimRigConfig sim = drivers::default_sim_config(rt::DeviceKind::kPhantom);
  EXPECT_EQ(c.rig_kind, "sim");
  EXPECT_EQ(c.sim.joint_inertia_kg_m2, sim.joint_inertia_kg_m2);
  EXPECT_EQ(c.sim.motor_torque_limit_Nm, sim.motor_torque_limit_Nm);
  EXPECT_TRUE(c.sim.hand_waypoints.empty());
  ASSERT_EQ(c.sim.enable_held.size(), 1u);  // held throughout
  EXPECT_EQ(c.sim.enable_held[0].end_s, std::numeric_limits<double>::infinity());

  const rt::TelemetryConfig td;
  EXPECT_EQ(c.telemetry.name, td.name);
  EXPECT_EQ(c.telemetry.capacity, td.capacity);
}

TEST(RigConfig, GantryKindTakesTheGantryDefaults) {
  const RigConfig c =
      parse_rig_config("[device]\nkind = \"gantry\"\n[device.gantry]\nradius_m = [0.01, 0.01, -0.01]\n", kRig);
  EXPECT_EQ(c.device.kind, rt::DeviceKind::kGantry);
  expect_vec(c.device.gantry.radius_m, 0.01, 0.01, -0.01);
  EXPECT_EQ(c.device.limits.q_max, rt::default_gantry_config().limits.q_max);
  EXPECT_EQ(c.safety.workspace_max_m, rt::default_workspace_box(rt::DeviceKind::kGantry).max_m);
  EXPECT_EQ(c.sim.joint_inertia_kg_m2, drivers::default_sim_config(rt::DeviceKind::kGantry).joint_inertia_kg_m2);
  EXPECT_EQ(c.sim.handle_mass_kg, drivers::default_sim_config(rt::DeviceKind::kGantry).handle_mass_kg);
}

TEST(RigConfig, RotationDegIsZThenYThenX) {
  // rotation_deg = [z, y, x]: R = Rz(z) Ry(y) Rx(x). 90 degrees about x maps device +y (up) to scene +z.
  const RigConfig a = parse_rig_config("[mount]\nrotation_deg = [0, 0, 90]\n", kRig);
  const RigConfig b = parse_rig_config("[mount]\nrotation = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]\n", kRig);
  EXPECT_TRUE(a.R_scene_device.isApprox(b.R_scene_device, 1e-12));
  EXPECT_TRUE((a.R_scene_device * rt::Vec3::UnitY()).isApprox(rt::Vec3::UnitZ(), 1e-12));
  const RigConfig z = parse_rig_config("[mount]\nrotation_deg = [90, 0, 0]\n", kRig);
  EXPECT_TRUE((z.R_scene_device * rt::Vec3::UnitX()).isApprox(rt::Vec3::UnitY(), 1e-12));
  const RigConfig zyx = parse_rig_config("[mount]\nrotation_deg = [30, 20, 10]\n", kRig);
  const rt::Mat3 expected =
      (Eigen::AngleAxisd(30 * M_PI / 180, rt::Vec3::UnitZ()) * Eigen::AngleAxisd(20 * M_PI / 180, rt::Vec3::UnitY()) *
       Eigen::AngleAxisd(10 * M_PI / 180, rt::Vec3::UnitX()))
          .toRotationMatrix();
  EXPECT_TRUE(zyx.R_scene_device.isApprox(expected, 1e-12));
}

// ---- errors ------------------------------------------------------------------------------------------------------

TEST(RigConfigErrors, ExactMessages) {
  const std::string f = kRig.string();
  EXPECT_EQ(rig_error("[safety]\nmax_force_N = -1\n"), f + ":2: safety.max_force_N must be finite and > 0, got -1");
  EXPECT_EQ(rig_error("[realtime]\npolicy = \"strict\"\n"),
            f + ":2: realtime.policy: got \"strict\" (expected \"enforce\" or \"ignore\")");
  EXPECT_EQ(rig_error("[realtime]\npriority = 0\n"), f + ":2: realtime.priority = 0: must be in 1..99");
  EXPECT_EQ(rig_error("[realtime]\nrate_hz = \"fast\"\n"),
            f + ":2: realtime.rate_hz: got a string (expected a number)");
  EXPECT_EQ(rig_error("\n[safety]\nmax_forse_N = 8\n"),
            f + ":3: safety.max_forse_N: unknown key (expected one of: max_force_N, max_motor_torque_Nm, "
                "max_torque_rate_Nm_per_s, passivity, rig_timeout_ticks, workspace_max_m, workspace_min_m)");
  EXPECT_EQ(rig_error("[rig]\nkind = \"usb\"\n"), f + ":2: rig.kind: got \"usb\" (expected \"sim\" or \"can\")");
  EXPECT_EQ(rig_error("[rig]\nkind = \"can\"\n"),
            f + ":1: rig.can: rig.kind = \"can\" needs a [rig.can] table (interface, node_ids, ...: docs/config.md)");
  EXPECT_EQ(rig_error("[device.limits]\nq_min_rad = [-1, -1, -1]\nq_max_rad = [1, -2, 1]\n"),
            f + ":3: device.limits.q_max_rad[1] must be > device.limits.q_min_rad[1] (-1), got -2");
  EXPECT_EQ(rig_error("[rig.sim]\nq0_rad = [0, nan, 0]\n"),
            f + ":2: rig.sim.q0_rad[1]: got nan (expected a finite number)");
  EXPECT_EQ(rig_error("[telemetry]\ncapacity = 1000\n"),
            f + ":2: telemetry.capacity: got 1000 (expected a power of two, 1..16777216)");
  EXPECT_EQ(rig_error("[contact]\nmax_points = -1\n"),
            f + ":2: contact.max_points must be in 0..128 (0: sized from the scene), got -1");
}

TEST(RigConfigErrors, EverySectionNamesFileLineAndKey) {
  // [realtime]
  expect_at(rig_error("[realtime]\ncpu = 1.5\n"), kRig, 2, "realtime.cpu: got a floating-point number");
  expect_at(rig_error("[realtime]\noverrun_fault_streak = 0\n"), kRig, 2, "realtime.overrun_fault_streak");
  expect_at(rig_error("[realtime]\noverrun_fault_streak = -1\n"), kRig, 2, "realtime.overrun_fault_streak: got -1");
  expect_at(rig_error("[realtime]\nlock_memory = \"yes\"\n"), kRig, 2, "realtime.lock_memory: got a string");
  expect_at(rig_error("[realtime]\npriority = 99999999999\n"), kRig, 2, "realtime.priority: got 99999999999");
  // [device]
  expect_at(rig_error("[device]\nkind = \"omega\"\n"), kRig, 2, "device.kind: got \"omega\"");
  expect_at(rig_error("[device]\nkind = \"gantry\"\n[device.phantom]\nl1_m = 0.2\n"), kRig, 3,
            "device.phantom: given, but device.kind is \"gantry\"");
  expect_at(rig_error("[device.phantom]\nl1_m = -0.2\n"), kRig, 2, "device.phantom.l1_m must be > 0, got -0.2");
  expect_at(rig_error("[device.phantom]\nelbow_max_rad = 2.0\n"), kRig, 2, "device.phantom.elbow_max_rad");
  expect_at(rig_error("[device.transmission]\ndirection = [1, 0, 1]\n"), kRig, 2,
            "device.transmission.direction[1] must be +1 or -1");
  expect_at(rig_error("[device.transmission]\ngear_ratio = [1, 2]\n"), kRig, 2,
            "device.transmission.gear_ratio: got an array of 2 (expected an array of 3 numbers)");
  expect_at(rig_error("[device]\nkind = \"gantry\"\n[device.gantry]\nradius_m = [0.005, 0, 0.005]\n"), kRig, 4,
            "device.gantry.radius_m[1] must be nonzero");
  // [mount]
  expect_at(rig_error("[mount]\nrotation = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]\n"), kRig, 2,
            "mount.rotation must be a rotation matrix");
  expect_at(rig_error("[mount]\nrotation = [[1, 0, 0], [0, 1, 0]]\n"), kRig, 2, "mount.rotation: expected 3 rows");
  expect_at(rig_error("[mount]\nrotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nrotation_deg = [0, 0, 0]\n"), kRig, 3,
            "mount.rotation_deg: given together with mount.rotation");
  expect_at(rig_error("[mount]\ntranslation_m = [0, 0, \"up\"]\n"), kRig, 2, "mount.translation_m[2]: got a string");
  // [safety]
  expect_at(rig_error("[safety]\nmax_motor_torque_Nm = [0.1, -0.1, 0.1]\n"), kRig, 2,
            "safety.max_motor_torque_Nm[1] must be finite and > 0");
  expect_at(rig_error("[safety]\nworkspace_min_m = [0, 0.2, 0]\n"), kRig, 2,
            "safety.workspace_min_m[1] must be < safety.workspace_max_m[1], got 0.2 >= 0.12");
  // The line is the one of the key the file gave, even when the validator names the other one first.
  EXPECT_EQ(rig_error("[safety]\nworkspace_max_m = [0.1, 0.1, -0.09]\n"),
            kRig.string() + ":2: safety.workspace_min_m[2] must be < safety.workspace_max_m[2], got -0.08 >= -0.09");
  expect_at(rig_error("[safety]\nrig_timeout_ticks = 0\n"), kRig, 2, "safety.rig_timeout_ticks must be > 0");
  expect_at(rig_error("[safety.passivity]\nmax_damping_Ns_per_m = 0\n"), kRig, 2,
            "safety.passivity.max_damping_Ns_per_m must be finite and > 0");
  expect_at(rig_error("[safety.passivity]\nenabled = 1\n"), kRig, 2, "safety.passivity.enabled: got an integer");
  expect_at(rig_error("[safety]\npassivity = 3\n"), kRig, 2, "safety.passivity: got an integer (expected a table)");
  // [contact]
  expect_at(rig_error("[contact]\nlaw = \"sticky-ish\"\n"), kRig, 2,
            "contact.law: got \"sticky-ish\" (expected \"sticky\", \"frictionless\" or \"coulomb\")");
  expect_at(rig_error("[contact]\nmu = -0.1\n"), kRig, 2, "contact.mu must be finite and >= 0");
  expect_at(rig_error("[contact]\nregularization = 0.5\n"), kRig, 2, "contact.regularization must be in");
  // [rig.sim]
  expect_at(rig_error("[rig.sim]\nhandle_mass_kg = -1\n"), kRig, 2, "rig.sim.handle_mass_kg must be >= 0, got -1");
  expect_at(rig_error("[rig.sim]\ncoulomb_friction_Nm = [0.1, 0.1, 0.1]\n"), kRig, 2,
            "rig.sim.breakaway_friction_Nm[0] must be >= rig.sim.coulomb_friction_Nm");
  expect_at(rig_error("[rig.sim]\nphysics_rate_hz = 100\n"), kRig, 2, "rig.sim.physics_rate_hz must be in [1e3, 1e6]");
  expect_at(rig_error("[rig.sim]\nenable = [[1.0, 0.5]]\n"), kRig, 2, "rig.sim.enable[0]: t1 = 0.5");
  expect_at(rig_error("[rig.sim]\nenable = [[1.0, 2.0, 3.0]]\n"), kRig, 2, "rig.sim.enable[0]: expected [t0, t1]");
  expect_at(rig_error("[rig.sim]\nenable = [[1.0, \"forever\"]]\n"), kRig, 2, "rig.sim.enable[0][1]: got \"forever\"");
  expect_at(rig_error("[rig.sim]\nenable = [[-inf, 1]]\n"), kRig, 2, "rig.sim.enable[0][0]: got -inf");
  expect_at(rig_error("[[rig.sim.hand]]\nt_s = 0.0\nx_m = [0, 0, 0]\n[[rig.sim.hand]]\nt_s = 0.0\nx_m = [0, 0, 0]\n"),
            kRig, 5, "rig.sim.hand[1].t_s must be > the previous waypoint's t_s");
  expect_at(rig_error("[[rig.sim.hand]]\nt_s = 0.0\n"), kRig, 1, "rig.sim.hand[0]: needs x_m");
  expect_at(rig_error("[[rig.sim.hand]]\nt_s = 0.0\nx = [0, 0, 0]\n"), kRig, 3, "rig.sim.hand.x: unknown key");
  expect_at(rig_error("[rig]\nkind = \"sim\"\n[rig.sim]\nhand_stiffness_N_m = -300\n"), kRig, 4,
            "rig.sim.hand_stiffness_N_m must be >= 0");
  // [telemetry]
  expect_at(rig_error("[telemetry]\nname = \"tensorhap\"\n"), kRig, 2, "telemetry.name: got \"tensorhap\"");
  expect_at(rig_error("[telemetry]\nname = \"/a/b\"\n"), kRig, 2, "telemetry.name");
  expect_at(rig_error("[telemetry]\ncapacity = 0\n"), kRig, 2, "telemetry.capacity: got 0");
  // top level
  expect_at(rig_error("name = \"x\"\n[safty]\nmax_force_N = 8\n"), kRig, 2, "safty: unknown key (expected one of:");
  expect_at(rig_error("name = 3\n"), kRig, 1, "name: got an integer (expected a string)");
  expect_at(rig_error("[safety]\nmax_force_N = \n"), kRig, 2, "");  // a TOML syntax error keeps its line
}

// ---- [rig.can] ----------------------------------------------------------------------------------------------------

const std::string kCanRig =
    "[realtime]\nrate_hz = 1000.0\n"
    "[device.transmission]\ngear_ratio = [13.3, 11.2, 11.2]\ndirection = [1.0, -1.0, 1.0]\n"
    "[rig]\nkind = \"can\"\n"
    "[rig.can]\n"
    "interface = \"vcan0\"\n"
    "node_ids = [1, 2, 3]\n"
    "counts_per_motor_rev = [4000, 4000, 2048]\n"
    "offset_rad = [0.0, 0.1, -0.2]\n"
    "rated_torque_mNm = [125, 125, 150]\n";  // [rig.can] is line 8, this line 13

TEST(RigConfig, CanRigTakesTheDriveScalingFromTheDeviceTransmission) {
  const RigConfig c = parse_rig_config(kCanRig +
                                           "bitrate = 0\nfd = true\nbus_off_recovery = \"restart\"\n"
                                           "drive_heartbeat_timeout_ms = 25\ndeadman_drive = 0\n",
                                       kRig);
  EXPECT_EQ(c.rig_kind, "can");
  const can::CanRigConfig& k = c.can;
  EXPECT_EQ(k.interface, "vcan0");
  ASSERT_EQ(k.master.drives.size(), 3u);
  EXPECT_EQ(k.master.drives[1].node_id, 2);
  EXPECT_EQ(k.master.drives[2].scaling.counts_per_motor_rev, 2048);
  EXPECT_EQ(k.master.drives[0].scaling.gear_ratio, 13.3);
  EXPECT_EQ(k.master.drives[1].scaling.direction, -1);
  EXPECT_EQ(k.master.drives[1].scaling.offset_rad, 0.1);
  EXPECT_EQ(k.master.drives[2].scaling.rated_torque_Nm, 0.150);
  EXPECT_EQ(k.master.sync_period_us, 1000);
  EXPECT_EQ(k.master.drive_heartbeat_timeout_us, 25000);
  EXPECT_EQ(k.master.bus_off_recovery, can::BusOffRecovery::kRestart);
  EXPECT_EQ(k.master.deadman_drive, 0);
  EXPECT_EQ(k.master.bitrate, 0);
  EXPECT_TRUE(k.fd);
  EXPECT_FALSE(parse_rig_config(kCanRig, kRig).can.fd);
}

TEST(RigConfigErrors, CanRigMessagesNameTheKeyTheFileUses) {
  const std::string f = kRig.string();
  EXPECT_EQ(rig_error(kCanRig + "node_ids_x = 1\n"),
            f + ":14: rig.can.node_ids_x: unknown key (expected one of: abort_connection_option, bitrate, "
                "boot_timeout_ms, bus_off_recovery, counts_per_motor_rev, deadman_drive, deadman_statusword_bit, "
                "drive_heartbeat_period_ms, drive_heartbeat_timeout_ms, enable_timeout_ms, fault_reaction_option, fd, "
                "interface, master_heartbeat_period_ms, master_heartbeat_timeout_ms, master_node_id, "
                "max_frames_per_read, max_torque_per_mille, node_ids, offset_rad, pdo_timeout_cycles, "
                "quick_stop_option, rated_torque_mNm, sdo_timeout_ms, send_busy_fault_streak, start_timeout_ms, "
                "torque_actual_pdo, velocity_filter_hz, velocity_pdo)");
  // The master's own validation, mapped back to the file's keys and lines.
  EXPECT_EQ(rig_error(kCanRig + "drive_heartbeat_timeout_ms = 5\n"),
            f + ":14: rig.can.drive_heartbeat_timeout_ms: must exceed rig.can.drive_heartbeat_period_ms");
  expect_at(rig_error(kCanRig + "master_node_id = 2\n"), kRig, 10,
            "rig.can.node_ids[1]: is the master's own node id 2");
  expect_at(rig_error(kCanRig + "quick_stop_option = 4\n"), kRig, 14, "rig.can.quick_stop_option: 0x605A");
  expect_at(rig_error(kCanRig + "bus_off_recovery = \"retry\"\n"), kRig, 14,
            "rig.can.bus_off_recovery: got \"retry\" (expected \"latch\" or \"restart\")");
  expect_at(rig_error("[realtime]\nrate_hz = 3000.0\n" + kCanRig.substr(kCanRig.find("[device"))), kRig, 2,
            "is not a whole number of us");
  // 4 kHz over a 1 Mbit/s bus with three drives does not fit.
  expect_at(rig_error("[realtime]\nrate_hz = 4000.0\n" + kCanRig.substr(kCanRig.find("[device"))), kRig, 8,
            "bits per 250 us period");
}

TEST(RigConfigErrors, AMissingFileIsNamed) {
  try {
    load_rig_config("/nonexistent/rig.toml");
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/rig.toml: cannot open the rig file");
  }
}

// ---- [[tool]] tables of a scene -----------------------------------------------------------------------------------

const std::string kSceneHead =
    "name = \"organ\"\n"
    "[mesh]\n"
    "file = \"organ.msh\"\n"
    "unit = \"cm\"\n"
    "[material]\n"
    "youngs_pa = 3000.0\n"
    "poisson = 0.3\n";  // 7 lines: the builder's keys, ignored here

TEST(SceneTools, ToolsAreParsedInOrderAndTheRestIsIgnored) {
  const SceneTools t = parse_scene_tools(kSceneHead +
                                             "[[tool]]\n"
                                             "name = \"probe\"\n"
                                             "radius_m = 0.005\n"
                                             "[[tool]]\n"
                                             "name = \"retractor\"\n"
                                             "shape = \"capsule\"\n"
                                             "radius_m = 0.004\n"
                                             "length_m = 0.05\n"
                                             "axis = [0.0, 3.0, 4.0]\n"
                                             "mount = \"fixed\"\n"
                                             "tip_m = [0.01, 0.02, 0.03]\n"
                                             "[[tool]]\n"
                                             "name = \"hook\"\n"
                                             "radius_m = 0.002\n"
                                             "mount = \"device\"\n"
                                             "offset_m = [0.0, 0.0, -0.01]\n",
                                         kScene);
  EXPECT_EQ(t.scene_path, kScene);
  ASSERT_EQ(t.tools.size(), 3u);
  EXPECT_EQ(t.tools[0].name, "probe");
  EXPECT_EQ(t.tools[0].spec.shape, rt::ToolShape::kSphere);
  EXPECT_EQ(t.tools[0].spec.radius_m, 0.005);
  EXPECT_EQ(t.tools[0].mount.kind, rt::ToolMount::Kind::kDevice);
  EXPECT_EQ(t.tools[0].mount.offset_device_m, rt::Vec3::Zero());
  EXPECT_EQ(t.tools[1].name, "retractor");
  EXPECT_EQ(t.tools[1].spec.shape, rt::ToolShape::kCapsule);
  EXPECT_EQ(t.tools[1].spec.length_m, 0.05);
  expect_vec(t.tools[1].spec.axis, 0, 0.6, 0.8);  // normalized
  EXPECT_EQ(t.tools[1].mount.kind, rt::ToolMount::Kind::kFixed);
  expect_vec(t.tools[1].mount.tip_scene_m, 0.01, 0.02, 0.03);
  expect_vec(t.tools[2].mount.offset_device_m, 0, 0, -0.01);

  const RigConfig rig = parse_rig_config("[mount]\ntranslation_m = [0, 0, 0.1]\n", kRig);
  const rt::ControllerConfig cc = controller_config(rig, t);
  expect_vec(cc.t_scene_device_m, 0, 0, 0.1);
  EXPECT_EQ(cc.mounts[1].kind, rt::ToolMount::Kind::kFixed);
  EXPECT_EQ(tool_specs(t, RigConfig{}).size(), 3u);
}

TEST(SceneToolsErrors, SceneWithoutToolsIsRejected) {
  EXPECT_EQ(
      tools_error(kSceneHead),
      kScene.string() + ": tool: the scene has no [[tool]] table (expected 1..4 tools for tensorhapd, docs/config.md)");
  expect_at(tools_error("tool = \"probe\"\n" + kSceneHead), kScene, 1, "tool: got a string (expected [[tool]] tables)");
  std::string five = kSceneHead;
  for (int i = 0; i < 5; ++i) five += "[[tool]]\nname = \"t" + std::to_string(i) + "\"\nradius_m = 0.005\n";
  expect_at(tools_error(five), kScene, 20, "tool: more than 4 tools");
}

TEST(SceneToolsErrors, BadToolsAreRejected) {
  const std::string f = kScene.string();
  EXPECT_EQ(tools_error(kSceneHead + "[[tool]]\nname = \"probe\"\nshape = \"cube\"\nradius_m = 0.005\n"),
            f + ":10: tool[0].shape: got \"cube\" (expected \"sphere\" or \"capsule\")");
  EXPECT_EQ(tools_error(kSceneHead + "[[tool]]\nname = \"probe\"\nradius_m = 5\n"),
            f + ":10: tool[0].radius_m: got 5.000000 (expected 0 < radius_m <= 0.1 m)");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"probe\"\nradius_m = -0.005\n"), kScene, 10,
            "tool[0].radius_m: got -0.005");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"probe\"\n"), kScene, 8, "tool[0]: needs 'radius_m'");
  const std::string capsule = kSceneHead + "[[tool]]\nname = \"c\"\nshape = \"capsule\"\nradius_m = 0.004\n";
  expect_at(tools_error(capsule + "length_m = 0.05\naxis = [0, 0, 0]\n"), kScene, 13,
            "tool[0].axis: is zero (expected a direction");
  expect_at(tools_error(capsule + "length_m = 0.05\naxis = [0, 1]\n"), kScene, 13, "tool[0].axis: got an array of 2");
  expect_at(tools_error(capsule), kScene, 8, "tool[0]: needs 'length_m'");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"p\"\nradius_m = 0.005\naxis = [0, 0, 1]\n"), kScene, 11,
            "tool[0].axis: only for shape = \"capsule\"");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"p\"\nradius_m = 0.005\nmount = \"fixed\"\n"), kScene, 8,
            "tool[0]: needs 'tip_m'");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"p\"\nradius_m = 0.005\nmount = \"arm\"\n"), kScene, 11,
            "tool[0].mount: got \"arm\"");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"p\"\nradius_m = 0.005\ntip_m = [0, 0, 0]\n"), kScene, 11,
            "tool[0].tip_m: only for mount = \"fixed\"");
  expect_at(tools_error(kSceneHead + "[[tool]]\nname = \"p\"\nradius_m = 0.005\nradius = 1\n"), kScene, 11,
            "tool.radius: unknown key");
  expect_at(tools_error(kSceneHead + "[[tool]]\nradius_m = 0.005\n"), kScene, 8, "tool[0]: needs 'name'");
  expect_at(
      tools_error(kSceneHead + "[[tool]]\nname = \"p\"\nradius_m = 0.005\n[[tool]]\nname = \"p\"\nradius_m = 0.005\n"),
      kScene, 12, "tool[1].name: \"p\" is used twice");
}

// ---- the shipped files ---------------------------------------------------------------------------------------------

TEST(ShippedConfig, SimRigLoadsAndItsScheduleArmsTheSafetyStage) {
  const RigConfig c = load_rig_config(kSource / "config/rigs/sim.toml");
  EXPECT_EQ(c.realtime.policy, rt::RealtimePolicy::kIgnore);
  EXPECT_EQ(c.realtime.rate_hz, 1000.0);
  EXPECT_EQ(c.device.kind, rt::DeviceKind::kPhantom);
  EXPECT_TRUE(c.safety.passivity.enabled);
  EXPECT_EQ(c.contact.law, rt::ContactLaw::kCoulomb);
  EXPECT_EQ(c.telemetry.name, "/tensorhap.telemetry");
  EXPECT_EQ(c.telemetry.capacity, 8192u);
  // Device up (+y) is scene up (+z).
  EXPECT_TRUE((c.R_scene_device * rt::Vec3::UnitY()).isApprox(rt::Vec3::UnitZ(), 1e-12));

  const auto device = rt::make_device(c.device);
  const drivers::SimRig rig(*device, c.sim);
  // The dead-man starts released (the safety stage arms on a fresh press) and is then held for good.
  EXPECT_FALSE(rig.enable_held_at(0.0));
  EXPECT_TRUE(rig.enable_held_at(0.25));
  EXPECT_TRUE(rig.enable_held_at(1e6));
  // Every hand target stays inside the workspace box and within the joint limits.
  ASSERT_GE(c.sim.hand_waypoints.size(), 5u);
  for (double t = 0; t <= c.sim.hand_waypoints.back().t_s + 0.5; t += 0.01) {
    rt::Vec3 x, xd;
    rig.hand_target(t, &x, &xd);
    EXPECT_TRUE((x.array() > c.safety.workspace_min_m.array()).all() &&
                (x.array() < c.safety.workspace_max_m.array()).all())
        << "t = " << t << ": " << x.transpose();
    rt::Vec3 q;
    EXPECT_TRUE(device->inverse(x, &q)) << "t = " << t << ": " << x.transpose();
  }
}

TEST(ShippedConfig, BundledScenesHaveTools) {
  const SceneTools liver = load_scene_tools(kSource / "config/scenes/liver.toml");
  ASSERT_EQ(liver.tools.size(), 1u);
  EXPECT_EQ(liver.tools[0].name, "probe");
  EXPECT_EQ(liver.tools[0].spec.radius_m, 0.005);
  EXPECT_EQ(liver.tools[0].mount.kind, rt::ToolMount::Kind::kDevice);

  const SceneTools fine = load_scene_tools(kSource / "config/scenes/liver_fine.toml");
  ASSERT_EQ(fine.tools.size(), 2u);
  EXPECT_EQ(fine.tools[0].spec.radius_m, 0.004);
  EXPECT_EQ(fine.tools[1].name, "retractor");
  EXPECT_EQ(fine.tools[1].spec.shape, rt::ToolShape::kCapsule);
  EXPECT_EQ(fine.tools[1].mount.kind, rt::ToolMount::Kind::kFixed);
}

}  // namespace
}  // namespace tensorhap::daemon
