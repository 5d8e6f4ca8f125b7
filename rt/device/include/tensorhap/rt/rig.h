// The rig interface: what the real-time loop reads from and writes to the hardware (or a simulation of it) once
// per tick. Implementations live in drivers/ (sim here, can in issue 4); rt/ knows only this header.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

namespace tensorhap::rt {

inline constexpr int kJoints = 3;  ///< every supported device has 3 actuated joints
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

/// One sample from the rig, in joint space: angles in rad (revolute joints) or m (prismatic), as the device's
/// kinematics define them (after the transmission: encoder counts and gear ratios are the rig's business).
struct RigState {
  std::int64_t t_ns = 0;     ///< time the sample was taken, on the loop's clock (CLOCK_MONOTONIC ns)
  Vec3 q = Vec3::Zero();     ///< joint positions
  Vec3 qd = Vec3::Zero();    ///< joint velocities (the rig's estimate)
  bool enable = false;       ///< the dead-man / enable input is held
  bool ok = false;           ///< a fresh, valid sample (false: no data this tick, drive fault, link lost)
  std::uint32_t status = 0;  ///< rig-specific status bits, passed through to telemetry
};

/// What the loop commands, in motor space: motor torques in N·m (the device's transmission converts joint
/// torques to motor torques), and whether the drives may produce torque at all.
struct RigCommand {
  Vec3 motor_torque = Vec3::Zero();
  bool enable = false;  ///< false: drives torque-off (zero torque, whatever motor_torque says)
};

/// A rig. start()/stop() run outside the loop and may allocate, block and throw. read() and write() run on the RT
/// thread once per tick: noexcept, no allocation, no locks, no blocking system calls; `t_ns` is the tick's time
/// (time is an input: a simulated rig advances its physics to t_ns, a real one ignores it or timestamps with it).
class Rig {
 public:
  virtual ~Rig() = default;
  virtual void start(std::int64_t t_ns) = 0;
  /// Fills `state` with the latest sample at or before t_ns. Returns state->ok.
  virtual bool read(std::int64_t t_ns, RigState* state) noexcept = 0;
  /// Sends the command. Returns false when it could not be sent this tick (busy, link down).
  virtual bool write(std::int64_t t_ns, const RigCommand& cmd) noexcept = 0;
  virtual void stop() noexcept = 0;
  virtual const char* name() const noexcept = 0;
  /// Non-RT, after stop(): one line on what the rig saw (link counters, its own faults), for the session summary.
  /// Empty when there is nothing to say. No quotes or backslashes (it goes into JSON as it is).
  virtual std::string report() const { return {}; }
};

}  // namespace tensorhap::rt
