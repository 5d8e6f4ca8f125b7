// The whole tick on the simulated rig, stepped in simulated time (the real-time thread is tested elsewhere): a held
// press renders the force the bank gives for that displacement; energy stays bounded at and beyond the device's
// stable stiffness with the passivity controller; faults zero the torque in the tick they happen.
#include "tensorhap/rt/controller.h"

#include <gtest/gtest.h>
#include <Eigen/LU>

#include <cmath>
#include <memory>

#include "../contact/contact_fixture.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/drivers/sim_rig.h"

namespace tensorhap::rt {
namespace {

using testing::Block;
using testing::kLz;
using V3 = Eigen::Vector3d;

std::int64_t fake_ns = 0;
std::int64_t fake_clock() noexcept { return fake_ns += 100; }

constexpr std::int64_t kPeriod = 1'000'000;  // 1 kHz

SafetyConfig safety_for(DeviceKind kind) {
  SafetyConfig c;
  const WorkspaceBox box = default_workspace_box(kind);
  c.workspace_min_m = box.min_m;
  c.workspace_max_m = box.max_m;
  c.max_force_N = 8.0;
  c.max_motor_torque_Nm = V3::Constant(kind == DeviceKind::kPhantom ? 0.16 : 0.1);
  c.max_torque_rate_Nm_per_s = V3::Constant(50.0);
  return c;
}

// One device + rig + solver + controller over a ContactModel, stepped by hand.
struct Loop {
  std::unique_ptr<Device> device;
  std::unique_ptr<drivers::SimRig> rig;
  std::unique_ptr<ContactSolver> solver;
  std::unique_ptr<Controller> controller;
  std::unique_ptr<ControllerState> state;
  std::int64_t t_ns = 0;

  Loop(const ContactModel& model, DeviceKind kind, const drivers::SimRigConfig& sim, const ContactConfig& contact,
       const ToolSpec& tool, const ControllerConfig& cc, const SafetyConfig& safety) {
    device = make_device(kind == DeviceKind::kPhantom ? default_phantom_config() : default_gantry_config());
    rig = std::make_unique<drivers::SimRig>(*device, sim);
    solver = std::make_unique<ContactSolver>(model, contact, std::span(&tool, 1));
    controller = std::make_unique<Controller>(*device, *rig, *solver, cc, &fake_clock);
    state = std::make_unique<ControllerState>(model, safety);
    rig->start(0);
  }
  void run_until(double t_s, bool overrun = false) {
    while (t_ns < static_cast<std::int64_t>(t_s * 1e9)) {
      t_ns += kPeriod;
      controller->step(t_ns, overrun, state.get());
    }
  }
  // The force the motors apply to the hand, device frame, from the torques actually applied (J^-T tau_joint).
  V3 rendered_force() const {
    V3 x;
    Mat3 J;
    device->forward(rig->q(), &x, &J);
    return J.transpose().fullPivLu().solve(device->joint_torque(rig->applied_motor_torque_Nm()));
  }
};

TEST(ClosedLoop, HeldPressRendersTheBankForceOnTheLiver) {
  // The bundled liver, a Phantom whose home is 2 cm above the top node, a 1 mm sticky probe, and a hand that pulls
  // the handle 2.5 cm down and holds: the steady-state force on the hand must be what the bank gives for the
  // node's displacement (tensorhap-build query's formula), computed here from the simulator's true joint angles
  // and the torques the motors really apply.
  scene::Model model = scene::build_model(scene::load_scene(TENSORHAP_SOURCE_DIR "/config/scenes/liver.toml"));
  builder::BuildOptions opt;
  const builder::BuildResult built = builder::build_bank(model, opt);
  const auto dir = fixtures::temp_dir("closed_loop_liver");
  bank::write_bank(dir / "liver.bank", built.data);
  const bank::Bank bank = bank::Bank::open(dir / "liver.bank");
  const ContactModel cm(bank);
  std::uint32_t top = 0;
  for (std::uint32_t k = 0; k < cm.num_stored(); ++k)
    if (cm.candidate(k) >= 0 && (cm.candidate(top) < 0 || cm.rest(k).z() > cm.rest(top).z())) top = k;

  ControllerConfig cc;  // device y up -> scene z, device z (toward the user) -> scene -y
  cc.R_scene_device << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  cc.t_scene_device_m = cm.rest(top) + V3(0, 0, 0.02);
  ContactConfig contact;
  contact.law = ContactLaw::kSticky;
  contact.footprint_samples = false;
  ToolSpec probe;
  probe.radius_m = 0.001;
  drivers::SimRigConfig sim = drivers::default_sim_config(DeviceKind::kPhantom);
  sim.hand_waypoints = {{0.0, V3::Zero()}, {0.3, V3::Zero()}, {2.0, V3(0, -0.025, 0)}};
  sim.enable_held = {{0.1, std::numeric_limits<double>::infinity()}};
  Loop loop(cm, DeviceKind::kPhantom, sim, contact, probe, cc, safety_for(DeviceKind::kPhantom));
  loop.run_until(4.0);

  const ControllerState& s = *loop.state;
  ASSERT_EQ(s.safety.faults(), 0u);
  ASSERT_EQ(s.contact.num_points, 1);
  ASSERT_EQ(s.contact.points[0].node[0], top);
  V3 x_true;
  loop.device->forward(loop.rig->q(), &x_true, nullptr);
  const V3 tip_true = cc.R_scene_device * x_true + cc.t_scene_device_m;
  const V3 d = tip_true + s.contact.points[0].anchor - cm.rest(top);
  EXPECT_GT(d.norm(), 0.003) << "the press is several mm deep";
  builder::ContactSet set;
  set.nodes = {bank.nodes()[top].mesh_index};
  set.disp_m = {d};
  const builder::Response ref = builder::bank_response(builder::BankRef::of(bank), set, false);
  const V3 f_hand_scene = cc.R_scene_device * loop.rendered_force();
  const V3 expected = -ref.force_n[0];  // the organ pushes the tool back with minus the force on the node
  std::printf("press %.2f mm: rendered %.4f N, bank %.4f N, difference %.3f%%\n", 1e3 * d.norm(), f_hand_scene.norm(),
              expected.norm(), 100 * (f_hand_scene - expected).norm() / expected.norm());
  EXPECT_LT((f_hand_scene - expected).norm(), 0.01 * expected.norm());
  EXPECT_GT(f_hand_scene.z(), 0);
  std::filesystem::remove_all(dir);
}

// Gantry over a block whose single-node contact stiffness is `k_N_per_m`, handle free (no hand), started 2 mm
// above the node, falling at 5 cm/s under a weak gravity onto a frictionless 1 mm probe: it bounces. Returns the
// largest mechanical energy (kinetic + potential) between bounces after the first second, relative to the start.
double bounce_energy_growth(double k_N_per_m, double damping_Nms, bool passivity, double seconds) {
  static Block ref("closed_loop_ref");  // E = 3 kPa: gives the stiffness per pascal
  const std::uint32_t node = ref.top_node(0.03, 0.03);
  const double k_ref = 1 / ref.bank->candidates()[static_cast<std::size_t>(ref.contact->candidate(node))].c_nn[8];
  Block b("closed_loop_bounce", 0.0, "float64", 3000.0 * k_N_per_m / k_ref);
  const std::uint32_t n = b.top_node(0.03, 0.03);
  ControllerConfig cc;
  cc.t_scene_device_m = b.contact->rest(n) + V3(0, 0, 0.001 + 0.002);
  ContactConfig contact;
  ToolSpec probe;
  probe.radius_m = 0.001;
  drivers::SimRigConfig sim = drivers::default_sim_config(DeviceKind::kGantry);
  sim.coulomb_friction_Nm = sim.breakaway_friction_Nm = V3::Zero();
  sim.viscous_damping_Nms = V3::Constant(damping_Nms);  // at the handle: b = damping / r^2
  sim.qd0 = V3(0, 0, -0.05 / 0.005);
  sim.gravity_m_s2 = V3(0, 0, -0.5);  // brings the handle back for the next bounce
  sim.hand_stiffness_N_m = 0;
  sim.hand_damping_Ns_m = 0;
  sim.enable_held = {{0.0, 0.0005}, {0.002, std::numeric_limits<double>::infinity()}};  // a fresh press arms safety
  SafetyConfig safety = safety_for(DeviceKind::kGantry);
  safety.passivity.enabled = passivity;
  safety.max_torque_rate_Nm_per_s = V3::Constant(1e6);
  Loop loop(*b.contact, DeviceKind::kGantry, sim, contact, probe, cc, safety);
  const double e0 = loop.rig->energy().kinetic_J;
  double worst = 0;
  while (loop.t_ns < static_cast<std::int64_t>(seconds * 1e9)) {
    loop.run_until(1e-9 * static_cast<double>(loop.t_ns + kPeriod));
    double elastic = 0;
    for (int p = 0; p < loop.state->contact.num_points; ++p)
      elastic += 0.5 * loop.state->contact.points[static_cast<std::size_t>(p)].force_N.dot(
                           loop.state->contact.points[static_cast<std::size_t>(p)].disp_m);
    const double e = loop.rig->energy().kinetic_J + elastic - loop.rig->energy().gravity_work_J;
    // Out of contact the handle's mechanical energy is unambiguous (in contact the quasi-static organ's energy
    // depends on when the penetration was sampled): that is what must not grow from bounce to bounce.
    if (loop.t_ns > 1'000'000'000 && loop.state->contact.num_points == 0) worst = std::max(worst, e / e0);
    EXPECT_EQ(loop.state->safety.faults(), 0u)
        << loop.state->safety.first_fault().reason << " at tick " << loop.state->safety.first_fault().tick;
    if (loop.state->safety.faults()) break;
  }
  return worst;
}

TEST(ClosedLoop, EnergyStaysBoundedAtTheStableStiffnessAndWithPassivityBeyondIt) {
  // A sampled (zero-order-hold) spring of stiffness k on a device with physical damping b is passive only while
  // b > kT/2 (Colgate & Schenkel): the device's maximum stable stiffness is 2b/T. The gantry's default damping,
  // 1e-5 N m s/rad on a 5 mm capstan, is b = 0.4 N s/m at the handle, so 800 N/m at 1 kHz: at half of that the
  // bouncing handle loses energy by itself. A nearly undamped device (b = 4e-4 N s/m) on a 4000 N/m contact,
  // 10000x beyond its bound, gains energy every bounce, unless the passivity controller dissipates it.
  const double stable = bounce_energy_growth(400.0, 1e-5, false, 4.0);
  const double stable_pc = bounce_energy_growth(400.0, 1e-5, true, 4.0);
  const double unstable = bounce_energy_growth(4000.0, 1e-8, false, 4.0);
  const double controlled = bounce_energy_growth(4000.0, 1e-8, true, 4.0);
  std::printf(
      "largest energy between bounces after 1 s / initial: k = 400 N/m, b = 0.4 N s/m: %.3f (PC on %.3f); k = 4000 "
      "N/m, "
      "b = 4e-4 N s/m: without PC %.3f, with PC %.3f\n",
      stable, stable_pc, unstable, controlled);
  EXPECT_LT(stable, 1.02);
  EXPECT_LT(stable_pc, 1.02);
  EXPECT_GT(unstable, 1.5) << "the test case must really be active without the controller";
  EXPECT_LT(controlled, 1.05);
}

// Gantry pressing a stiff block through the hand, for the fault and limit tests.
struct PressRig {
  Block& block() {
    static Block b("closed_loop_faults", 0.0, "float64", 30000.0);
    return b;
  }
  std::unique_ptr<Loop> make(const drivers::SimRigConfig& sim, const SafetyConfig& safety) {
    Block& b = block();
    const std::uint32_t n = b.top_node(0.03, 0.03);
    ControllerConfig cc;
    cc.t_scene_device_m = b.contact->rest(n) + V3(0, 0, 0.003);
    ContactConfig contact;
    ToolSpec probe;
    probe.radius_m = 0.002;
    return std::make_unique<Loop>(*b.contact, DeviceKind::kGantry, sim, contact, probe, cc, safety);
  }
  static drivers::SimRigConfig pressing(double depth_m) {
    drivers::SimRigConfig sim = drivers::default_sim_config(DeviceKind::kGantry);
    sim.hand_waypoints = {{0.0, V3::Zero()}, {0.2, V3::Zero()}, {1.0, V3(0, 0, -0.001 - depth_m)}};
    sim.enable_held = {{0.05, std::numeric_limits<double>::infinity()}};
    return sim;
  }
};

TEST(ClosedLoop, NanEncoderZeroesTorqueInTheSameTick) {
  PressRig pr;
  auto loop = pr.make(PressRig::pressing(0.004), safety_for(DeviceKind::kGantry));
  loop->run_until(1.5);
  ASSERT_GT(loop->state->command.motor_torque.norm(), 0) << "pressing: torque is on";
  loop->rig->inject_nan_encoder(1.5005);
  loop->run_until(1.501);
  EXPECT_FALSE(loop->state->command.enable);
  EXPECT_EQ(loop->state->command.motor_torque.norm(), 0);
  EXPECT_TRUE(has(loop->state->safety.faults(), Fault::kNonFiniteInput));
  EXPECT_EQ(loop->state->safety.first_fault().tick, loop->state->tick - 1) << "latched in the tick it happened";
  loop->rig->clear_faults();
  loop->run_until(1.6);
  EXPECT_EQ(loop->state->command.motor_torque.norm(), 0) << "latched: stays off until an explicit reset";
}

TEST(ClosedLoop, OverrunStreakAndDeadManZeroTorque) {
  PressRig pr;
  {
    auto loop = pr.make(PressRig::pressing(0.004), safety_for(DeviceKind::kGantry));
    loop->run_until(1.5);
    ASSERT_GT(loop->state->command.motor_torque.norm(), 0);
    loop->run_until(1.501, /*overrun=*/true);
    EXPECT_EQ(loop->state->command.motor_torque.norm(), 0);
    EXPECT_TRUE(has(loop->state->safety.faults(), Fault::kOverrun));
  }
  {
    drivers::SimRigConfig sim = PressRig::pressing(0.004);
    sim.enable_held = {{0.05, 1.5}, {1.6, std::numeric_limits<double>::infinity()}};
    auto loop = pr.make(sim, safety_for(DeviceKind::kGantry));
    loop->run_until(1.49);
    ASSERT_GT(loop->state->command.motor_torque.norm(), 0);
    loop->run_until(1.501);
    EXPECT_EQ(loop->state->command.motor_torque.norm(), 0) << "released: zero in the same tick";
    EXPECT_EQ(loop->state->safety.faults(), 0u) << "the dead-man is an input, not a fault";
    loop->run_until(1.7);
    EXPECT_GT(loop->state->command.motor_torque.norm(), 0)
        << "held again: torque comes back; faults " << loop->state->safety.faults() << ", points "
        << loop->state->contact.num_points << ", enable " << loop->state->rig.enable;
  }
}

TEST(ClosedLoop, ClampsAndSlewLimitsHoldUnderAStep) {
  // The hand rams the handle 1 cm into a stiff block within 50 ms: the model asks for more than the limits.
  PressRig pr;
  drivers::SimRigConfig sim = drivers::default_sim_config(DeviceKind::kGantry);
  sim.hand_stiffness_N_m = 3000;
  sim.hand_waypoints = {{0.0, V3::Zero()}, {0.2, V3::Zero()}, {0.25, V3(0, 0, -0.013)}};
  sim.enable_held = {{0.05, std::numeric_limits<double>::infinity()}};
  SafetyConfig safety = safety_for(DeviceKind::kGantry);
  safety.max_force_N = 2.0;
  safety.max_motor_torque_Nm = V3::Constant(0.012);
  // The virtual coupling (the gantry's 400 N/m) bounds how fast the model force rises under the ram (~100 N/s,
  // 0.5 N m/s at the 5 mm capstan): a slew limit below that must engage.
  safety.max_torque_rate_Nm_per_s = V3::Constant(0.2);
  safety.passivity.enabled = false;
  auto loop = pr.make(sim, safety);
  V3 prev = V3::Zero();
  double peak_model = 0;
  while (loop->t_ns < 1'000'000'000) {
    loop->run_until(1e-9 * static_cast<double>(loop->t_ns + kPeriod));
    const TickSample& o = loop->state->sample;
    const V3 f_out(o.f_out_N[0], o.f_out_N[1], o.f_out_N[2]);
    const V3 tau = loop->state->command.motor_torque;
    peak_model = std::max(peak_model, V3(o.f_model_N[0], o.f_model_N[1], o.f_model_N[2]).norm());
    EXPECT_LE(f_out.norm(), 2.0 + 1e-12);
    EXPECT_LE(tau.cwiseAbs().maxCoeff(), 0.012 + 1e-12);
    EXPECT_LE((tau - prev).cwiseAbs().maxCoeff(), 0.2 * 1e-3 + 1e-12);
    prev = tau;
  }
  EXPECT_GT(peak_model, 2.0) << "the step really exceeded the force limit";
  EXPECT_GT(loop->state->safety.stats().slew_limited_ticks, 0u);
}

}  // namespace
}  // namespace tensorhap::rt
