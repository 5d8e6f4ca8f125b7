// The haptic controller: one tick of the real-time loop, in order
//   read rig -> forward kinematics -> tool poses -> contact + force from the bank -> safety (force) -> J^T F
//   -> motor torques -> safety (torque) -> write rig
// The model (device, contact solver, config) is const; everything that changes lives in ControllerState, built
// before start. step() is THE real-time method: noexcept, no allocation, no locks, no blocking calls, no clock
// reads except through the injected stage clock (time is an input).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>

#include "tensorhap/rt/contact.h"
#include "tensorhap/rt/device.h"
#include "tensorhap/rt/histogram.h"
#include "tensorhap/rt/rig.h"
#include "tensorhap/rt/safety.h"

namespace tensorhap::rt {

/// Where a tool is: on the device's handle (offset in the device frame) or fixed in the scene.
struct ToolMount {
  enum class Kind : std::uint8_t { kDevice, kFixed };
  Kind kind = Kind::kDevice;
  Vec3 offset_device_m = Vec3::Zero();  ///< kDevice: tool tip relative to the handle point, device frame
  Vec3 tip_scene_m = Vec3::Zero();      ///< kFixed: tool tip, scene frame
};

struct ControllerConfig {
  /// Scene frame from device frame: p_scene = R * p_device + t (rigid; R orthonormal, det +1).
  Mat3 R_scene_device = Mat3::Identity();
  Vec3 t_scene_device_m = Vec3::Zero();
  std::array<ToolMount, kMaxTools> mounts{};
  /// Validates against the number of tools; throws std::invalid_argument naming the field.
  void validate(int num_tools) const;
};

/// The stages step() times (each a histogram of compute time, ns).
enum Stage : int { kStageRead, kStageKinematics, kStageContact, kStageSafety, kStageWrite, kStageTotal, kNumStages };
const char* stage_name(int stage) noexcept;

/// What one tick did, for telemetry and traces (trivially copyable; goes through shared memory as it is).
struct TickSample {
  std::uint64_t tick = 0;
  std::int64_t t_ns = 0;
  double q[3] = {0, 0, 0};
  double x_device_m[3] = {0, 0, 0};
  double v_device_m_s[3] = {0, 0, 0};
  double f_model_N[3] = {0, 0, 0};  ///< force from the organ model, device frame (before safety)
  double f_out_N[3] = {0, 0, 0};    ///< force after safety (what the device renders on the hand)
  double tau_motor_Nm[3] = {0, 0, 0};
  double tip_scene_m[kMaxTools][3] = {};
  double indentation_m[kMaxTools] = {};
  std::int32_t points[kMaxTools] = {};
  std::uint32_t faults = 0;
  std::uint32_t contact_status = 0;
  std::uint32_t rig_status = 0;
  std::int32_t iterations = 0;
  bool enable = false;
  bool live = false;
  bool rig_ok = false;
  double passivity_energy_J = 0;
  double passivity_damping_Ns_per_m = 0;
  std::int32_t stage_ns[kNumStages] = {};
  // The loop's view of this tick, for readers that want RT statistics per tick (tensorhap-bridge). step() does not
  // know them (time is an input): the loop task (tensorhapd's HapticTask) fills them from rt::TickInfo before the
  // push; they stay 0 under tests that call step() directly.
  std::int64_t wake_jitter_ns = 0;      ///< wake - deadline of this tick
  std::uint64_t overruns = 0;           ///< overrunning ticks so far (seen as the streak of the next tick)
  std::uint64_t skipped_deadlines = 0;  ///< deadlines dropped so far (deadline index - tick index)
};

/// The contact set of one tick as plain data, so that a non-RT reader can compute the deformed surface from the
/// bank without the solver's state: every stored node that carries force, with the force on it (the sum over the
/// points that involve the node of w * force_N; scene frame, N, what the tools apply to the organ). Then
/// u_k = sum_j C(k, node_j) force_j, the same as ContactSolver::displacement. It is too big for the per-tick ring
/// (3.8 kB), so the daemon publishes it as a snapshot only, in a second telemetry segment (docs/bridge.md).
struct ContactSample {
  std::uint64_t tick = 0;
  std::int32_t num_nodes = 0;
  std::uint32_t bank_checksum = 0;  ///< CRC-32C of the bank the forces refer to (a reader with another bank refuses)
  std::uint32_t node[kMaxSlots] = {};
  double force_N[kMaxSlots][3] = {};
};

static_assert(sizeof(ContactSample) == 3824, "docs/bridge.md quotes the size copied per tick");

/// Fills `out` from the contact solver's last step (tick and bank checksum are the caller's). Uses the points' slot
/// indices to merge the forces per node, so it is O(points). RT-safe: noexcept, no allocation.
void make_contact_sample(const ContactState& s, ContactSample* out) noexcept;

/// Everything step() changes, preallocated.
struct ControllerState {
  ControllerState(const ContactModel& model, const SafetyConfig& safety);
  ContactState contact;
  Safety safety;
  RigState rig;
  RigCommand command;
  std::uint64_t tick = 0;
  std::int64_t last_t_ns = 0;
  bool started = false;
  std::array<ToolPose, kMaxTools> poses{};
  TickSample sample;
  ContactSample contacts;  ///< this tick's contact set (step() fills it with the sample, at the end of the tick)
  std::array<LatencyHistogram, kNumStages> stage_hist{};
  // Peaks over the run, for the summary.
  double peak_force_N = 0;
  int peak_points = 0;
  std::uint64_t cap_ticks = 0, not_converged_ticks = 0, ill_conditioned_ticks = 0;
  std::uint64_t outside_linear_ticks = 0;  ///< ticks with kOutsideLinear: a point moved more than an element size
};

class Controller {
 public:
  using Clock = std::int64_t (*)() noexcept;  ///< a monotonic ns clock, only for timing the stages

  /// Validates; throws std::invalid_argument. Keeps references to device, rig and solver (they must outlive it).
  Controller(const Device& device, Rig& rig, const ContactSolver& solver, const ControllerConfig& config,
             Clock stage_clock);

  /// THE real-time method: one tick at time t_ns (CLOCK_MONOTONIC ns, strictly increasing). `overrun_fault` is the
  /// loop's verdict on its overrun streak (latched as Fault::kOverrun). noexcept, allocation-free, lock-free.
  void step(std::int64_t t_ns, bool overrun_fault, ControllerState* s) const noexcept;

  const Device& device() const noexcept { return device_; }
  const ContactSolver& solver() const noexcept { return solver_; }
  const ControllerConfig& config() const noexcept { return config_; }
  /// Tool tip in the scene frame for a handle position (device frame). RT-safe.
  Vec3 tool_tip(int tool, const Vec3& x_device_m) const noexcept;

 private:
  const Device& device_;
  Rig& rig_;
  const ContactSolver& solver_;
  ControllerConfig config_;
  Clock clock_;
};

}  // namespace tensorhap::rt
