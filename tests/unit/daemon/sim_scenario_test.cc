// The shipped sim rig (config/rigs/sim.toml) on the bundled liver (config/scenes/liver.toml, its [[tool]] probe),
// run through the real controller in simulated time: the scripted hand presses ~1 cm in, slides, and lets go,
// with no fault. This checks the mount and the hand numbers, not the parser.
#include <gtest/gtest.h>

#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rt/controller.h"
#include "tensorhapd/config.h"

namespace tensorhap::daemon {
namespace {

std::int64_t fake_ns = 0;
std::int64_t fake_clock() noexcept { return fake_ns += 100; }

TEST(SimScenario, TheShippedRigPressesTheLiverAboutOneCentimetreAndLetsGo) {
  const std::filesystem::path src = TENSORHAP_SOURCE_DIR;
  const RigConfig rig = load_rig_config(src / "config/rigs/sim.toml");
  const SceneTools tools = load_scene_tools(src / "config/scenes/liver.toml");

  const scene::Model model = scene::build_model(scene::load_scene(src / "config/scenes/liver.toml"));
  const builder::BuildResult built = builder::build_bank(model, builder::BuildOptions{});
  const auto bank_path =
      std::filesystem::temp_directory_path() / ("daemon_sim_scenario_" + std::to_string(::getpid()) + ".bank");
  bank::write_bank(bank_path, built.data);
  const bank::Bank bank = bank::Bank::open(bank_path);
  std::filesystem::remove(bank_path);
  const rt::ContactModel cm(bank);
  std::uint32_t top = 0;
  for (std::uint32_t k = 0; k < cm.num_stored(); ++k)
    if (cm.candidate(k) >= 0 && (cm.candidate(top) < 0 || cm.rest(k).z() > cm.rest(top).z())) top = k;

  const auto device = rt::make_device(rig.device);
  drivers::SimRig sim(*device, rig.sim);
  const std::vector<rt::ToolSpec> specs = tool_specs(tools, rig);
  const rt::ContactSolver solver(cm, rig.contact, specs);
  const rt::Controller controller(*device, sim, solver, controller_config(rig, tools), &fake_clock);
  auto state = std::make_unique<rt::ControllerState>(cm, rig.safety);
  sim.start(0);

  const double radius = specs[0].radius_m;
  // How deep the ball's lowest point is below the top node's rest height (true handle position).
  auto depth = [&] {
    rt::Vec3 x;
    device->forward(sim.q(), &x, nullptr);
    const rt::Vec3 tip = rig.R_scene_device * x + rig.t_scene_device_m;
    return cm.rest(top).z() - (tip.z() - radius);
  };
  const std::int64_t period = rig.realtime.period_ns();
  std::int64_t t_ns = 0;
  auto run_until = [&](double t_s) {
    while (t_ns < static_cast<std::int64_t>(t_s * 1e9)) {
      t_ns += period;
      controller.step(t_ns, false, state.get());
    }
  };

  run_until(0.3);
  EXPECT_NEAR(depth(), -0.015, 1e-3) << "home: the ball 1.5 cm above the top";
  run_until(1.5);
  EXPECT_EQ(state->contact.num_points, 0) << "1 mm above: no contact yet";
  run_until(5.0);
  ASSERT_EQ(state->safety.faults(), 0u);
  const double pressed = depth();
  std::printf("held press: %.2f mm deep, organ force %.3f N\n", 1e3 * pressed, state->contact.tools[0].force_N.norm());
  EXPECT_NEAR(pressed, 0.010, 0.0015);
  EXPECT_GT(state->contact.num_points, 0);
  run_until(7.5);
  ASSERT_EQ(state->safety.faults(), 0u);
  EXPECT_GT(state->contact.num_points, 0) << "still on the liver after the slide";
  std::printf("after the slide: %.2f mm below the top node's height\n", 1e3 * depth());
  run_until(10.0);
  EXPECT_EQ(state->safety.faults(), 0u);
  EXPECT_EQ(state->contact.num_points, 0) << "released";
  EXPECT_LT(depth(), -0.01);
}

}  // namespace
}  // namespace tensorhap::daemon
