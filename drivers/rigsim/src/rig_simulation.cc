#include "tensorhap/rigsim/rig_simulation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::rigsim {
namespace {

constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

std::int32_t saturate_i32(double v) noexcept {
  if (!(v == v)) return 0;
  if (v >= 2147483647.0) return 2147483647;
  if (v <= -2147483648.0) return -2147483647 - 1;
  return static_cast<std::int32_t>(std::lround(v));
}

bool is_tpdo_of(std::uint32_t id, std::uint8_t node) noexcept {
  const canopen::cob::Decoded d = canopen::cob::classify(id);
  using F = canopen::cob::Function;
  return d.node == node &&
         (d.function == F::kTpdo1 || d.function == F::kTpdo2 || d.function == F::kTpdo3 || d.function == F::kTpdo4);
}

bool is_rpdo_of(std::uint32_t id, std::uint8_t node) noexcept {
  const canopen::cob::Decoded d = canopen::cob::classify(id);
  using F = canopen::cob::Function;
  return d.node == node &&
         (d.function == F::kRpdo1 || d.function == F::kRpdo2 || d.function == F::kRpdo3 || d.function == F::kRpdo4);
}

// xorshift32: seeded, reproducible garbage.
std::uint32_t next_random(std::uint32_t& s) noexcept {
  if (s == 0) s = 0x9E3779B9U;
  s ^= s << 13;
  s ^= s >> 17;
  s ^= s << 5;
  return s;
}

}  // namespace

RigSimulationConfig default_rig_simulation_config(const rt::Device& device) {
  RigSimulationConfig c;
  for (int i = 0; i < rt::kJoints; ++i) {
    DriveNodeConfig n;
    n.node_id = static_cast<std::uint8_t>(i + 1);
    n.rated_torque_mNm = 100;
    n.max_torque_per_mille = 1600;  // 0.16 N m, the Phantom's motors
    c.nodes.push_back(n);
    canopen::JointScalingConfig& j = c.joints[i];
    j.counts_per_motor_rev = 4000.0;
    j.gear_ratio = device.transmission().gear_ratio[i];
    j.direction = device.transmission().direction[i] < 0 ? -1 : 1;
    j.offset_rad = 0.0;
    j.rated_torque_Nm = 0.1;
    j.max_torque_per_mille = 1600;
  }
  return c;
}

RigSimulation::RigSimulation(const rt::Device& device, drivers::SimRigConfig sim, RigSimulationConfig config)
    : device_(device),
      config_(std::move(config)),
      sim_(device, std::move(sim)),
      outbox_(config_.outbox_capacity == 0 ? 1 : config_.outbox_capacity) {
  if (config_.nodes.empty() || config_.nodes.size() > static_cast<std::size_t>(rt::kJoints))
    throw std::invalid_argument("RigSimulationConfig.nodes must have 1.." + std::to_string(rt::kJoints) +
                                " nodes, got " + std::to_string(config_.nodes.size()));
  if (config_.outbox_capacity == 0) throw std::invalid_argument("RigSimulationConfig.outbox_capacity must be >= 1");
  if (config_.delay_capacity == 0) throw std::invalid_argument("RigSimulationConfig.delay_capacity must be >= 1");
  for (int j = 0; j < rt::kJoints; ++j) {
    try {
      scaling_.emplace_back(config_.joints[j]);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("RigSimulationConfig.joints[" + std::to_string(j) + "]: " + e.what());
    }
  }
  for (std::size_t i = 0; i < config_.nodes.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k)
      if (config_.nodes[k].node_id == config_.nodes[i].node_id)
        throw std::invalid_argument("RigSimulationConfig.nodes: node id " + std::to_string(config_.nodes[i].node_id) +
                                    " is used twice");
    nodes_.push_back(std::make_unique<DriveNode>(config_.nodes[i]));
  }
  sinks_.resize(nodes_.size());
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    sinks_[i].sim = this;
    sinks_[i].node = nodes_[i]->node_id();
  }
  for (const FaultEvent& e : config_.faults)
    if (e.node != 0 && find_node(e.node) == nullptr)
      throw std::invalid_argument("fault '" + describe(e) + "': node " + std::to_string(e.node) +
                                  " is not one of the simulated nodes");
  std::stable_sort(config_.faults.begin(), config_.faults.end(),
                   [](const FaultEvent& a, const FaultEvent& b) { return a.t_s < b.t_s; });
  delayed_.resize(config_.delay_capacity);
}

DriveNode* RigSimulation::find_node(std::uint8_t id) noexcept {
  for (auto& n : nodes_)
    if (n->node_id() == id) return n.get();
  return nullptr;
}

void RigSimulation::start(std::int64_t t_ns) {
  sim_.start(t_ns);
  start_ns_ = now_ns_ = t_ns;
  started_ = true;
  die_ = false;
  next_fault_ = 0;
  outbox_.clear();
  delayed_head_ = delayed_count_ = 0;
  for (NodeSink& s : sinks_) {
    RigSimulation* owner = s.sim;
    const std::uint8_t id = s.node;
    s = NodeSink{};
    s.sim = owner;
    s.node = id;
  }
  command_ = rt::RigCommand{};
  command_.enable = true;
  advance(t_ns);
  for (std::size_t i = 0; i < nodes_.size(); ++i) nodes_[i]->power_on(t_ns, sinks_[i]);
  write_torques(t_ns);
  poll(t_ns);  // faults at t = 0
}

std::int64_t RigSimulation::window_end(std::int64_t t_ns, double duration_s) noexcept {
  if (!std::isfinite(duration_s) || duration_s * 1e9 > 9e18) return kNever;
  return t_ns + static_cast<std::int64_t>(std::llround(duration_s * 1e9));
}

std::int64_t RigSimulation::fault_time_ns(const FaultEvent& e) const noexcept { return window_end(start_ns_, e.t_s); }

void RigSimulation::advance(std::int64_t t_ns) noexcept {
  sim_.read(t_ns, &state_);
  const rt::Vec3& q = sim_.q();
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    const canopen::JointScaling& s = scaling_[i];
    const canopen::JointScalingConfig& c = s.config();
    const double counts_per_rad = c.counts_per_motor_rev * c.gear_ratio / (2.0 * std::numbers::pi);
    const double qd = std::isfinite(state_.qd[static_cast<int>(i)]) ? state_.qd[static_cast<int>(i)] : 0.0;
    nodes_[i]->set_feedback(s.counts(q[static_cast<int>(i)]), saturate_i32(c.direction * qd * counts_per_rad));
    nodes_[i]->set_digital_inputs(state_.enable ? kDigitalInputEnable : 0U);
  }
}

void RigSimulation::write_torques(std::int64_t t_ns) noexcept {
  rt::Vec3 tau_joint = rt::Vec3::Zero();
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    const canopen::JointScalingConfig& c = scaling_[i].config();
    tau_joint[static_cast<int>(i)] = c.direction * c.gear_ratio * nodes_[i]->motor_torque_Nm();
  }
  command_.motor_torque = device_.motor_torque(tau_joint);
  command_.enable = true;
  sim_.write(t_ns, command_);
}

void RigSimulation::on_frame(const canopen::CanFrame& frame, std::int64_t t_ns) noexcept {
  if (!started_ || die_) return;
  now_ns_ = t_ns;
  advance(t_ns);
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    NodeSink& s = sinks_[i];
    if (t_ns < s.drop_rx_until_ns && is_rpdo_of(frame.id, s.node)) {
      ++rpdos_dropped_;
      continue;
    }
    nodes_[i]->on_frame(frame, t_ns, s);
  }
  write_torques(t_ns);
}

void RigSimulation::poll(std::int64_t t_ns) noexcept {
  if (!started_ || die_) return;
  now_ns_ = t_ns;
  advance(t_ns);
  while (next_fault_ < config_.faults.size() && fault_time_ns(config_.faults[next_fault_]) <= t_ns) {
    apply_fault(config_.faults[next_fault_], t_ns);
    ++next_fault_;
    if (die_) return;
  }
  expire_windows(t_ns);
  for (std::size_t i = 0; i < nodes_.size(); ++i) nodes_[i]->poll(t_ns, sinks_[i]);
  release_delayed(t_ns);
  write_torques(t_ns);
}

void RigSimulation::expire_windows(std::int64_t t_ns) noexcept {
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    NodeSink& s = sinks_[i];
    if (s.heartbeat_stopped && t_ns >= s.heartbeat_stop_until_ns) {
      s.heartbeat_stopped = false;
      nodes_[i]->suppress_heartbeat(false);
    }
    if (s.fault_cause && t_ns >= s.fault_cause_until_ns) {
      s.fault_cause = false;
      nodes_[i]->clear_fault();
    }
  }
}

void RigSimulation::apply_fault(const FaultEvent& e, std::int64_t t_ns) noexcept {
  std::size_t idx = nodes_.size();
  for (std::size_t i = 0; i < nodes_.size(); ++i)
    if (nodes_[i]->node_id() == e.node) idx = i;
  const bool has_node = idx < nodes_.size();
  OutFrame err;
  err.error_frame = true;
  err.frame = canopen::make_frame(0, can_error::kDlc);
  switch (e.kind) {
    case FaultKind::kHeartbeatStop:
      if (!has_node) return;
      nodes_[idx]->suppress_heartbeat(true);
      sinks_[idx].heartbeat_stopped = true;
      sinks_[idx].heartbeat_stop_until_ns = window_end(t_ns, e.duration_s);
      return;
    case FaultKind::kPdoDrop:
      if (!has_node) return;
      if (e.direction != PdoDirection::kRx) sinks_[idx].drop_tx_until_ns = window_end(t_ns, e.duration_s);
      if (e.direction != PdoDirection::kTx) sinks_[idx].drop_rx_until_ns = window_end(t_ns, e.duration_s);
      return;
    case FaultKind::kPdoDelay:
      if (!has_node) return;
      sinks_[idx].delay_until_ns = window_end(t_ns, e.duration_s);
      sinks_[idx].delay_ns = window_end(0, e.delay_s);
      return;
    case FaultKind::kEmcy:
      if (has_node) nodes_[idx]->send_emcy(e.code, e.error_register, sinks_[idx]);
      return;
    case FaultKind::kDriveFault:
      if (!has_node) return;
      sinks_[idx].fault_cause = e.duration_s > 0;
      sinks_[idx].fault_cause_until_ns = window_end(t_ns, e.duration_s);
      nodes_[idx]->force_fault(e.code, e.duration_s > 0, t_ns, sinks_[idx]);
      return;
    case FaultKind::kGarbage:
      garbage(e);
      return;
    case FaultKind::kBusOff:
      err.frame.id = can_error::kBusOffClass;
      outbox_.push(err);
      return;
    case FaultKind::kErrorPassive:
      err.frame.id = can_error::kControllerClass;
      err.frame.data[1] = can_error::kCrtlRxPassive | can_error::kCrtlTxPassive;
      err.frame.data[6] = 128;  // tx error counter
      err.frame.data[7] = 128;  // rx error counter
      outbox_.push(err);
      return;
    case FaultKind::kErrorActive:
      err.frame.id = can_error::kControllerClass;
      err.frame.data[1] = can_error::kCrtlActive;
      outbox_.push(err);
      return;
    case FaultKind::kReboot:
      if (has_node) nodes_[idx]->power_on(t_ns, sinks_[idx]);
      return;
    case FaultKind::kDie:
      die_ = true;
      return;
  }
}

void RigSimulation::garbage(const FaultEvent& e) noexcept {
  std::uint32_t s = e.seed;
  for (std::uint32_t k = 0; k < e.count; ++k) {
    canopen::CanFrame f{};
    const std::uint32_t r = next_random(s);
    if (e.node != 0) {
      // The node's own ids with what a master must reject: wrong lengths, a bad heartbeat state byte.
      switch (r % 5) {
        case 0:
          f = canopen::make_frame(canopen::cob::tpdo(1, e.node), static_cast<std::uint8_t>(r % 2 == 0 ? 5 : 7));
          break;
        case 1:
          f = canopen::make_frame(canopen::cob::tpdo(2, e.node), 3);
          break;
        case 2:
          f = canopen::make_frame(canopen::cob::heartbeat(e.node), 1);
          f.data[0] = 0x42;  // not an NMT state
          break;
        case 3:
          f = canopen::make_frame(canopen::cob::emcy(e.node), 3);
          break;
        default:
          f = canopen::make_frame(canopen::cob::sdo_tx(e.node), 5);
          break;
      }
      for (std::uint8_t i = 0; i < f.len; ++i)
        if (f.id != canopen::cob::heartbeat(e.node)) f.data[i] = static_cast<std::uint8_t>(next_random(s));
    } else {
      std::uint32_t id = 1 + r % 0x7FFU;
      if (id == canopen::cob::kSyncId) id = 0x7FF;  // never NMT (0) or SYNC
      f = canopen::make_frame(id, static_cast<std::uint8_t>(next_random(s) % 9));
      for (std::uint8_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(next_random(s));
    }
    outbox_.push(f);
  }
}

bool RigSimulation::NodeSink::push(const OutFrame& frame) noexcept {
  RigSimulation& r = *sim;
  if (!frame.error_frame && is_tpdo_of(frame.frame.id, node)) {
    if (r.now_ns_ < drop_tx_until_ns) {
      ++r.tpdos_dropped_;
      return true;
    }
    if (r.now_ns_ < delay_until_ns) {
      if (r.delayed_count_ == r.delayed_.size()) return false;
      r.delayed_[(r.delayed_head_ + r.delayed_count_) % r.delayed_.size()] = Delayed{r.now_ns_ + delay_ns, frame};
      ++r.delayed_count_;
      ++r.tpdos_delayed_;
      return true;
    }
  }
  return r.outbox_.push(frame);
}

void RigSimulation::release_delayed(std::int64_t t_ns) noexcept {
  while (delayed_count_ > 0 && delayed_[delayed_head_].release_ns <= t_ns) {
    outbox_.push(delayed_[delayed_head_].frame);
    delayed_head_ = (delayed_head_ + 1) % delayed_.size();
    --delayed_count_;
  }
}

std::int64_t RigSimulation::next_event_ns() const noexcept {
  if (!started_ || die_) return kNever;
  std::int64_t next = kNever;
  for (const auto& n : nodes_) next = std::min(next, n->next_event_ns());
  if (next_fault_ < config_.faults.size()) next = std::min(next, fault_time_ns(config_.faults[next_fault_]));
  if (delayed_count_ > 0) next = std::min(next, delayed_[delayed_head_].release_ns);
  for (const NodeSink& s : sinks_) {
    if (s.heartbeat_stopped) next = std::min(next, s.heartbeat_stop_until_ns);
    if (s.fault_cause) next = std::min(next, s.fault_cause_until_ns);
  }
  return next;
}

}  // namespace tensorhap::rigsim
