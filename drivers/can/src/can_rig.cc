#include "tensorhap/can/can_rig.h"

#include <time.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>

namespace tensorhap::can {

namespace {
std::int64_t monotonic_us() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}
}  // namespace

void CanRigConfig::validate() const {
  master.validate();
  if (master.drives.size() != static_cast<std::size_t>(rt::kJoints))
    throw std::invalid_argument("rig.can.drives: the device has " + std::to_string(rt::kJoints) +
                                " joints: configure exactly that many drives, got " +
                                std::to_string(master.drives.size()));
  if (interface.empty() || interface.size() > 15)
    throw std::invalid_argument("rig.can.interface: must be 1..15 characters (an interface name), got \"" + interface +
                                "\"");
  if (send_busy_fault_streak < 1 || send_busy_fault_streak > 100000)
    throw std::invalid_argument("rig.can.send_busy_fault_streak: must be 1..100000");
  if (max_frames_per_read < 8 || max_frames_per_read > 4096)
    throw std::invalid_argument("rig.can.max_frames_per_read: must be 8..4096");
  if (!(velocity_filter_hz > 0) || !std::isfinite(velocity_filter_hz))
    throw std::invalid_argument("rig.can.velocity_filter_hz: must be finite and > 0");
}

CanRig::CanRig(const CanRigConfig& config, std::unique_ptr<Transport> transport)
    : config_((config.validate(), config)), transport_(std::move(transport)), master_(config_.master) {
  if (!transport_) throw std::invalid_argument("can rig: no transport");
}

void CanRig::begin_startup(std::int64_t now_us) {
  master_.begin_startup(now_us);
  started_us_ = now_us;
  next_cycle_us_ = now_us;
  t_last_us_ = -1;
  flush(now_us);
}

MasterPhase CanRig::startup_step(std::int64_t now_us) {
  drain(now_us, 4096);
  MasterPhase ph = master_.poll_startup(now_us);
  if (ph == MasterPhase::kEnabling && now_us >= next_cycle_us_) {
    const double zero[rt::kJoints] = {0, 0, 0};
    master_.cycle(now_us, zero, false);
    next_cycle_us_ = now_us + config_.master.sync_period_us;
    ph = master_.poll_startup(now_us);
  }
  flush(now_us);
  return ph;
}

void CanRig::start(std::int64_t /*t_ns*/) {
  const std::int64_t t0 = monotonic_us();
  begin_startup(t0);
  for (;;) {
    const std::int64_t now = monotonic_us();
    const MasterPhase ph = startup_step(now);
    if (ph == MasterPhase::kRunning) return;
    if (ph == MasterPhase::kFailed)
      throw std::runtime_error(std::string("can rig (") + config_.interface + "): " + master_.error());
    // Wake for frames, and at least once per SYNC period during the enable.
    const std::int64_t until = ph == MasterPhase::kEnabling ? next_cycle_us_ - now : 1000;
    transport_->wait(std::max<std::int64_t>(0, std::min<std::int64_t>(until, 1000)));
  }
}

void CanRig::drain(std::int64_t now_us, int max_frames) noexcept {
  canopen::CanFrame f;
  for (int n = 0; n < max_frames && transport_->receive(&f); ++n) master_.on_frame(f, now_us);
  master_.set_bus_condition(transport_->bus(), now_us);
}

void CanRig::flush(std::int64_t now_us) noexcept {
  const auto out = master_.outbox();
  std::size_t refused = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (transport_->send(out[i]) != TxResult::kSent) {
      refused = out.size() - i;  // keep the order: what did not go now is not sent out of turn later
      break;
    }
  }
  master_.clear_outbox();
  master_.report_send_refused(refused, config_.send_busy_fault_streak, now_us);
}

bool CanRig::read(std::int64_t t_ns, rt::RigState* state) noexcept {
  const std::int64_t now = t_ns / 1000;
  drain(now, config_.max_frames_per_read);
  master_.poll_heartbeats(now);
  state->t_ns = t_ns;
  for (int j = 0; j < rt::kJoints; ++j) {
    state->q(j) = master_.joint_angle(j);
    state->qd(j) = master_.joint_velocity(j);
  }
  if (!config_.master.velocity_pdo) {  // differentiate the positions
    if (t_last_us_ >= 0 && now > t_last_us_) {
      const double dt = 1e-6 * static_cast<double>(now - t_last_us_);
      const double a = 1 - std::exp(-2 * std::numbers::pi * config_.velocity_filter_hz * dt);
      for (int j = 0; j < rt::kJoints; ++j) qd_filt_[j] += a * ((state->q(j) - q_last_[j]) / dt - qd_filt_[j]);
    }
    for (int j = 0; j < rt::kJoints; ++j) q_last_[j] = state->q(j), state->qd(j) = qd_filt_[j];
    t_last_us_ = now;
  }
  state->enable = master_.deadman_held();
  state->ok = master_.ready();
  state->status = master_.faults();
  return state->ok;
}

bool CanRig::write(std::int64_t t_ns, const rt::RigCommand& cmd) noexcept {
  const std::int64_t now = t_ns / 1000;
  const double tau[rt::kJoints] = {cmd.motor_torque(0), cmd.motor_torque(1), cmd.motor_torque(2)};
  master_.cycle(now, tau, cmd.enable);
  flush(now);
  return !(master_.faults() & kSendBlocked) && master_.phase() == MasterPhase::kRunning;
}

std::string CanRig::report() const {
  const Master& m = master_;
  const MasterCounters& c = m.counters();
  char buf[160];
  std::string r =
      std::string("phase ") + to_string(m.phase()) + "; faults " + describe_faults(m.faults(), buf, sizeof buf);
  for (int i = 0; i < m.num_drives(); ++i) {
    const DriveStatus& d = m.drive(i);
    if (!d.faults) continue;
    r += std::string(" [node ") + std::to_string(config_.master.drives[static_cast<std::size_t>(i)].node_id) + ": " +
         describe_faults(d.faults, buf, sizeof buf) + " at " +
         std::to_string(d.first_fault_us >= 0 ? (d.first_fault_us - started_us_) / 1000 : -1) + " ms";
    if (d.last_emcy.error_code) {
      std::snprintf(buf, sizeof buf, ", last EMCY 0x%04X %s", d.last_emcy.error_code,
                    canopen::emcy_error_text(d.last_emcy.error_code));
      r += buf;
    }
    r += "]";
  }
  std::snprintf(buf, sizeof buf,
                "; frames in %llu (tpdo %llu, heartbeat %llu, emcy %llu, sdo %llu, malformed %llu, ignored %llu); "
                "cycles %llu, send refused %llu, torque saturated %llu, recoveries %llu",
                static_cast<unsigned long long>(c.frames_in), static_cast<unsigned long long>(c.tpdo),
                static_cast<unsigned long long>(c.heartbeats), static_cast<unsigned long long>(c.emcy),
                static_cast<unsigned long long>(c.sdo), static_cast<unsigned long long>(c.malformed),
                static_cast<unsigned long long>(c.ignored), static_cast<unsigned long long>(c.cycles),
                static_cast<unsigned long long>(c.send_refused), static_cast<unsigned long long>(c.saturated),
                static_cast<unsigned long long>(c.recoveries));
  return r + buf;
}

CanRig::Snapshot CanRig::snapshot() const {
  Snapshot s{master_, next_cycle_us_, started_us_, t_last_us_, {}, {}};
  for (int j = 0; j < rt::kJoints; ++j) s.q_last[j] = q_last_[j], s.qd_filt[j] = qd_filt_[j];
  return s;
}

void CanRig::restore(const Snapshot& s) {
  master_ = s.master;
  next_cycle_us_ = s.next_cycle_us;
  started_us_ = s.started_us;
  t_last_us_ = s.t_last_us;
  for (int j = 0; j < rt::kJoints; ++j) q_last_[j] = s.q_last[j], qd_filt_[j] = s.qd_filt[j];
}

void CanRig::stop() noexcept {
  try {
    for (int i = 0; i < master_.num_drives(); ++i) {
      const std::uint8_t id = config_.master.drives[static_cast<std::size_t>(i)].node_id;
      canopen::PdoCodec pdo({id, config_.master.torque_actual_mapped});
      canopen::DriveCommand c;
      c.controlword = 0x0000;  // disable voltage: torque off at once
      c.target_torque_per_mille = 0;
      transport_->send(pdo.pack_command(c));
    }
    transport_->send(canopen::make_sync_frame());
    for (int i = 0; i < master_.num_drives(); ++i) {
      canopen::CanFrame f;
      canopen::make_nmt_frame(canopen::NmtCommand::kEnterPreOperational,
                              config_.master.drives[static_cast<std::size_t>(i)].node_id, f);
      transport_->send(f);
    }
  } catch (...) {
  }
}

}  // namespace tensorhap::can
