// The safety stage: the last check on everything the loop sends to the motors ("nothing leaves unchecked").
//
// Per tick the loop calls, in this order and with the same tick number:
//   check_rig()     on the rig sample          (non-finite q/qd, rig-not-ok streak)
//   filter_force()  on the device-frame force  (non-finite, workspace, passivity controller, magnitude clamp)
//   filter_torque() on the motor torques       (non-finite, per-motor clamp, slew limit)
// Any fault latches and zeroes both outputs in the same tick until an explicit reset() that succeeds only once the
// conditions Safety can see itself have cleared. Faults found elsewhere come in through raise().
//
// Construction validates the config and may throw; every other method is noexcept, allocation-free, lock-free and
// never reads a clock (tick and dt_s are inputs). A Safety belongs to one thread (the RT thread): requests from other
// threads (operator stop) reach it through the loop's command channel and raise(Fault::kExternal, ...).
#pragma once

#include <tensorhap/rt/rig.h>
#include <cstddef>
#include <cstdint>

namespace tensorhap::rt {

/// One bit per fault; a set of faults is a std::uint32_t of these bits.
enum class Fault : std::uint32_t {
  kNone = 0,
  kNonFiniteInput = 1u << 0,   ///< rig q/qd, handle x/v or dt_s is NaN/Inf (dt_s also when <= 0)
  kNonFiniteOutput = 1u << 1,  ///< force or torque handed to Safety is NaN/Inf
  kWorkspace = 1u << 2,        ///< handle outside the workspace box
  kOverrun = 1u << 3,          ///< overrun streak limit (raised by the loop)
  kRig = 1u << 4,              ///< rig not ok for rig_timeout_ticks (check_rig) or as the controller decides
  kContact = 1u << 5,          ///< contact solve failed (raised by the controller)
  kExternal = 1u << 6,         ///< operator / supervisor stop
};
inline constexpr int kFaultCount = 7;

constexpr std::uint32_t operator|(Fault a, Fault b) noexcept {
  return static_cast<std::uint32_t>(a) | static_cast<std::uint32_t>(b);
}
constexpr std::uint32_t operator|(std::uint32_t a, Fault b) noexcept { return a | static_cast<std::uint32_t>(b); }
constexpr std::uint32_t operator&(std::uint32_t a, Fault b) noexcept { return a & static_cast<std::uint32_t>(b); }
constexpr std::uint32_t& operator|=(std::uint32_t& a, Fault b) noexcept { return a = a | b; }
/// True when `bits` contains fault `f`.
constexpr bool has(std::uint32_t bits, Fault f) noexcept { return (bits & f) != 0; }

/// Static snake_case name of one fault ("non_finite_input"); "none" for kNone, "unknown" for anything else.
const char* fault_name(Fault f) noexcept;

/// Writes the names of the faults in `bits`, '|'-separated ("workspace|external", "none" when 0), into buf (always
/// NUL-terminated when n > 0, truncated to fit). Returns the length the full text needs, like snprintf. Non-RT side.
std::size_t describe(std::uint32_t bits, char* buf, std::size_t n) noexcept;

/// Time-domain passivity observer/controller settings (see Safety::filter_force).
struct PassivityConfig {
  bool enabled = true;
  double max_damping_Ns_per_m = 50.0;  ///< cap on the controller's variable damper alpha
  double min_speed_m_s = 1e-4;         ///< below this handle speed the controller adds no damping (alpha = E/|v|^2)
  /// The device's own Coulomb friction at the handle, a lower bound over its workspace (N): the observer counts the
  /// f |dx| it dissipates. A sampled spring generates 1/2 K |dx|^2 a tick (zero-order hold), which that friction
  /// takes out while |dx| < 2 f / K (Abbott & Okamura 2005); without the credit the observer calls an elastic release
  /// active as it ends and the controller's damper, fed a noisy velocity, buzzes. 0: no credit.
  double device_friction_N = 0.0;
};

struct SafetyConfig {
  double max_force_N = 8.0;                              ///< device-frame force magnitude clamp (direction kept)
  Vec3 max_motor_torque_Nm = Vec3::Constant(0.5);        ///< per-motor |tau| clamp
  Vec3 max_torque_rate_Nm_per_s = Vec3::Constant(50.0);  ///< per-motor slew limit, |dtau| <= rate * dt_s
  Vec3 workspace_min_m = Vec3::Constant(-0.15);          ///< device-frame box the handle must stay in
  Vec3 workspace_max_m = Vec3::Constant(0.15);
  PassivityConfig passivity;
  std::uint32_t rig_timeout_ticks = 10;  ///< consecutive not-ok rig samples before check_rig latches kRig

  /// Throws std::invalid_argument with a one-line message naming the field, e.g.
  /// "safety.max_force_N must be finite and > 0, got nan". Not RT-safe.
  void validate() const;
};

/// One latch event.
struct FaultRecord {
  Fault fault = Fault::kNone;
  std::uint64_t tick = 0;
  const char* reason = "";  ///< static string, never freed
};

/// Counters for telemetry (plain data: the loop copies it into its snapshot). Since construction; reset() keeps them.
struct SafetyStats {
  std::uint64_t force_clamped_ticks = 0;             ///< ticks the force magnitude clamp changed the force
  std::uint64_t torque_clamped_ticks[kJoints] = {};  ///< per motor: ticks the per-motor clamp acted
  std::uint64_t slew_limited_ticks = 0;              ///< ticks the slew limit held back at least one motor
  std::uint64_t gated_ticks = 0;                     ///< filter_torque calls that output zero (fault or not enabled)
  std::uint64_t latch_events = 0;                    ///< faults newly latched (a bit that was clear became set)
  std::uint32_t rig_bad_streak = 0;                  ///< current run of not-ok rig samples
  // Passivity (device frame, see filter_force for the sign convention).
  double passivity_energy_J = 0.0;    ///< observed energy E_obs: >= 0 means the environment has been passive
  double pc_dissipated_J = 0.0;       ///< energy the controller's damper has been scheduled to dissipate, total
  double pc_damping_Ns_per_m = 0.0;   ///< alpha this tick
  std::uint64_t pc_active_ticks = 0;  ///< ticks with alpha > 0
};

class Safety {
 public:
  /// Validates `config` (throws std::invalid_argument). Starts disarmed: outputs stay zero until the enable input
  /// has been seen released and then held (a dead-man taped down at start does not make the device live).
  explicit Safety(const SafetyConfig& config);

  const SafetyConfig& config() const noexcept { return config_; }

  /// RT-safe. Checks one rig sample: when `rig_ok`, q and qd must be finite (else latches kNonFiniteInput); counts
  /// consecutive not-ok samples and latches kRig when the streak reaches rig_timeout_ticks. Returns whether the
  /// sample may be used (ok and finite).
  bool check_rig(std::uint64_t tick, bool rig_ok, const Vec3& q, const Vec3& qd) noexcept;

  /// RT-safe. Filters the force the device is to apply to the hand, in the device frame.
  ///   inputs:  x, v (handle position, velocity) and dt_s finite, dt_s > 0   else latch kNonFiniteInput
  ///            x inside [workspace_min_m, workspace_max_m]                  else latch kWorkspace
  ///            f finite                                                      else latch kNonFiniteOutput
  ///   then the passivity controller (when enabled), then the magnitude clamp (counted, not a fault).
  /// Returns zero when a fault is latched, the stage is disarmed, or `enable` (dead-man) is not held.
  ///
  /// Passivity (Hannaford & Ryu 2002, one-port, impedance causality: velocity in, force out). Convention: f is the
  /// force the device applies to the hand, v the handle velocity, so the power flowing from the hand into the virtual
  /// environment is -f.v and the environment has been passive up to now iff E_obs >= 0.
  ///   Observer: E_obs(n) = E_obs(n-1) - f_out(n-1) . (x(n) - x(n-1)): the exact work of the zero-order-held force
  ///     that actually left this stage (PC damping and clamp included: the "corrected" observer) over the last
  ///     interval. This replaces the paper's f(n).v(n).dT sum, which does not see the energy a ZOH creates (see
  ///     rt/safety/README.md); it needs no velocity estimate and is exact for any dt_s.
  ///   Controller: predicts E = E_obs(n) - f(n).v(n).dT for the coming interval; when E < 0 and |v| >=
  ///     min_speed_m_s it adds the damper alpha = min(-E / (dT |v|^2), max_damping), f_out = f - alpha v.
  ///   Whenever the output is gated to zero, E_obs restarts at 0: energy stored before the gap is not credited.
  Vec3 filter_force(std::uint64_t tick, double dt_s, const Vec3& f_device_N, const Vec3& x_device_m,
                    const Vec3& v_device_m_s, bool enable) noexcept;

  /// RT-safe. Filters the motor torques: finite (else latch kNonFiniteOutput; dt_s as in filter_force), per-motor
  /// clamp (counted), then the slew limit relative to the previous output, |tau(n) - tau(n-1)| <= rate * dt_s
  /// (counted). Zero in the same tick when a fault is latched, the stage is disarmed or `enable` is released; that
  /// zeroing is not slew-limited and resets the slew state to zero, so output ramps up again from zero.
  Vec3 filter_torque(std::uint64_t tick, double dt_s, const Vec3& tau_motor_Nm, bool enable) noexcept;

  /// RT-safe. Latches a fault found elsewhere. `reason_static` must outlive the Safety (a string literal).
  void raise(Fault f, std::uint64_t tick, const char* reason_static) noexcept;

  /// RT-safe. Clears every latched fault, but only if the conditions Safety checks itself are clear as of the latest
  /// inputs (last check_rig sample ok and finite, last x/v/dt/force/torque finite, x inside the workspace);
  /// otherwise clears nothing. Faults raised by others (overrun, contact, external, kRig from the controller) are
  /// cleared on the caller's word. The stage stays disarmed until enable is seen released and held again.
  /// Returns whether no fault is latched afterwards.
  bool reset(std::uint64_t tick) noexcept;

  std::uint32_t faults() const noexcept { return faults_; }
  /// First fault latched since construction or the last successful reset (kNone if none).
  const FaultRecord& first_fault() const noexcept { return first_; }
  /// Most recently latched fault (a bit that was clear becoming set; a persisting condition does not overwrite it).
  const FaultRecord& last_fault() const noexcept { return last_; }
  /// True when the outputs may be non-zero this tick given `enable` (no fault, armed, enable held).
  bool live(bool enable) const noexcept { return faults_ == 0 && armed_ && enable; }
  const SafetyStats& stats() const noexcept { return stats_; }

 private:
  void latch(Fault f, std::uint64_t tick, const char* reason) noexcept;
  void update_arming(bool enable) noexcept;

  SafetyConfig config_;
  std::uint32_t faults_ = 0;
  FaultRecord first_;
  FaultRecord last_;
  bool armed_ = false;
  // Condition flags as of the latest inputs, for reset().
  bool rig_input_ok_ = true;
  bool force_inputs_ok_ = true;
  bool in_workspace_ = true;
  bool force_finite_ = true;
  bool torque_inputs_ok_ = true;
  // Passivity observer state.
  bool po_have_prev_ = false;
  Vec3 po_x_prev_ = Vec3::Zero();
  Vec3 po_f_prev_ = Vec3::Zero();
  // Slew state: the previous torque output.
  Vec3 tau_prev_ = Vec3::Zero();
  SafetyStats stats_;
};

}  // namespace tensorhap::rt
