#include "tensorhap/rigsim/drive_node.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "tensorhap/canopen/emcy.h"
#include "tensorhap/canopen/object_dictionary.h"
#include "tensorhap/canopen/pdo.h"
#include "tensorhap/canopen/sdo_client.h"

namespace tensorhap::rigsim {
namespace {

static_assert(std::endian::native == std::endian::little, "object values are copied as little-endian bytes");

using canopen::CanFrame;
using canopen::NmtState;
namespace od = canopen::od;
namespace abort_code = canopen::sdo_abort;

constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();
constexpr std::int64_t kMsNs = 1'000'000;

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("DriveNodeConfig." + what);
}

const DriveNodeConfig& validated(const DriveNodeConfig& c) {
  require(canopen::cob::valid_node_id(c.node_id), "node_id must be 1..127, got " + std::to_string(c.node_id));
  require(c.sdo_timeout_ns > 0, "sdo_timeout_ns must be > 0, got " + std::to_string(c.sdo_timeout_ns));
  return c;
}

// The little-endian integer in the first n bytes (at most 8 are read: a longer value, a string, has no integer
// meaning, and shifting by 64 or more bits would be undefined).
std::int64_t as_int(const std::uint8_t* p, std::size_t n, bool is_signed) noexcept {
  n = std::min<std::size_t>(n, 8);
  std::uint64_t u = 0;
  for (std::size_t i = 0; i < n; ++i) u |= static_cast<std::uint64_t>(p[i]) << (8 * i);
  if (is_signed && n < 8 && (u >> (8 * n - 1)) != 0) u |= ~std::uint64_t{0} << (8 * n);
  return static_cast<std::int64_t>(u);
}

std::uint32_t range(std::int64_t v, std::int64_t lo, std::int64_t hi) noexcept {
  if (v < lo) return abort_code::kValueTooLow;
  if (v > hi) return abort_code::kValueTooHigh;
  return 0;
}

}  // namespace

DriveNode::DriveNode(const DriveNodeConfig& c)
    : config_(validated(c)), sdo_(SdoServerConfig{c.node_id, c.sdo_timeout_ns}) {
  require(!c.device_name.empty() && c.device_name.size() <= 32,
          "device_name must have 1..32 characters, got " + std::to_string(c.device_name.size()));
  require(c.rated_torque_mNm > 0, "rated_torque_mNm must be > 0, got 0");
  require(c.max_torque_per_mille >= 1 && c.max_torque_per_mille <= 32767,
          "max_torque_per_mille must be 1..32767, got " + std::to_string(c.max_torque_per_mille));
  require(c.abort_connection_option >= 0 && c.abort_connection_option <= 3,
          "abort_connection_option must be 0..3, got " + std::to_string(c.abort_connection_option));
  require(c.quick_stop_option >= 0 && c.quick_stop_option <= 8,
          "quick_stop_option must be 0..8, got " + std::to_string(c.quick_stop_option));
  require(c.fault_reaction_option >= 0 && c.fault_reaction_option <= 4,
          "fault_reaction_option must be 0..4, got " + std::to_string(c.fault_reaction_option));
  require(c.deadman_statusword_bit == -1 || c.deadman_statusword_bit == 8 || c.deadman_statusword_bit == 14 ||
              c.deadman_statusword_bit == 15,
          "deadman_statusword_bit must be -1, 8, 14 or 15, got " + std::to_string(c.deadman_statusword_bit));
  require(c.standstill_counts_s >= 0, "standstill_counts_s must be >= 0, got " + std::to_string(c.standstill_counts_s));
  build_dictionary();
  reset_application();
}

void DriveNode::build_dictionary() {
  auto add = [this](std::uint16_t index, std::uint8_t sub, std::uint8_t size, Access access, Pdo pdo, void* data,
                    std::uint8_t* length = nullptr) {
    if (entry_count_ == entries_.size()) throw std::logic_error("DriveNode: object dictionary table is full");
    entries_[entry_count_++] = Entry{index, sub, size, access, pdo, data, length};
  };
  const Access ro = Access::kRo, rw = Access::kRw;
  const Pdo no = Pdo::kNo, rx = Pdo::kRx, tx = Pdo::kTx;
  add(0x1000, 0, 4, ro, no, &device_type_);
  add(od::kErrorRegister, 0, 1, ro, tx, &error_register_value_);
  add(0x1008, 0, sizeof name_, ro, no, name_, &name_len_);
  add(0x1014, 0, 4, ro, no, &emcy_cob_id_);
  add(od::kConsumerHeartbeatTime, 0, 1, ro, no, &consumer_count_);
  for (int i = 0; i < kConsumers; ++i)
    add(od::kConsumerHeartbeatTime, static_cast<std::uint8_t>(i + 1), 4, rw, no, &consumer_entry_[i]);
  add(od::kProducerHeartbeatTime, 0, 2, rw, no, &heartbeat_ms_);
  add(0x1018, 0, 1, ro, no, &identity_count_);
  for (int i = 0; i < 4; ++i) add(0x1018, static_cast<std::uint8_t>(i + 1), 4, ro, no, &identity_[i]);
  for (int n = 1; n <= kPdos; ++n) {
    PdoComm& r = rpdo_comm_[n - 1];
    add(od::rpdo_communication(n), 0, 1, ro, no, &rpdo_comm_count_);
    add(od::rpdo_communication(n), od::kPdoSubCobId, 4, rw, no, &r.cob_id);
    add(od::rpdo_communication(n), od::kPdoSubTransmissionType, 1, rw, no, &r.type);
    PdoMapping& rm = rpdo_map_[n - 1];
    add(od::rpdo_mapping(n), od::kPdoSubMappingCount, 1, rw, no, &rm.count);
    for (int i = 0; i < kMaxMapped; ++i)
      add(od::rpdo_mapping(n), static_cast<std::uint8_t>(i + 1), 4, rw, no, &rm.entry[i]);
    PdoComm& t = tpdo_comm_[n - 1];
    add(od::tpdo_communication(n), 0, 1, ro, no, &tpdo_comm_count_);
    add(od::tpdo_communication(n), od::kPdoSubCobId, 4, rw, no, &t.cob_id);
    add(od::tpdo_communication(n), od::kPdoSubTransmissionType, 1, rw, no, &t.type);
    add(od::tpdo_communication(n), od::kPdoSubInhibitTime, 2, rw, no, &t.inhibit_100us);
    add(od::tpdo_communication(n), od::kPdoSubEventTimer, 2, rw, no, &t.event_timer_ms);
    PdoMapping& tm = tpdo_map_[n - 1];
    add(od::tpdo_mapping(n), od::kPdoSubMappingCount, 1, rw, no, &tm.count);
    for (int i = 0; i < kMaxMapped; ++i)
      add(od::tpdo_mapping(n), static_cast<std::uint8_t>(i + 1), 4, rw, no, &tm.entry[i]);
  }
  add(0x2000, 0, sizeof note_, rw, no, note_, &note_len_);
  add(0x603F, 0, 2, ro, tx, &error_code_);
  add(od::kAbortConnectionOptionCode, 0, 2, rw, no, &abort_connection_option_);
  add(od::kQuickStopOptionCode, 0, 2, rw, no, &quick_stop_option_);
  add(od::kFaultReactionOptionCode, 0, 2, rw, no, &fault_reaction_option_);
  add(od::kControlword, 0, 2, rw, rx, &controlword_);
  add(od::kStatusword, 0, 2, ro, tx, &statusword_value_);
  add(od::kModesOfOperation, 0, 1, rw, rx, &mode_);
  add(od::kModesOfOperationDisplay, 0, 1, ro, tx, &mode_display_);
  add(od::kPositionActualValue, 0, 4, ro, tx, &position_);
  add(od::kVelocityActualValue, 0, 4, ro, tx, &velocity_);
  add(od::kTargetTorque, 0, 2, rw, rx, &target_torque_);
  add(od::kMaxTorque, 0, 2, rw, no, &max_torque_);
  add(od::kMotorRatedTorque, 0, 4, rw, no, &rated_torque_mNm_);
  add(od::kTorqueActualValue, 0, 2, ro, tx, &torque_actual_);
  add(od::kInterpolationTimePeriod, 0, 1, ro, no, &interpolation_count_);
  add(od::kInterpolationTimePeriod, od::kInterpolationSubValue, 1, rw, no, &interpolation_value_);
  add(od::kInterpolationTimePeriod, od::kInterpolationSubIndex, 1, rw, no, &interpolation_index_);
  add(0x60FD, 0, 4, ro, tx, &digital_inputs_);
  add(0x6502, 0, 4, ro, no, &supported_modes_);
}

// ---------------------------------------------------------------- power-on values

void DriveNode::reset_communication() noexcept {
  const std::uint8_t node = config_.node_id;
  device_type_ = 0x00020192U;  // CiA 402 (0x192), servo drive (additional information 2)
  emcy_cob_id_ = canopen::cob::emcy(node);
  consumer_entry_.fill(0);
  for (auto& c : consumers_) c.reset();
  heartbeat_ms_ = config_.heartbeat_producer_ms;
  identity_ = {config_.vendor_id, config_.product_code, config_.revision,
               config_.serial != 0 ? config_.serial : config_.node_id};
  for (int n = 1; n <= kPdos; ++n) {
    PdoComm& r = rpdo_comm_[n - 1];
    r = PdoComm{};
    r.cob_id = canopen::cob::rpdo(n, node) | (n == 1 ? 0U : od::kPdoCobIdInvalid);
    PdoComm& t = tpdo_comm_[n - 1];
    t = PdoComm{};
    t.cob_id = canopen::cob::tpdo(n, node) | (n <= 2 ? 0U : od::kPdoCobIdInvalid);
    rpdo_map_[n - 1] = PdoMapping{};
    tpdo_map_[n - 1] = PdoMapping{};
  }
  // Default mappings: the layouts of canopen/pdo.h (TPDO2 without the torque actual value).
  auto set_map = [this](PdoMapping& m, const std::uint32_t* entries, std::uint8_t count, Pdo dir) {
    for (std::uint8_t i = 0; i < count; ++i) m.entry[i] = entries[i];
    resolve_mapping(m, count, dir);
  };
  set_map(rpdo_map_[0], canopen::pdo_map::kRpdo1, 2, Pdo::kRx);
  set_map(tpdo_map_[0], canopen::pdo_map::kTpdo1, 2, Pdo::kTx);
  set_map(tpdo_map_[1], canopen::pdo_map::kTpdo2, 1, Pdo::kTx);
  for (auto& l : rpdo_latch_) l.fill(0);
  rpdo_pending_.fill(false);
  tpdo_sync_count_.fill(0);
  tpdo_event_due_ns_.fill(kNever);
  heartbeat_error_ = false;
  sdo_.reset();
}

void DriveNode::reset_application() noexcept {
  reset_communication();
  name_len_ = static_cast<std::uint8_t>(config_.device_name.size());
  std::memcpy(name_, config_.device_name.data(), name_len_);
  note_len_ = 0;
  abort_connection_option_ = config_.abort_connection_option;
  quick_stop_option_ = config_.quick_stop_option;
  fault_reaction_option_ = config_.fault_reaction_option;
  error_code_ = 0;
  controlword_ = 0;
  mode_ = 0;
  mode_display_ = 0;
  target_torque_ = 0;
  torque_actual_ = 0;
  max_torque_ = config_.max_torque_per_mille;
  rated_torque_mNm_ = config_.rated_torque_mNm;
  interpolation_value_ = 1;
  interpolation_index_ = -3;
  device_error_ = false;
  fsm_.reset();
}

void DriveNode::boot_up(std::int64_t t_ns, FrameSink& out) noexcept {
  CanFrame f{};
  canopen::make_heartbeat_frame(config_.node_id, NmtState::kBootUp, f);
  out.push(f);
  ++stats_.boot_ups;
  nmt_ = NmtState::kPreOperational;
  next_heartbeat_ns_ = heartbeat_ms_ != 0 ? t_ns + heartbeat_ms_ * kMsNs : kNever;
}

void DriveNode::power_on(std::int64_t t_ns, FrameSink& out) noexcept {
  now_ns_ = t_ns;
  powered_ = true;
  reset_application();
  after_transition(fsm_.process(t_ns, true, quick_stop_option_, fault_reaction_option_), out);  // transition 1
  boot_up(t_ns, out);
}

// ---------------------------------------------------------------- object dictionary

const DriveNode::Entry* DriveNode::find(std::uint16_t index, std::uint8_t sub, std::uint32_t& code) const noexcept {
  bool index_seen = false;
  for (std::size_t i = 0; i < entry_count_; ++i) {
    const Entry& e = entries_[i];
    if (e.index != index) continue;
    index_seen = true;
    if (e.sub == sub) return &e;
  }
  code = index_seen ? abort_code::kNoSubIndex : abort_code::kNoObject;
  return nullptr;
}

std::uint32_t DriveNode::sdo_read(std::uint16_t index, std::uint8_t sub, std::uint8_t* out, std::size_t capacity,
                                  std::size_t& n) noexcept {
  std::uint32_t code = 0;
  const Entry* e = find(index, sub, code);
  if (e == nullptr) return code;
  update_inputs();
  const std::size_t len = e->length != nullptr ? *e->length : e->size;
  if (len > capacity) return abort_code::kOutOfMemory;
  std::memcpy(out, e->data, len);
  n = len;
  return 0;
}

std::uint32_t DriveNode::sdo_check_download(std::uint16_t index, std::uint8_t sub, std::size_t n) noexcept {
  std::uint32_t code = 0;
  const Entry* e = find(index, sub, code);
  if (e == nullptr) return code;
  if (e->access == Access::kRo) return abort_code::kReadOnly;
  if (n == 0) return 0;
  if (n > e->size) return abort_code::kLengthTooHigh;
  if (e->length == nullptr && n < e->size) return abort_code::kLengthTooLow;
  return 0;
}

std::uint32_t DriveNode::sdo_write(std::uint16_t index, std::uint8_t sub, const std::uint8_t* data,
                                   std::size_t n) noexcept {
  std::uint32_t code = 0;
  const Entry* e = find(index, sub, code);
  if (e == nullptr) return code;
  if (e->access == Access::kRo) return abort_code::kReadOnly;
  if (n > e->size) return abort_code::kLengthTooHigh;
  if (e->length == nullptr && n < e->size) return abort_code::kLengthTooLow;
  return validate_and_apply(*e, data, n);
}

std::uint32_t DriveNode::resolve_mapping(PdoMapping& m, std::uint8_t count, Pdo direction) const noexcept {
  if (count > kMaxMapped) return abort_code::kValueTooHigh;
  std::uint32_t bits = 0;
  std::array<const Entry*, kMaxMapped> resolved{};
  for (std::uint8_t i = 0; i < count; ++i) {
    const std::uint32_t v = m.entry[i];
    std::uint32_t code = 0;
    const Entry* e = find(static_cast<std::uint16_t>(v >> 16), static_cast<std::uint8_t>((v >> 8) & 0xFFU), code);
    if (e == nullptr || e->pdo != direction || (v & 0xFFU) != 8U * e->size) return abort_code::kNotMappable;
    bits += v & 0xFFU;
    resolved[i] = e;
  }
  if (bits > 64) return abort_code::kPdoLength;
  m.count = count;
  m.resolved = resolved;
  m.bytes = static_cast<std::uint8_t>(bits / 8);
  return 0;
}

std::uint32_t DriveNode::validate_and_apply(const Entry& e, const std::uint8_t* data, std::size_t n) noexcept {
  const std::uint16_t index = e.index;
  const std::int64_t v = as_int(data, n, false);
  const std::int64_t sv = as_int(data, n, true);
  // PDO communication parameters.
  const bool rpdo_comm = index >= od::kRpdoCommunication1 && index < od::kRpdoCommunication1 + kPdos;
  const bool tpdo_comm = index >= od::kTpdoCommunication1 && index < od::kTpdoCommunication1 + kPdos;
  if (rpdo_comm || tpdo_comm) {
    const int k = index - (rpdo_comm ? od::kRpdoCommunication1 : od::kTpdoCommunication1);
    PdoComm& c = rpdo_comm ? rpdo_comm_[k] : tpdo_comm_[k];
    if (e.sub == od::kPdoSubCobId) {
      const auto u = static_cast<std::uint32_t>(v);
      const bool now_valid = (c.cob_id & od::kPdoCobIdInvalid) == 0;
      const bool new_valid = (u & od::kPdoCobIdInvalid) == 0;
      const std::uint32_t id = u & 0x1FFFFFFFU;
      if ((u & 0x20000000U) != 0 || id > 0x7FFU || (new_valid && id == 0)) return abort_code::kInvalidValue;
      if (now_valid && new_valid && id != (c.cob_id & 0x7FFU)) return abort_code::kInvalidValue;
      c.cob_id = u;
      if (tpdo_comm && new_valid && !now_valid) {
        tpdo_sync_count_[k] = 0;
        tpdo_event_due_ns_[k] = c.event_timer_ms != 0 ? now_ns_ + c.event_timer_ms * kMsNs : kNever;
      }
      return 0;
    }
    if (e.sub == od::kPdoSubTransmissionType) {
      if (!(v <= 240 || v == 254 || v == 255)) return abort_code::kInvalidValue;
      c.type = static_cast<std::uint8_t>(v);
      if (tpdo_comm) tpdo_sync_count_[k] = 0;
      return 0;
    }
    if (e.sub == od::kPdoSubInhibitTime) {
      c.inhibit_100us = static_cast<std::uint16_t>(v);
      return 0;
    }
    c.event_timer_ms = static_cast<std::uint16_t>(v);
    if (tpdo_comm) tpdo_event_due_ns_[k] = c.event_timer_ms != 0 ? now_ns_ + c.event_timer_ms * kMsNs : kNever;
    return 0;
  }
  // PDO mapping parameters: change only while the PDO is invalid (COB-ID bit 31), entries only while sub 0 is 0.
  const bool rpdo_map = index >= od::kRpdoMapping1 && index < od::kRpdoMapping1 + kPdos;
  const bool tpdo_map = index >= od::kTpdoMapping1 && index < od::kTpdoMapping1 + kPdos;
  if (rpdo_map || tpdo_map) {
    const int k = index - (rpdo_map ? od::kRpdoMapping1 : od::kTpdoMapping1);
    PdoMapping& m = rpdo_map ? rpdo_map_[k] : tpdo_map_[k];
    const PdoComm& c = rpdo_map ? rpdo_comm_[k] : tpdo_comm_[k];
    if ((c.cob_id & od::kPdoCobIdInvalid) == 0) return abort_code::kUnsupportedAccess;
    if (e.sub == od::kPdoSubMappingCount) {
      if (v > kMaxMapped) return abort_code::kValueTooHigh;
      return resolve_mapping(m, static_cast<std::uint8_t>(v), rpdo_map ? Pdo::kRx : Pdo::kTx);
    }
    if (m.count != 0) return abort_code::kUnsupportedAccess;
    m.entry[e.sub - 1] = static_cast<std::uint32_t>(v);
    return 0;
  }
  switch (index) {
    case od::kConsumerHeartbeatTime: {
      const auto u = static_cast<std::uint32_t>(v);
      const auto node = static_cast<std::uint8_t>((u >> 16) & 0xFFU);
      const auto ms = static_cast<std::uint16_t>(u & 0xFFFFU);
      if ((u >> 24) != 0 || node > 127) return abort_code::kInvalidValue;
      const int i = e.sub - 1;
      if (node != 0 && ms != 0) {
        for (int j = 0; j < kConsumers; ++j) {
          const std::uint32_t o = consumer_entry_[j];
          if (j != i && ((o >> 16) & 0xFFU) == node && (o & 0xFFFFU) != 0) return abort_code::kParameterIncompatible;
        }
      }
      consumer_entry_[i] = u;
      consumers_[i].reset();
      if (node != 0 && ms != 0) consumers_[i].emplace(canopen::HeartbeatConsumerConfig{node, ms * 1000LL});
      return 0;
    }
    case od::kProducerHeartbeatTime:
      heartbeat_ms_ = static_cast<std::uint16_t>(v);
      next_heartbeat_ns_ = heartbeat_ms_ != 0 ? now_ns_ + heartbeat_ms_ * kMsNs : kNever;
      return 0;
    case 0x2000:
      std::memcpy(note_, data, n);
      note_len_ = static_cast<std::uint8_t>(n);
      return 0;
    case od::kAbortConnectionOptionCode:
      if (const std::uint32_t code = range(sv, 0, 3)) return code;
      abort_connection_option_ = static_cast<std::int16_t>(sv);
      return 0;
    case od::kQuickStopOptionCode:
      if (const std::uint32_t code = range(sv, 0, 8)) return code;
      quick_stop_option_ = static_cast<std::int16_t>(sv);
      return 0;
    case od::kFaultReactionOptionCode:
      if (const std::uint32_t code = range(sv, 0, 4)) return code;
      fault_reaction_option_ = static_cast<std::int16_t>(sv);
      return 0;
    case od::kControlword:
      controlword_ = static_cast<std::uint16_t>(v);
      if (sink_ != nullptr) apply_controlword(now_ns_, *sink_);
      return 0;
    case od::kModesOfOperation:
      if (sv != od::kModeCyclicSynchronousTorque) return abort_code::kInvalidValue;
      mode_ = static_cast<std::int8_t>(sv);
      mode_display_ = mode_;
      return 0;
    case od::kTargetTorque:
      target_torque_ = static_cast<std::int16_t>(sv);
      return 0;
    case od::kMaxTorque:
      if (const std::uint32_t code = range(v, 0, 32767)) return code;
      max_torque_ = static_cast<std::uint16_t>(v);
      return 0;
    case od::kMotorRatedTorque:
      if (v == 0) return abort_code::kValueTooLow;
      rated_torque_mNm_ = static_cast<std::uint32_t>(v);
      return 0;
    case od::kInterpolationTimePeriod:
      if (e.sub == od::kInterpolationSubValue) {
        interpolation_value_ = static_cast<std::uint8_t>(v);
      } else {
        if (const std::uint32_t code = range(sv, -6, 0)) return code;
        interpolation_index_ = static_cast<std::int8_t>(sv);
      }
      return 0;
    default:
      return abort_code::kUnsupportedAccess;  // a writable entry without a rule: a table bug, not the client's
  }
}

// ---------------------------------------------------------------- drive

std::int16_t DriveNode::torque_per_mille() const noexcept {
  if (!fsm_.torque_enabled() || mode_display_ != od::kModeCyclicSynchronousTorque) return 0;
  const int limit = max_torque_;
  const int t = target_torque_;
  return static_cast<std::int16_t>(t > limit ? limit : (t < -limit ? -limit : t));
}

std::uint16_t DriveNode::statusword() const noexcept {
  const bool limited = fsm_.torque_enabled() && mode_display_ == od::kModeCyclicSynchronousTorque &&
                       (target_torque_ > max_torque_ || target_torque_ < -static_cast<int>(max_torque_));
  std::uint16_t s = fsm_.statusword(limited);
  if (config_.deadman_statusword_bit >= 0 && (digital_inputs_ & kDigitalInputEnable) != 0)
    s = static_cast<std::uint16_t>(s | (1U << config_.deadman_statusword_bit));
  return s;
}

std::uint8_t DriveNode::error_register() const noexcept {
  namespace er = canopen::error_register;
  std::uint8_t r = 0;
  if (heartbeat_error_) r |= er::kGeneric | er::kCommunication;
  if (device_error_) {
    r |= er::kGeneric;
    switch (error_code_ >> 12) {
      case 0x2:
        r |= er::kCurrent;
        break;
      case 0x3:
        r |= er::kVoltage;
        break;
      case 0x4:
        r |= er::kTemperature;
        break;
      case 0x8:
        r |= er::kCommunication;
        break;
      case 0xF:
        r |= er::kManufacturer;
        break;
      default:
        r |= er::kDeviceProfile;
        break;
    }
  }
  return r;
}

void DriveNode::update_inputs() noexcept {
  statusword_value_ = statusword();
  torque_actual_ = torque_per_mille();
  error_register_value_ = error_register();
}

void DriveNode::set_feedback(std::int32_t position_counts, std::int32_t velocity_counts_s) noexcept {
  position_ = position_counts;
  velocity_ = velocity_counts_s;
}

bool DriveNode::emcy_allowed() const noexcept {
  return powered_ && (nmt_ == NmtState::kPreOperational || nmt_ == NmtState::kOperational);
}

void DriveNode::emit_emcy(std::uint16_t code, FrameSink& out) noexcept {
  if (!emcy_allowed()) return;
  const std::uint8_t manufacturer[5] = {static_cast<std::uint8_t>(fsm_.state()), 0, 0, 0, 0};
  out.push(canopen::make_emcy_frame(config_.node_id, code, error_register(), manufacturer));
  ++stats_.emcys;
}

void DriveNode::send_emcy(std::uint16_t code, std::uint8_t reg, FrameSink& out) noexcept {
  if (!emcy_allowed()) return;
  const std::uint8_t manufacturer[5] = {};
  out.push(canopen::make_emcy_frame(config_.node_id, code, reg, manufacturer));
  ++stats_.emcys;
}

void DriveNode::after_transition(int transition, FrameSink& out) noexcept {
  if (transition != 15) return;
  device_error_ = false;
  error_code_ = 0;
  if (!heartbeat_error_) emit_emcy(canopen::emcy_code::kErrorReset, out);
}

void DriveNode::apply_controlword(std::int64_t t_ns, FrameSink& out) noexcept {
  after_transition(fsm_.on_controlword(controlword_, quick_stop_option_, t_ns), out);
}

void DriveNode::force_fault(std::uint16_t code, bool persistent, std::int64_t t_ns, FrameSink& out) noexcept {
  now_ns_ = t_ns;
  error_code_ = code;
  device_error_ = true;
  fsm_.raise_fault(t_ns, persistent);
  emit_emcy(code, out);
  if (fault_reaction_option_ == 0)
    after_transition(fsm_.process(t_ns, true, quick_stop_option_, fault_reaction_option_), out);
}

void DriveNode::communication_lost(std::int64_t t_ns, FrameSink& out) noexcept {
  switch (abort_connection_option_) {
    case 1:
      if (!device_error_) error_code_ = canopen::emcy_code::kLifeGuardOrHeartbeat;
      device_error_ = true;
      fsm_.raise_fault(t_ns, false);
      if (fault_reaction_option_ == 0)
        after_transition(fsm_.process(t_ns, true, quick_stop_option_, fault_reaction_option_), out);
      break;
    case 2:
      after_transition(fsm_.on_controlword(canopen::controlword::kDisableVoltage, quick_stop_option_, t_ns), out);
      break;
    case 3:
      after_transition(fsm_.on_controlword(canopen::controlword::kQuickStop, quick_stop_option_, t_ns), out);
      break;
    default:
      break;
  }
}

// ---------------------------------------------------------------- bus

void DriveNode::on_frame(const CanFrame& f, std::int64_t t_ns, FrameSink& out) noexcept {
  if (!powered_) return;
  now_ns_ = t_ns;
  sink_ = &out;
  const canopen::cob::Decoded d = canopen::cob::classify(f.id);
  if (d.function == canopen::cob::Function::kNmt) {
    on_nmt(f, t_ns, out);
  } else if (d.function == canopen::cob::Function::kHeartbeat) {
    for (auto& c : consumers_) {
      if (!c) continue;
      if (c->on_frame(f, t_ns / 1000) == canopen::HeartbeatEvent::kRecovered && heartbeat_error_) {
        heartbeat_error_ = false;
        if (!device_error_) emit_emcy(canopen::emcy_code::kErrorReset, out);
      }
    }
  } else if (nmt_ == NmtState::kStopped) {
    // stopped: NMT and heartbeats only
  } else if (d.function == canopen::cob::Function::kSync) {
    if (f.len <= 1) on_sync(t_ns, out);
  } else if (f.id == canopen::cob::sdo_rx(config_.node_id)) {
    CanFrame resp{};
    const SdoServerEvent e = sdo_.on_frame(f, t_ns, *this, resp);
    if (e == SdoServerEvent::kRespond || e == SdoServerEvent::kAbortSent) out.push(resp);
  } else if (nmt_ == NmtState::kOperational) {
    for (int n = 0; n < kPdos; ++n) {
      const std::uint32_t cob = rpdo_comm_[n].cob_id;
      if ((cob & od::kPdoCobIdInvalid) == 0 && (cob & 0x7FFU) == f.id) on_rpdo(n, f, t_ns, out);
    }
  }
  sink_ = nullptr;
}

void DriveNode::on_nmt(const CanFrame& f, std::int64_t t_ns, FrameSink& out) noexcept {
  if (f.len != 2 || (f.data[1] != 0 && f.data[1] != config_.node_id)) return;
  ++stats_.nmt_commands;
  const bool was_operational = nmt_ == NmtState::kOperational;
  switch (static_cast<canopen::NmtCommand>(f.data[0])) {
    case canopen::NmtCommand::kStart:
      if (nmt_ == NmtState::kPreOperational || nmt_ == NmtState::kStopped) {
        nmt_ = NmtState::kOperational;
        tpdo_sync_count_.fill(0);
        for (int n = 0; n < kPdos; ++n) {
          const std::uint16_t ms = tpdo_comm_[n].event_timer_ms;
          tpdo_event_due_ns_[n] = ms != 0 ? t_ns + ms * kMsNs : kNever;
        }
      }
      return;
    case canopen::NmtCommand::kStop:
      nmt_ = NmtState::kStopped;
      sdo_.reset();
      break;
    case canopen::NmtCommand::kEnterPreOperational:
      nmt_ = NmtState::kPreOperational;
      break;
    case canopen::NmtCommand::kResetNode:
      reset_application();
      after_transition(fsm_.process(t_ns, true, quick_stop_option_, fault_reaction_option_), out);
      boot_up(t_ns, out);
      return;
    case canopen::NmtCommand::kResetCommunication:
      reset_communication();
      boot_up(t_ns, out);
      if (was_operational && fsm_.torque_enabled()) communication_lost(t_ns, out);
      return;
    default:
      return;
  }
  // Leaving operational means no more RPDOs: a drive producing torque reacts as to a lost connection (0x6007).
  if (was_operational && nmt_ != NmtState::kOperational && fsm_.torque_enabled()) communication_lost(t_ns, out);
}

void DriveNode::on_sync(std::int64_t t_ns, FrameSink& out) noexcept {
  if (nmt_ != NmtState::kOperational) return;
  ++stats_.syncs;
  for (int n = 0; n < kPdos; ++n) {
    const PdoComm& c = tpdo_comm_[n];
    if ((c.cob_id & od::kPdoCobIdInvalid) != 0 || tpdo_map_[n].count == 0 || c.type > 240) continue;
    if (c.type <= 1) {
      send_tpdo(n, out);
    } else if (++tpdo_sync_count_[n] >= c.type) {
      tpdo_sync_count_[n] = 0;
      send_tpdo(n, out);
    }
  }
  for (int n = 0; n < kPdos; ++n) {
    if (!rpdo_pending_[n]) continue;
    rpdo_pending_[n] = false;
    apply_rpdo(n, t_ns, out);
  }
  after_transition(
      fsm_.process(t_ns, velocity_ <= config_.standstill_counts_s && velocity_ >= -config_.standstill_counts_s,
                   quick_stop_option_, fault_reaction_option_),
      out);
}

void DriveNode::on_rpdo(int n, const CanFrame& f, std::int64_t t_ns, FrameSink& out) noexcept {
  const PdoMapping& m = rpdo_map_[n];
  if (m.count == 0) return;
  if (f.len != m.bytes) {
    ++stats_.rpdo_length_errors;
    emit_emcy(f.len < m.bytes ? canopen::emcy_code::kPdoLengthError : 0x8220, out);
    return;
  }
  ++stats_.rpdos;
  std::memcpy(rpdo_latch_[n].data(), f.data, 8);
  if (rpdo_comm_[n].type <= 240) {
    rpdo_pending_[n] = true;
  } else {
    apply_rpdo(n, t_ns, out);
  }
}

void DriveNode::apply_rpdo(int n, std::int64_t t_ns, FrameSink& out) noexcept {
  const PdoMapping& m = rpdo_map_[n];
  std::size_t offset = 0;
  bool controlword_written = false;
  for (std::uint8_t i = 0; i < m.count; ++i) {
    const Entry* e = m.resolved[i];
    std::memcpy(e->data, &rpdo_latch_[n][offset], e->size);
    offset += e->size;
    if (e->data == &controlword_) controlword_written = true;
    if (e->data == &mode_) {  // only CST is accepted; anything else keeps the previous mode
      if (mode_ == od::kModeCyclicSynchronousTorque) {
        mode_display_ = mode_;
      } else {
        mode_ = mode_display_;
      }
    }
  }
  if (controlword_written) apply_controlword(t_ns, out);
}

void DriveNode::send_tpdo(int n, FrameSink& out) noexcept {
  update_inputs();
  const PdoMapping& m = tpdo_map_[n];
  CanFrame f = canopen::make_frame(tpdo_comm_[n].cob_id & 0x7FFU, m.bytes);
  std::size_t offset = 0;
  for (std::uint8_t i = 0; i < m.count; ++i) {
    const Entry* e = m.resolved[i];
    std::memcpy(&f.data[offset], e->data, e->size);
    offset += e->size;
  }
  out.push(f);
  ++stats_.tpdos;
}

void DriveNode::poll(std::int64_t t_ns, FrameSink& out) noexcept {
  if (!powered_) return;
  now_ns_ = t_ns;
  sink_ = &out;
  if (heartbeat_ms_ != 0 && t_ns >= next_heartbeat_ns_) {
    if (!heartbeat_suppressed_) {
      CanFrame f{};
      canopen::make_heartbeat_frame(config_.node_id, nmt_, f);
      out.push(f);
      ++stats_.heartbeats;
    }
    const std::int64_t period = heartbeat_ms_ * kMsNs;
    next_heartbeat_ns_ += period;
    if (next_heartbeat_ns_ <= t_ns) next_heartbeat_ns_ = t_ns + period;  // stalled: no burst
  }
  for (auto& c : consumers_) {
    if (c && c->poll(t_ns / 1000) == canopen::HeartbeatEvent::kTimeout) {
      ++stats_.consumer_timeouts;
      heartbeat_error_ = true;
      emit_emcy(canopen::emcy_code::kLifeGuardOrHeartbeat, out);
      communication_lost(t_ns, out);
    }
  }
  CanFrame resp{};
  if (sdo_.poll(t_ns, resp) == SdoServerEvent::kAbortSent && nmt_ != NmtState::kStopped) out.push(resp);
  const bool standstill = velocity_ <= config_.standstill_counts_s && velocity_ >= -config_.standstill_counts_s;
  after_transition(fsm_.process(t_ns, standstill, quick_stop_option_, fault_reaction_option_), out);
  if (nmt_ == NmtState::kOperational) {
    for (int n = 0; n < kPdos; ++n) {
      const PdoComm& c = tpdo_comm_[n];
      if (tpdo_event_due_ns_[n] > t_ns || (c.cob_id & od::kPdoCobIdInvalid) != 0 || c.type < 254 ||
          c.event_timer_ms == 0 || tpdo_map_[n].count == 0)
        continue;
      send_tpdo(n, out);
      tpdo_event_due_ns_[n] += c.event_timer_ms * kMsNs;
      if (tpdo_event_due_ns_[n] <= t_ns) tpdo_event_due_ns_[n] = t_ns + c.event_timer_ms * kMsNs;
    }
  }
  sink_ = nullptr;
}

std::int64_t DriveNode::next_event_ns() const noexcept {
  if (!powered_) return kNever;
  std::int64_t next = heartbeat_ms_ != 0 ? next_heartbeat_ns_ : kNever;
  for (const auto& c : consumers_) {
    if (!c || !c->active() || c->timed_out()) continue;
    const std::int64_t due = (c->last_heartbeat_us() + c->config().consumer_time_us + 1) * 1000;
    if (due < next) next = due;
  }
  if (sdo_.next_deadline_ns() < next) next = sdo_.next_deadline_ns();
  if (fsm_.next_deadline_ns() < next) next = fsm_.next_deadline_ns();
  if (nmt_ == NmtState::kOperational) {
    for (int n = 0; n < kPdos; ++n)
      if (tpdo_comm_[n].type >= 254 && tpdo_event_due_ns_[n] < next) next = tpdo_event_due_ns_[n];
  }
  return next;
}

}  // namespace tensorhap::rigsim
