// tensorhap-rigsim's configuration: the same rig file tensorhapd reads (config/rigs/vcan.toml). The device,
// [rig.sim] (dynamics, hand, dead-man schedule) and the rest come from tensorhapd's own parser, unchanged; the
// [rig.can] table (the bus and the drives, the keys tensorhapd's kind = "can" reads) is read here, and only the keys
// the simulated drives need are used: interface, node_ids, counts_per_motor_rev, offset_rad, rated_torque_mNm,
// max_torque_per_mille, deadman_drive, deadman_statusword_bit. Everything the master writes at start-up (heartbeat
// times, option codes, PDO mappings) the drives take over the bus, as real ones would.
// Not real-time: parsed before start; every error throws daemon::ConfigError with one line naming file, line, key.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tensorhap/rigsim/rig_simulation.h"
#include "tensorhapd/config.h"

namespace tensorhap::rigsim_app {

struct CanSection {
  std::string interface = "vcan0";
  std::array<std::uint8_t, rt::kJoints> node_ids{};  ///< joint i <-> node_ids[i]
  rt::Vec3 counts_per_motor_rev = rt::Vec3::Zero();
  rt::Vec3 offset_rad = rt::Vec3::Zero();
  rt::Vec3 rated_torque_mNm = rt::Vec3::Zero();              ///< 0x6076 power-on value
  rt::Vec3 max_torque_per_mille = rt::Vec3::Constant(1000);  ///< 0x6072 power-on value
  int deadman_drive = -1;                                    ///< joint index whose drive reports the dead-man, -1: none
  int deadman_statusword_bit = 14;
};

struct RigsimConfig {
  daemon::RigConfig rig;  ///< device, [rig.sim], realtime, ... (rig.kind and [rig.can] are not passed on)
  CanSection can;
};

/// Throws daemon::ConfigError.
RigsimConfig parse_rigsim_config(const std::string& text, const std::filesystem::path& path);
RigsimConfig load_rigsim_config(const std::filesystem::path& path);

/// The simulation's config: one node per joint (restricted to `only_nodes` when not empty; each must be one of
/// node_ids), scaling from [rig.can] with the device's gears and directions. Throws std::invalid_argument.
rigsim::RigSimulationConfig simulation_config(const RigsimConfig& config, const rt::Device& device,
                                              const std::vector<std::uint8_t>& only_nodes);

/// "1,2,3" -> {1, 2, 3}; throws std::invalid_argument naming the bad token.
std::vector<std::uint8_t> parse_node_list(const std::string& text);

}  // namespace tensorhap::rigsim_app
