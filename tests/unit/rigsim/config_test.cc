// tensorhap-rigsim's configuration (apps/rigsim/rigsim_config): config/rigs/vcan.toml loads with tensorhapd's
// parser; messages keep their file:line; the simulation config it makes (nodes, scaling, --nodes subsets); node
// lists.
#include "rigsim/rigsim_config.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

namespace tensorhap::rigsim_app {
namespace {

std::string vcan_text() {
  std::ifstream f(std::string(TENSORHAP_SOURCE_DIR) + "/config/rigs/vcan.toml");
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string error_of(const std::string& text) {
  try {
    parse_rigsim_config(text, "vcan.toml");
  } catch (const daemon::ConfigError& e) {
    return e.what();
  }
  return "";
}

int line_of(const std::string& text, const std::string& needle) {
  const std::size_t p = text.find(needle);
  EXPECT_NE(p, std::string::npos) << needle;
  int line = 1;
  for (std::size_t i = 0; i < p; ++i) line += text[i] == '\n';
  return line;
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const std::size_t p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return s.replace(p, from.size(), to);
}

TEST(RigsimConfig, LoadsTheVcanRig) {
  const RigsimConfig c = load_rigsim_config(std::string(TENSORHAP_SOURCE_DIR) + "/config/rigs/vcan.toml");
  EXPECT_EQ(c.rig.name, "vcan");
  EXPECT_EQ(c.rig.can.interface, "vcan0");
  EXPECT_EQ(c.rig.can.master.drives[0].node_id, 1);
  EXPECT_EQ(c.rig.can.master.drives[2].node_id, 3);
  EXPECT_EQ(c.rig.can.master.drives[1].scaling.counts_per_motor_rev, 4000.0);
  EXPECT_EQ(c.rig.can.master.drives[0].scaling.rated_torque_Nm * 1000, 100.0);
  EXPECT_EQ(c.rig.can.master.drives[0].scaling.max_torque_per_mille, 1600);
  EXPECT_EQ(c.rig.can.master.deadman_drive, 0);
  EXPECT_EQ(c.rig.sim.hand_waypoints.size(), 7U);
  EXPECT_EQ(c.rig.device.kind, rt::DeviceKind::kPhantom);
  EXPECT_EQ(c.rig.realtime.rate_hz, 1000.0);
  // The motor encoders times the gears are the sim's joint encoders.
  for (int j = 0; j < 3; ++j)
    EXPECT_NEAR(c.rig.can.master.drives[static_cast<std::size_t>(j)].scaling.counts_per_motor_rev *
                    c.rig.device.transmission.gear_ratio[j],
                c.rig.sim.encoder_counts_per_rev[j], 1e-6);
}

TEST(RigsimConfig, SimulationConfigFromTheRig) {
  const RigsimConfig c = parse_rigsim_config(vcan_text(), "vcan.toml");
  const auto device = rt::make_device(c.rig.device);
  rigsim::RigSimulationConfig rc = simulation_config(c, {});
  ASSERT_EQ(rc.nodes.size(), 3U);
  EXPECT_EQ(rc.nodes[1].node_id, 2);
  EXPECT_EQ(rc.nodes[0].rated_torque_mNm, 100U);
  EXPECT_EQ(rc.nodes[0].max_torque_per_mille, 1600);
  EXPECT_EQ(rc.nodes[0].deadman_statusword_bit, 14);
  EXPECT_EQ(rc.nodes[1].deadman_statusword_bit, -1);
  EXPECT_EQ(rc.joints[1].gear_ratio, 11.2);
  EXPECT_EQ(rc.joints[0].direction, 1);
  EXPECT_EQ(simulation_config(c, {1, 2}).nodes.size(), 2U);
  EXPECT_THROW(simulation_config(c, {9}), std::invalid_argument);
  EXPECT_THROW(simulation_config(c, {2}), std::invalid_argument);  // joint 1 without joint 0
  const rigsim::RigSimulation sim(*device, c.rig.sim, rc);
  EXPECT_EQ(sim.node_count(), 3U);
}

TEST(RigsimConfig, ErrorsKeepFileAndLine) {
  const std::string text = vcan_text();
  // A bad [rig.sim] value: tensorhapd's message, on its line.
  const std::string bad_sim = replace(text, "handle_mass_kg = 0.015", "handle_mass_kg = -1.0");
  const std::string e1 = error_of(bad_sim);
  EXPECT_NE(e1.find("vcan.toml:" + std::to_string(line_of(bad_sim, "handle_mass_kg = -1.0")) + ":"), std::string::npos)
      << e1;
  EXPECT_NE(e1.find("rig.sim.handle_mass_kg"), std::string::npos) << e1;
  // [rig.can] errors.
  const std::string bad_key = replace(text, "bitrate = 0", "bitrat = 0");
  EXPECT_EQ(error_of(bad_key).rfind(
                "vcan.toml:" + std::to_string(line_of(bad_key, "bitrat = 0")) + ": rig.can.bitrat: unknown key", 0),
            0U)
      << error_of(bad_key);
  EXPECT_NE(error_of(replace(text, "node_ids = [1, 2, 3]", "node_ids = [1, 2, 2]")).find("distinct"),
            std::string::npos);
  EXPECT_NE(error_of(replace(text, "node_ids = [1, 2, 3]", "node_ids = [1, 2, 300]")).find("rig.can.node_ids[2]"),
            std::string::npos);
  EXPECT_NE(error_of(replace(text, "rated_torque_mNm = [100.0, 100.0, 100.0]", "rated_torque_mNm = [100.0, 0.5, 1]"))
                .find("rig.can.rated_torque_mNm[1]"),
            std::string::npos);
  EXPECT_NE(error_of(replace(text, "[rig.can]", "[rig.bus]")).find("rig.can: missing"), std::string::npos);
  // Also a toml syntax error names its line.
  EXPECT_NE(error_of(replace(text, "node_ids = [1, 2, 3]", "node_ids = [1, 2, 3")).find("vcan.toml:"),
            std::string::npos);
}

TEST(RigsimConfig, NodeLists) {
  EXPECT_EQ(parse_node_list("1,2,3"), (std::vector<std::uint8_t>{1, 2, 3}));
  EXPECT_EQ(parse_node_list("7"), (std::vector<std::uint8_t>{7}));
  for (const char* bad : {"", "1,,2", "0", "128", "1,x", "1,2,1", "1 ,2"}) {
    try {
      parse_node_list(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind("--nodes: ", 0), 0U) << e.what();
    }
  }
}

}  // namespace
}  // namespace tensorhap::rigsim_app
