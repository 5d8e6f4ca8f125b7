// tensorhap-rigsim's configuration: the same rig file tensorhapd reads (config/rigs/vcan.toml), through tensorhapd's
// own parser: the device, [rig.sim] (dynamics, hand, dead-man schedule) and [rig.can], of which the simulated drives
// use the interface, the node ids, the scaling (counts per motor rev, the device's gears and directions, offsets,
// rated and max torque) and the dead-man bit. Everything the master writes at start-up (heartbeat times, option
// codes, PDO mappings) the drives take over the bus, as real ones would.
// Not real-time: parsed before start; every error throws daemon::ConfigError with one line naming file, line, key.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tensorhap/rigsim/rig_simulation.h"
#include "tensorhapd/config.h"

namespace tensorhap::rigsim_app {

struct RigsimConfig {
  daemon::RigConfig rig;  ///< kind = "can": rig.can holds the bus and the drives, rig.sim what is simulated
};

/// Throws daemon::ConfigError.
RigsimConfig parse_rigsim_config(const std::string& text, const std::filesystem::path& path);
RigsimConfig load_rigsim_config(const std::filesystem::path& path);

/// The simulation's config: one node per joint (restricted to `only_nodes` when not empty; each must be one of
/// rig.can's node ids), with the master's own scaling. Throws std::invalid_argument.
rigsim::RigSimulationConfig simulation_config(const RigsimConfig& config, const std::vector<std::uint8_t>& only_nodes);

/// "1,2,3" -> {1, 2, 3}; throws std::invalid_argument naming the bad token.
std::vector<std::uint8_t> parse_node_list(const std::string& text);

}  // namespace tensorhap::rigsim_app
