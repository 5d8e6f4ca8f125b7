// tensorhapd's configuration: the rig file (config/rigs/*.toml: real-time settings, device, mount, safety, contact
// law, rig driver, telemetry) and the tools of the scene file ([[tool]] tables of config/scenes/*.toml).
// Parsed before start: every error throws ConfigError with one line naming the file, line and key.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "tensorhap/can/can_rig.h"
#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rt/contact.h"
#include "tensorhap/rt/controller.h"
#include "tensorhap/rt/device.h"
#include "tensorhap/rt/rt_env.h"
#include "tensorhap/rt/safety.h"
#include "tensorhap/rt/telemetry.h"

namespace tensorhap::daemon {

/// "config/rigs/sim.toml:12: safety.max_force_N must be finite and > 0, got -1"
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ToolConfig {
  std::string name;  ///< for messages and telemetry ("probe")
  rt::ToolSpec spec;
  rt::ToolMount mount;
};

struct RigConfig {
  std::filesystem::path path;
  std::string name;
  rt::RtConfig realtime;      ///< [realtime]
  rt::DeviceConfig device;    ///< [device] kind = "phantom" | "gantry", [device.phantom] / [device.gantry]
  rt::SafetyConfig safety;    ///< [safety], [safety.passivity]
  rt::ContactConfig contact;  ///< [contact] law, mu, max_points, max_iterations, regularization, footprint_samples
  rt::Mat3 R_scene_device = rt::Mat3::Identity();  ///< [mount] rotation (3x3 rows) or rotation_deg about z
  rt::Vec3 t_scene_device_m = rt::Vec3::Zero();    ///< [mount] translation_m
  std::string rig_kind = "sim";                    ///< [rig] kind = "sim" | "can"
  /// [rig.sim], [[rig.sim.hand]], rig.sim.enable: the in-process rig, and what tensorhap-rigsim simulates on a bus.
  drivers::SimRigConfig sim;
  can::CanRigConfig can;          ///< [rig.can] (kind = "can"): the CANopen bus and its drives
  rt::TelemetryConfig telemetry;  ///< [telemetry] name, capacity
};

struct SceneTools {
  std::filesystem::path scene_path;
  std::vector<ToolConfig> tools;  ///< [[tool]] tables, in order; at least one
};

/// Reads a rig file. Relative paths inside it are relative to the file. Throws ConfigError.
RigConfig load_rig_config(const std::filesystem::path& path);
/// Reads the [[tool]] tables of a scene file (the rest of the scene is the builder's). Throws ConfigError.
SceneTools load_scene_tools(const std::filesystem::path& scene_path);

/// The same from text already read; `path` names the file in messages. Throw ConfigError.
RigConfig parse_rig_config(const std::string& text, const std::filesystem::path& path);
SceneTools parse_scene_tools(const std::string& text, const std::filesystem::path& scene_path);

/// The controller's frame and tool mounts from a rig and a scene's tools (validated; throws ConfigError).
rt::ControllerConfig controller_config(const RigConfig& rig, const SceneTools& tools);
/// The snapshot-only segment where tensorhapd publishes each tick's rt::ContactSample: "<telemetry.name>.contacts",
/// capacity 1 (the ring is not used), so every reader finds it from the rig file alone.
inline rt::TelemetryConfig contacts_telemetry(const rt::TelemetryConfig& tick_telemetry) {
  rt::TelemetryConfig c = tick_telemetry;
  c.name += ".contacts";
  c.capacity = 1;
  return c;
}
/// The tools' shapes in order, as rt::ContactSolver takes them.
/// Tools on the handle are coupled to it with the device's max_stiffness_N_per_m (rt::ToolSpec::coupling_N_per_m).
std::vector<rt::ToolSpec> tool_specs(const SceneTools& tools, const RigConfig& rig);

}  // namespace tensorhap::daemon
