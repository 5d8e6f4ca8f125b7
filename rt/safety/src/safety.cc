#include <tensorhap/rt/safety.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace tensorhap::rt {

namespace {

constexpr Fault kAllFaults[kFaultCount] = {
    Fault::kNonFiniteInput, Fault::kNonFiniteOutput, Fault::kWorkspace, Fault::kOverrun, Fault::kRig,
    Fault::kContact,        Fault::kExternal};

bool finite(const Vec3& v) noexcept { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }
bool valid_dt(double dt_s) noexcept { return std::isfinite(dt_s) && dt_s > 0.0; }

// Non-RT: config messages.
std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}
[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument("safety." + what); }
void require_positive(const char* field, double v) {
  if (!(std::isfinite(v) && v > 0.0)) fail(std::string(field) + " must be finite and > 0, got " + num(v));
}
void require_positive(const char* field, const Vec3& v) {
  for (int i = 0; i < kJoints; ++i) {
    if (!(std::isfinite(v[i]) && v[i] > 0.0)) {
      fail(std::string(field) + "[" + std::to_string(i) + "] must be finite and > 0, got " + num(v[i]));
    }
  }
}

}  // namespace

const char* fault_name(Fault f) noexcept {
  switch (f) {
    case Fault::kNone:
      return "none";
    case Fault::kNonFiniteInput:
      return "non_finite_input";
    case Fault::kNonFiniteOutput:
      return "non_finite_output";
    case Fault::kWorkspace:
      return "workspace";
    case Fault::kOverrun:
      return "overrun";
    case Fault::kRig:
      return "rig";
    case Fault::kContact:
      return "contact";
    case Fault::kExternal:
      return "external";
  }
  return "unknown";
}

std::size_t describe(std::uint32_t bits, char* buf, std::size_t n) noexcept {
  std::size_t len = 0;
  auto put = [&](const char* s) {
    for (; *s != '\0'; ++s, ++len) {
      if (len + 1 < n) buf[len] = *s;
    }
  };
  std::uint32_t known = 0;
  for (Fault f : kAllFaults) {
    known |= f;
    if (!has(bits, f)) continue;
    if (len > 0) put("|");
    put(fault_name(f));
  }
  if ((bits & ~known) != 0) {
    if (len > 0) put("|");
    put("unknown");
  }
  if (len == 0) put("none");
  if (n > 0) buf[len < n ? len : n - 1] = '\0';
  return len;
}

void SafetyConfig::validate() const {
  require_positive("max_force_N", max_force_N);
  require_positive("max_motor_torque_Nm", max_motor_torque_Nm);
  require_positive("max_torque_rate_Nm_per_s", max_torque_rate_Nm_per_s);
  for (int i = 0; i < kJoints; ++i) {
    const double lo = workspace_min_m[i], hi = workspace_max_m[i];
    const std::string idx = "[" + std::to_string(i) + "]";
    if (!std::isfinite(lo)) fail("workspace_min_m" + idx + " must be finite, got " + num(lo));
    if (!std::isfinite(hi)) fail("workspace_max_m" + idx + " must be finite, got " + num(hi));
    if (!(lo < hi)) {
      fail("workspace_min_m" + idx + " must be < workspace_max_m" + idx + ", got " + num(lo) + " >= " + num(hi));
    }
  }
  require_positive("passivity.max_damping_Ns_per_m", passivity.max_damping_Ns_per_m);
  require_positive("passivity.min_speed_m_s", passivity.min_speed_m_s);
  if (!(passivity.device_friction_N >= 0.0) || !std::isfinite(passivity.device_friction_N))
    fail("passivity.device_friction_N must be finite and >= 0, got " + num(passivity.device_friction_N));
  if (rig_timeout_ticks == 0) fail("rig_timeout_ticks must be > 0, got 0");
}

Safety::Safety(const SafetyConfig& config) : config_(config) { config_.validate(); }

void Safety::latch(Fault f, std::uint64_t tick, const char* reason) noexcept {
  armed_ = false;
  if (has(faults_, f)) return;  // a persisting condition keeps its first record
  const FaultRecord r{f, tick, reason != nullptr ? reason : ""};
  if (faults_ == 0) first_ = r;
  last_ = r;
  faults_ |= f;
  ++stats_.latch_events;
}

void Safety::raise(Fault f, std::uint64_t tick, const char* reason_static) noexcept {
  if (f == Fault::kNone) return;
  latch(f, tick, reason_static);
}

void Safety::update_arming(bool enable) noexcept {
  // Arm on "released with no fault", so output needs a fresh press after start, a fault or a reset.
  if (!enable && faults_ == 0) armed_ = true;
}

bool Safety::check_rig(std::uint64_t tick, bool rig_ok, const Vec3& q, const Vec3& qd) noexcept {
  if (!rig_ok) {
    if (stats_.rig_bad_streak < UINT32_MAX) ++stats_.rig_bad_streak;
    if (stats_.rig_bad_streak >= config_.rig_timeout_ticks) latch(Fault::kRig, tick, "rig not ok for timeout ticks");
    return false;  // a not-ok sample carries no data to judge: the input flag keeps its last value
  }
  stats_.rig_bad_streak = 0;
  rig_input_ok_ = finite(q) && finite(qd);
  if (!rig_input_ok_) latch(Fault::kNonFiniteInput, tick, "rig q/qd not finite");
  return rig_input_ok_;
}

Vec3 Safety::filter_force(std::uint64_t tick, double dt_s, const Vec3& f_device_N, const Vec3& x_device_m,
                          const Vec3& v_device_m_s, bool enable) noexcept {
  force_inputs_ok_ = valid_dt(dt_s) && finite(x_device_m) && finite(v_device_m_s);
  if (!force_inputs_ok_) latch(Fault::kNonFiniteInput, tick, "handle x/v or dt_s not finite");
  // NaN compares false, so a non-finite x also counts as outside.
  in_workspace_ = true;
  for (int i = 0; i < kJoints; ++i) {
    if (!(x_device_m[i] >= config_.workspace_min_m[i] && x_device_m[i] <= config_.workspace_max_m[i])) {
      in_workspace_ = false;
    }
  }
  if (force_inputs_ok_ && !in_workspace_) latch(Fault::kWorkspace, tick, "handle outside the workspace box");
  force_finite_ = finite(f_device_N);
  if (!force_finite_) latch(Fault::kNonFiniteOutput, tick, "force not finite");
  update_arming(enable);

  stats_.pc_damping_Ns_per_m = 0.0;
  if (!live(enable)) {
    po_have_prev_ = false;
    stats_.passivity_energy_J = 0.0;
    return Vec3::Zero();
  }

  const double fmax = config_.max_force_N;
  auto clamp = [&](const Vec3& f, bool* clamped) -> Vec3 {
    const double m = f.norm();
    if (m <= fmax) return f;
    *clamped = true;
    return f * (fmax / m);
  };
  bool clamped = false;
  Vec3 f = clamp(f_device_N, &clamped);

  if (config_.passivity.enabled) {
    double& e_obs = stats_.passivity_energy_J;
    // Observer: exact work of last tick's held output over the displacement since (power into the environment > 0).
    if (po_have_prev_) {
      const Vec3 dx = x_device_m - po_x_prev_;
      e_obs -= po_f_prev_.dot(dx);
      e_obs += config_.passivity.device_friction_N * dx.norm();  // what the device's own friction dissipated
    }
    const double e_next = e_obs - f.dot(v_device_m_s) * dt_s;
    const double v2 = v_device_m_s.squaredNorm();
    const double vmin = config_.passivity.min_speed_m_s;
    if (e_next < 0.0 && v2 >= vmin * vmin) {
      const double alpha = std::fmin(-e_next / (dt_s * v2), config_.passivity.max_damping_Ns_per_m);
      f = clamp(f - alpha * v_device_m_s, &clamped);
      stats_.pc_damping_Ns_per_m = alpha;
      stats_.pc_dissipated_J += alpha * v2 * dt_s;
      ++stats_.pc_active_ticks;
    }
  }
  if (clamped) ++stats_.force_clamped_ticks;
  if (!finite(f)) {  // cannot happen with finite inputs and a capped alpha; checked because nothing leaves unchecked
    latch(Fault::kNonFiniteOutput, tick, "filtered force not finite");
    po_have_prev_ = false;
    stats_.passivity_energy_J = 0.0;
    return Vec3::Zero();
  }
  po_have_prev_ = true;
  po_x_prev_ = x_device_m;
  po_f_prev_ = f;
  return f;
}

Vec3 Safety::filter_torque(std::uint64_t tick, double dt_s, const Vec3& tau_motor_Nm, bool enable) noexcept {
  const bool dt_ok = valid_dt(dt_s);
  const bool tau_ok = finite(tau_motor_Nm);
  torque_inputs_ok_ = dt_ok && tau_ok;
  if (!dt_ok) latch(Fault::kNonFiniteInput, tick, "dt_s not finite or <= 0");
  if (!tau_ok) latch(Fault::kNonFiniteOutput, tick, "motor torque not finite");
  update_arming(enable);

  if (!live(enable)) {
    tau_prev_.setZero();  // not slew-limited: off is immediate, and re-enabling ramps up from zero
    ++stats_.gated_ticks;
    return Vec3::Zero();
  }
  Vec3 tau;
  bool slewed = false;
  for (int i = 0; i < kJoints; ++i) {
    const double lim = config_.max_motor_torque_Nm[i];
    double t = tau_motor_Nm[i];
    if (t > lim || t < -lim) {
      t = t > lim ? lim : -lim;
      ++stats_.torque_clamped_ticks[i];
    }
    const double step = config_.max_torque_rate_Nm_per_s[i] * dt_s;
    const double d = t - tau_prev_[i];
    if (d > step) {
      t = tau_prev_[i] + step;
      slewed = true;
    } else if (d < -step) {
      t = tau_prev_[i] - step;
      slewed = true;
    }
    tau[i] = t;
  }
  if (slewed) ++stats_.slew_limited_ticks;
  tau_prev_ = tau;
  return tau;
}

bool Safety::reset(std::uint64_t /*tick*/) noexcept {
  if (faults_ == 0) return true;
  const bool clear = rig_input_ok_ && stats_.rig_bad_streak == 0 && force_inputs_ok_ && in_workspace_ &&
                     force_finite_ && torque_inputs_ok_;
  if (!clear) return false;
  faults_ = 0;
  first_ = FaultRecord{};
  last_ = FaultRecord{};
  armed_ = false;
  tau_prev_.setZero();
  po_have_prev_ = false;
  stats_.passivity_energy_J = 0.0;
  return true;
}

}  // namespace tensorhap::rt
