#include "tensorhap/can/master.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::can {

using canopen::CanFrame;
using canopen::DriveGoal;
using canopen::DriveState;
using canopen::NmtState;
using canopen::SdoEvent;
using canopen::SdoOutcome;

namespace {

[[noreturn]] void bad(const std::string& key, const std::string& why) {
  throw std::invalid_argument("rig.can." + key + ": " + why);
}

// Worst-case bits of a classic data frame with an 11-bit id and n data bytes: 47 bits of framing plus the data,
// plus one stuff bit per 4 bits of the 34 + 8n bits that are stuffed (ISO 11898-1).
std::int64_t frame_bits(int n) { return 47 + 8 * n + (34 + 8 * n - 1) / 4; }

std::string hex(std::uint32_t v, int digits) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%0*X", digits, v);
  return b;
}

std::string object_name(std::uint16_t index, std::uint8_t sub) { return hex(index, 4) + ":" + hex(sub, 2).substr(2); }

}  // namespace

void MasterConfig::validate() const {
  if (!canopen::cob::valid_node_id(master_node_id)) bad("master_node_id", "must be 1..127");
  if (drives.empty() || drives.size() > static_cast<std::size_t>(kMaxDrives))
    bad("drives", "between 1 and " + std::to_string(kMaxDrives) + " drives, got " + std::to_string(drives.size()));
  for (std::size_t i = 0; i < drives.size(); ++i) {
    const auto id = drives[i].node_id;
    const std::string key = "drives[" + std::to_string(i) + "]";
    if (!canopen::cob::valid_node_id(id)) bad(key + ".node_id", "must be 1..127, got " + std::to_string(id));
    if (id == master_node_id) bad(key + ".node_id", "is the master's own node id " + std::to_string(id));
    for (std::size_t j = 0; j < i; ++j)
      if (drives[j].node_id == id)
        bad(key + ".node_id", "node ids must be distinct: node " + std::to_string(id) + " is listed twice");
    try {
      canopen::JointScaling check(drives[i].scaling);
      (void)check;
    } catch (const std::invalid_argument& e) {
      bad(key, e.what());
    }
    if (drives[i].scaling.max_torque_per_mille > 0xFFFF) bad(key + ".max_torque_per_mille", "must fit 0x6072 (u16)");
  }
  auto ms_range = [](const std::string& key, std::int64_t us, bool allow_zero) {
    if (us < 0 || (!allow_zero && us == 0) || us % 1000 != 0 || us / 1000 > 65535)
      bad(key, "must be a whole number of ms in " + std::string(allow_zero ? "0" : "1") + "..65535 ms, got " +
                   std::to_string(us) + " us");
  };
  if (sync_period_us < 100 || sync_period_us > 100000)
    bad("sync_period_us", "must be 100..100000 us, got " + std::to_string(sync_period_us));
  canopen::od::InterpolationPeriod ip;
  if (!canopen::od::interpolation_period(sync_period_us, ip))
    bad("sync_period_us", std::to_string(sync_period_us) + " us has no 0x60C2 encoding (value * 10^index s)");
  ms_range("master_heartbeat_period_us", master_heartbeat_period_us, false);
  ms_range("master_heartbeat_timeout_us", master_heartbeat_timeout_us, false);
  ms_range("drive_heartbeat_period_us", drive_heartbeat_period_us, false);
  ms_range("drive_heartbeat_timeout_us", drive_heartbeat_timeout_us, false);
  if (master_heartbeat_timeout_us <= master_heartbeat_period_us)
    bad("master_heartbeat_timeout_us",
        "must exceed rig.can.master_heartbeat_period_us (the drives would time out on it)");
  if (drive_heartbeat_timeout_us <= drive_heartbeat_period_us)
    bad("drive_heartbeat_timeout_us", "must exceed rig.can.drive_heartbeat_period_us");
  if (pdo_timeout_cycles < 1 || pdo_timeout_cycles > 1000)
    bad("pdo_timeout_cycles", "must be 1..1000, got " + std::to_string(pdo_timeout_cycles));
  if (abort_connection_option < 0 || abort_connection_option > 3)
    bad("abort_connection_option", "0x6007 must be 0..3, got " + std::to_string(abort_connection_option));
  if (abort_connection_option == 0)
    bad("abort_connection_option", "0 (no action) would leave the drives producing torque without a master");
  if (quick_stop_option < 0 || quick_stop_option > 8 || quick_stop_option == 4)
    bad("quick_stop_option", "0x605A must be 0..3 or 5..8, got " + std::to_string(quick_stop_option));
  if (fault_reaction_option < 0 || fault_reaction_option > 4)
    bad("fault_reaction_option", "0x605E must be 0..4, got " + std::to_string(fault_reaction_option));
  if (torque_actual_mapped && !velocity_pdo)
    bad("torque_actual_mapped", "needs rig.can.velocity_pdo (both are in TPDO2)");
  if (deadman_drive >= static_cast<int>(drives.size()) || deadman_drive < -1)
    bad("deadman_drive", "must be -1 (none) or a drive index below " + std::to_string(drives.size()));
  if (deadman_drive >= 0 && deadman_statusword_bit != 8 && deadman_statusword_bit != 14 && deadman_statusword_bit != 15)
    bad("deadman_statusword_bit", "must be a manufacturer-specific statusword bit: 8, 14 or 15");
  for (auto [key, v] : {std::pair<const char*, std::int64_t>{"sdo_timeout_us", sdo_timeout_us},
                        {"boot_timeout_us", boot_timeout_us},
                        {"start_timeout_us", start_timeout_us},
                        {"enable_timeout_us", enable_timeout_us}})
    if (v <= 0 || v > 60'000'000) bad(key, "must be 1..60000000 us, got " + std::to_string(v));
  if (bitrate < 0 || bitrate > 8'000'000) bad("bitrate", "must be 0 (virtual bus) or up to 8000000 bit/s");
  if (bus_load() > 1.0)
    bad("bitrate", "the cyclic traffic needs " + std::to_string(bits_per_cycle()) + " bits per " +
                       std::to_string(sync_period_us) + " us period, " + std::to_string(int(100 * bus_load())) +
                       "% of " + std::to_string(bitrate) +
                       " bit/s: lower the rate, drop the velocity PDO, or use fewer drives per bus");
}

std::int64_t MasterConfig::bits_per_cycle() const noexcept {
  const auto n = static_cast<std::int64_t>(drives.size());
  const int tpdo2 = torque_actual_mapped ? canopen::pdo_map::kTpdo2LengthWithTorque : canopen::pdo_map::kTpdo2Length;
  std::int64_t bits = frame_bits(0);  // SYNC
  bits += n * (frame_bits(canopen::pdo_map::kRpdo1Length) + frame_bits(canopen::pdo_map::kTpdo1Length));
  if (velocity_pdo) bits += n * frame_bits(tpdo2);
  // Heartbeats (1 byte), averaged over their periods, rounded up to whole bits.
  if (master_heartbeat_period_us > 0)
    bits += (frame_bits(1) * sync_period_us + master_heartbeat_period_us - 1) / master_heartbeat_period_us;
  if (drive_heartbeat_period_us > 0)
    bits += n * ((frame_bits(1) * sync_period_us + drive_heartbeat_period_us - 1) / drive_heartbeat_period_us);
  return bits;
}

double MasterConfig::bus_load() const noexcept {
  if (bitrate <= 0) return 0;
  return static_cast<double>(bits_per_cycle()) / (static_cast<double>(bitrate) * 1e-6 * sync_period_us);
}

std::vector<std::string> MasterConfig::warnings() const {
  std::vector<std::string> w;
  if (bitrate > 0 && bus_load() > 0.7)
    w.push_back("rig.can: the cyclic traffic takes " + std::to_string(int(100 * bus_load() + 0.5)) + "% of the " +
                std::to_string(bitrate) +
                " bit/s bus: little room for retransmissions after errors (keep it under ~70%)");
  if (deadman_drive < 0)
    w.push_back("rig.can: no dead-man input configured (deadman_drive = -1): the rig reports it always held");
  return w;
}

const char* describe_faults(std::uint32_t faults, char* buf, std::size_t size) noexcept {
  if (size == 0) return buf;
  buf[0] = 0;
  static constexpr struct {
    std::uint32_t bit;
    const char* text;
  } kNames[] = {{kHeartbeatLost, "heartbeat lost"},
                {kDriveFault, "drive fault"},
                {kUnexpectedBoot, "unexpected boot-up"},
                {kNotOperational, "drive not operational"},
                {kPdoTimeout, "PDO timeout"},
                {kBusOff, "bus-off"},
                {kSendBlocked, "send blocked"},
                {kDisabledByDrive, "drive left operation enabled"}};
  std::size_t len = 0;
  for (const auto& n : kNames) {
    if (!(faults & n.bit)) continue;
    const int w = std::snprintf(buf + len, size - len, "%s%s", len ? "|" : "", n.text);
    if (w < 0 || static_cast<std::size_t>(w) >= size - len) break;
    len += static_cast<std::size_t>(w);
  }
  if (len == 0) std::snprintf(buf, size, "%s", faults ? "unknown" : "none");
  return buf;
}

const char* to_string(MasterPhase phase) noexcept {
  switch (phase) {
    case MasterPhase::kIdle:
      return "idle";
    case MasterPhase::kBooting:
      return "booting";
    case MasterPhase::kConfiguring:
      return "configuring";
    case MasterPhase::kStarting:
      return "starting";
    case MasterPhase::kEnabling:
      return "enabling";
    case MasterPhase::kRunning:
      return "running";
    case MasterPhase::kFailed:
      return "failed";
  }
  return "?";
}

Master::Master(const MasterConfig& config)
    : config_(config),
      producer_(canopen::HeartbeatProducerConfig{config.master_node_id, config.master_heartbeat_period_us}) {
  config_.validate();
  rt_.reserve(config_.drives.size());
  for (const DriveConfig& d : config_.drives)
    rt_.push_back(DriveRuntime{
        canopen::SdoClient({d.node_id, config_.sdo_timeout_us}),
        canopen::HeartbeatConsumer({d.node_id, config_.drive_heartbeat_timeout_us}),
        canopen::PdoCodec({d.node_id, config_.torque_actual_mapped}),
        canopen::JointScaling(d.scaling),
        {},
        0,
        false,
        {},
        false,
    });
}

void Master::push(const CanFrame& f) noexcept {
  if (num_out_ < outbox_.size()) outbox_[num_out_++] = f;
}

void Master::latch(int i, std::uint32_t fault, std::int64_t now_us) noexcept {
  if (i >= 0) {
    DriveStatus& d = drives_[static_cast<std::size_t>(i)];
    if (d.faults == 0) d.first_fault_us = now_us;
    d.faults |= fault;
  }
  if (faults_ == 0) first_fault_us_ = now_us;
  faults_ |= fault;
}

void Master::fail(std::string message) {
  phase_ = MasterPhase::kFailed;
  error_ = std::move(message);
}

// ---- start-up

void Master::build_ops(int i) {
  const DriveConfig& d = config_.drives[static_cast<std::size_t>(i)];
  const std::uint8_t id = d.node_id;
  auto& ops = rt_[static_cast<std::size_t>(i)].ops;
  ops.clear();
  auto w = [&](std::uint16_t index, std::uint8_t sub, std::uint8_t size, std::uint32_t v, const char* what) {
    ops.push_back({index, sub, size, v, true, 0xFFFFFFFFU, what});
  };
  auto check = [&](std::uint16_t index, std::uint8_t sub, std::uint8_t size, std::uint32_t v, std::uint32_t mask,
                   const char* what) {
    ops.push_back({index, sub, size, v, false, mask, what});
  };
  namespace od = canopen::od;
  namespace cob = canopen::cob;
  // A CiA 402 device: the device profile number is the low 16 bits of 0x1000.
  check(0x1000, 0, 4, 402, 0xFFFF, "device type (CiA 402)");
  const auto rated_mNm = static_cast<std::uint32_t>(std::llround(d.scaling.rated_torque_Nm * 1000));
  check(od::kMotorRatedTorque, 0, 4, rated_mNm, 0xFFFFFFFFU, "motor rated torque (mN m)");
  // PDOs: invalidate all, map the ones we use, validate them (CiA 301 7.5.2.36: mapping only while invalid and with
  // sub 0 = 0).
  for (int n = 1; n <= 4; ++n) {
    w(od::rpdo_communication(n), od::kPdoSubCobId, 4, od::kPdoCobIdInvalid | cob::rpdo(n, id), "RPDO COB-ID (off)");
    w(od::tpdo_communication(n), od::kPdoSubCobId, 4, od::kPdoCobIdInvalid | od::kPdoCobIdNoRtr | cob::tpdo(n, id),
      "TPDO COB-ID (off)");
  }
  auto map = [&](std::uint16_t mapping, std::uint16_t comm, std::uint32_t cob_id, std::span<const std::uint32_t> e,
                 bool tpdo) {
    w(mapping, od::kPdoSubMappingCount, 1, 0, "PDO mapping count (clear)");
    for (std::size_t k = 0; k < e.size(); ++k)
      w(mapping, static_cast<std::uint8_t>(k + 1), 4, e[k], "PDO mapping entry");
    w(mapping, od::kPdoSubMappingCount, 1, static_cast<std::uint32_t>(e.size()), "PDO mapping count");
    w(comm, od::kPdoSubTransmissionType, 1, od::kTransmissionSyncEvery1, "PDO transmission type (every SYNC)");
    w(comm, od::kPdoSubCobId, 4, cob_id | (tpdo ? od::kPdoCobIdNoRtr : 0U), "PDO COB-ID (on)");
  };
  map(od::rpdo_mapping(1), od::rpdo_communication(1), cob::rpdo(1, id), canopen::pdo_map::kRpdo1, false);
  map(od::tpdo_mapping(1), od::tpdo_communication(1), cob::tpdo(1, id), canopen::pdo_map::kTpdo1, true);
  if (config_.velocity_pdo)
    map(od::tpdo_mapping(2), od::tpdo_communication(2), cob::tpdo(2, id),
        std::span<const std::uint32_t>(canopen::pdo_map::kTpdo2, config_.torque_actual_mapped ? 2 : 1), true);
  w(od::kProducerHeartbeatTime, 0, 2, static_cast<std::uint32_t>(config_.drive_heartbeat_period_us / 1000),
    "producer heartbeat time (ms)");
  w(od::kConsumerHeartbeatTime, 1, 4,
    od::consumer_heartbeat_entry(config_.master_node_id,
                                 static_cast<std::uint16_t>(config_.master_heartbeat_timeout_us / 1000)),
    "consumer heartbeat time of the master");
  w(od::kAbortConnectionOptionCode, 0, 2, static_cast<std::uint16_t>(config_.abort_connection_option),
    "abort connection option code");
  w(od::kQuickStopOptionCode, 0, 2, static_cast<std::uint16_t>(config_.quick_stop_option), "quick stop option code");
  w(od::kFaultReactionOptionCode, 0, 2, static_cast<std::uint16_t>(config_.fault_reaction_option),
    "fault reaction option code");
  w(od::kMaxTorque, 0, 2, static_cast<std::uint32_t>(d.scaling.max_torque_per_mille), "max torque (per mille)");
  od::InterpolationPeriod ip;
  od::interpolation_period(config_.sync_period_us, ip);
  w(od::kInterpolationTimePeriod, od::kInterpolationSubValue, 1, ip.value, "interpolation period value");
  w(od::kInterpolationTimePeriod, od::kInterpolationSubIndex, 1, static_cast<std::uint8_t>(ip.index),
    "interpolation period index");
  w(od::kModesOfOperation, 0, 1, static_cast<std::uint8_t>(od::kModeCyclicSynchronousTorque),
    "modes of operation (10 = cyclic synchronous torque)");
  check(od::kModesOfOperationDisplay, 0, 1, static_cast<std::uint8_t>(od::kModeCyclicSynchronousTorque), 0xFF,
        "modes of operation display");
}

void Master::begin_startup(std::int64_t now_us) {
  error_.clear();
  faults_ = 0;
  first_fault_us_ = -1;
  bus_was_off_ = false;
  refused_streak_ = 0;
  num_out_ = 0;
  for (int i = 0; i < num_drives(); ++i) {
    DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
    r.heartbeat.reset();
    r.booted = false;
    r.next_op = 0;
    r.reading_back = false;
    build_ops(i);
    drives_[static_cast<std::size_t>(i)] = DriveStatus{};
    CanFrame f;
    canopen::make_nmt_frame(canopen::NmtCommand::kResetCommunication,
                            config_.drives[static_cast<std::size_t>(i)].node_id, f);
    push(f);
  }
  phase_ = MasterPhase::kBooting;
  phase_deadline_us_ = now_us + config_.boot_timeout_us;
}

bool Master::advance_sdo(int i, std::int64_t now_us) {
  DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
  if (r.sdo.busy() || r.next_op >= r.ops.size()) return true;
  const SdoOp& op = r.ops[r.next_op];
  CanFrame out;
  SdoEvent e;
  if (op.write && !r.reading_back) {
    for (int k = 0; k < 4; ++k) r.buf[k] = static_cast<std::uint8_t>((op.value >> (8 * k)) & 0xFFU);
    e = r.sdo.start_download(op.index, op.sub, r.buf, op.size, now_us, out);
  } else {
    std::fill(std::begin(r.buf), std::end(r.buf), std::uint8_t{0});
    e = r.sdo.start_upload(op.index, op.sub, r.buf, sizeof r.buf, now_us, out);
  }
  if (e != SdoEvent::kSend) {
    fail("node " + std::to_string(config_.drives[static_cast<std::size_t>(i)].node_id) +
         ": could not start the SDO transfer of " + object_name(op.index, op.sub));
    return false;
  }
  push(out);
  return true;
}

void Master::handle_sdo_event(int i, SdoEvent e, const CanFrame& out, std::int64_t now_us) {
  DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
  if (canopen::must_send(e)) push(out);
  if (e != SdoEvent::kDone && e != SdoEvent::kServerAbort && e != SdoEvent::kClientAbort && e != SdoEvent::kTimeout)
    return;
  const SdoOp& op = r.ops[r.next_op];
  const std::string node = "node " + std::to_string(config_.drives[static_cast<std::size_t>(i)].node_id) + ": ";
  const std::string obj = object_name(op.index, op.sub) + " (" + op.what + ")";
  const bool reading = !op.write || r.reading_back;
  if (e != SdoEvent::kDone) {
    const std::uint32_t code = r.sdo.result().abort_code;
    fail(node + (reading ? "reading " : "writing ") + obj + ": " +
         (e == SdoEvent::kTimeout
              ? std::string("no SDO response within ") + std::to_string(config_.sdo_timeout_us / 1000) + " ms"
              : std::string(e == SdoEvent::kServerAbort ? "the drive aborted: " : "aborted: ") +
                    canopen::sdo_abort_text(code) + " (" + hex(code, 8) + ")"));
    return;
  }
  if (!reading) {  // written: read it back
    r.reading_back = true;
    advance_sdo(i, now_us);
    return;
  }
  std::uint32_t got = 0;
  for (int k = 0; k < 4; ++k) got |= static_cast<std::uint32_t>(r.buf[k]) << (8 * k);
  const std::size_t bytes = r.sdo.result().bytes;
  const std::uint32_t size_mask = op.size >= 4 ? 0xFFFFFFFFU : ((1U << (8 * op.size)) - 1U);
  const std::uint32_t mask = op.check_mask & size_mask;
  if ((got & mask) != (op.value & mask) || (op.write && bytes != op.size)) {
    fail(node + obj + (op.write ? " read back " : " is ") + std::to_string(got & mask) + " (" + hex(got & mask, 2) +
         ", " + std::to_string(bytes) + " bytes), " + (op.write ? "wrote " : "expected ") +
         std::to_string(op.value & mask) + " (" + hex(op.value & mask, 2) + ")");
    return;
  }
  r.reading_back = false;
  ++r.next_op;
  advance_sdo(i, now_us);
}

MasterPhase Master::poll_startup(std::int64_t now_us) {
  switch (phase_) {
    case MasterPhase::kBooting: {
      bool all = true;
      for (const DriveRuntime& r : rt_) all = all && r.booted;
      if (all) {
        phase_ = MasterPhase::kConfiguring;
        phase_deadline_us_ = 0;  // each transfer has its own timeout
        for (int i = 0; i < num_drives(); ++i)
          if (!advance_sdo(i, now_us)) return phase_;
        return phase_;
      }
      if (now_us > phase_deadline_us_) {
        std::string missing;
        for (int i = 0; i < num_drives(); ++i)
          if (!rt_[static_cast<std::size_t>(i)].booted)
            missing +=
                (missing.empty() ? "" : ", ") + std::to_string(config_.drives[static_cast<std::size_t>(i)].node_id);
        fail("no boot-up message from node(s) " + missing + " within " +
             std::to_string(config_.boot_timeout_us / 1000) +
             " ms of the NMT reset (wrong node id, bit rate, or "
             "the drive is not powered)");
      }
      return phase_;
    }
    case MasterPhase::kConfiguring: {
      for (int i = 0; i < num_drives() && phase_ == MasterPhase::kConfiguring; ++i) {
        CanFrame out;
        const SdoEvent e = rt_[static_cast<std::size_t>(i)].sdo.poll(now_us, out);
        if (e != SdoEvent::kNone) handle_sdo_event(i, e, out, now_us);
      }
      if (phase_ != MasterPhase::kConfiguring) return phase_;
      bool all = true;
      for (const DriveRuntime& r : rt_) all = all && r.next_op >= r.ops.size();
      if (!all) return phase_;
      for (int i = 0; i < num_drives(); ++i) {
        rt_[static_cast<std::size_t>(i)].heartbeat.reset();  // monitoring starts with the first heartbeat now
        CanFrame f;
        canopen::make_nmt_frame(canopen::NmtCommand::kStart, config_.drives[static_cast<std::size_t>(i)].node_id, f);
        push(f);
      }
      producer_.start(now_us);
      CanFrame hb;
      if (producer_.poll(now_us, NmtState::kOperational, hb)) push(hb);
      phase_ = MasterPhase::kStarting;
      phase_deadline_us_ = now_us + config_.start_timeout_us;
      return phase_;
    }
    case MasterPhase::kStarting: {
      CanFrame hb;
      if (producer_.poll(now_us, NmtState::kOperational, hb)) push(hb);
      bool all = true;
      for (int i = 0; i < num_drives(); ++i) {
        const DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
        all = all && r.heartbeat.active() && r.heartbeat.state() == NmtState::kOperational;
      }
      if (all) {
        phase_ = MasterPhase::kEnabling;
        phase_deadline_us_ = now_us + config_.enable_timeout_us;
        for (auto& d : drives_) d.cycles_since_tpdo1 = 0;
      } else if (now_us > phase_deadline_us_) {
        std::string who;
        for (int i = 0; i < num_drives(); ++i) {
          const DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
          if (r.heartbeat.active() && r.heartbeat.state() == NmtState::kOperational) continue;
          who += (who.empty() ? "" : ", ") + std::to_string(config_.drives[static_cast<std::size_t>(i)].node_id) +
                 (r.heartbeat.active() ? std::string(" (") + canopen::to_string(r.heartbeat.state()) + ")"
                                       : std::string(" (no heartbeat)"));
        }
        fail("node(s) " + who + " not operational within " + std::to_string(config_.start_timeout_us / 1000) +
             " ms of the NMT start");
      }
      return phase_;
    }
    case MasterPhase::kEnabling: {
      if (faults_) {
        char buf[160];
        fail(std::string("a fault during the CiA 402 enable: ") + describe_faults(faults_, buf, sizeof buf));
        return phase_;
      }
      if (all_enabled()) {
        phase_ = MasterPhase::kRunning;
      } else if (now_us > phase_deadline_us_) {
        std::string who;
        for (int i = 0; i < num_drives(); ++i) {
          const DriveStatus& d = drives_[static_cast<std::size_t>(i)];
          if (d.state == DriveState::kOperationEnabled) continue;
          who += (who.empty() ? "" : ", ") + std::to_string(config_.drives[static_cast<std::size_t>(i)].node_id) +
                 " (" + canopen::to_string(d.state) + ", statusword " + hex(d.feedback.statusword, 4) +
                 (d.last_emcy.error_code != 0 ? std::string(", last EMCY ") + hex(d.last_emcy.error_code, 4) + " " +
                                                    canopen::emcy_error_text(d.last_emcy.error_code)
                                              : std::string()) +
                 ")";
        }
        fail("node(s) " + who + " not in operation enabled within " + std::to_string(config_.enable_timeout_us / 1000) +
             " ms");
      }
      return phase_;
    }
    default:
      return phase_;
  }
}

// ---- RT

void Master::on_frame(const CanFrame& f, std::int64_t now_us) noexcept {
  ++counters_.frames_in;
  const std::uint32_t id = f.id;
  const std::uint32_t fn = id & 0x780U;
  const auto node = static_cast<std::uint8_t>(id & 0x7FU);
  int i = -1;
  for (int k = 0; k < num_drives(); ++k)
    if (config_.drives[static_cast<std::size_t>(k)].node_id == node) i = k;
  if (i < 0 || id == canopen::cob::kSyncId || id == canopen::cob::kNmtId) {
    ++counters_.ignored;
    return;
  }
  DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
  DriveStatus& d = drives_[static_cast<std::size_t>(i)];
  const bool running = phase_ == MasterPhase::kEnabling || phase_ == MasterPhase::kRunning;
  if (fn == canopen::cob::kHeartbeatBase) {
    ++counters_.heartbeats;
    const canopen::HeartbeatEvent e = r.heartbeat.on_frame(f, now_us);
    if (e == canopen::HeartbeatEvent::kMalformed) {
      ++counters_.malformed;
      return;
    }
    d.nmt = r.heartbeat.state();
    if (e == canopen::HeartbeatEvent::kBootUp) {
      if (phase_ == MasterPhase::kBooting) {
        r.booted = true;
        r.heartbeat.reset();  // a boot-up is not a heartbeat: its 0x1017 may be 0 until configured
      } else if (running || phase_ == MasterPhase::kStarting || phase_ == MasterPhase::kConfiguring) {
        latch(i, kUnexpectedBoot, now_us);
      }
      return;
    }
    if (running && d.nmt != NmtState::kOperational) latch(i, kNotOperational, now_us);
    return;
  }
  if (fn == canopen::cob::kEmcyBase) {
    canopen::Emcy em;
    if (canopen::decode_emcy(f, em) != canopen::EmcyResult::kOk) {
      ++counters_.malformed;
      return;
    }
    ++counters_.emcy;
    ++d.emcy_count;
    d.last_emcy = em;
    // Before the drives run, an error is what the enable's fault reset is for (and its text goes into the
    // start-up's message if it persists); while running it latches.
    if (em.error_code != canopen::emcy_code::kErrorReset && em.error_register != 0 && phase_ == MasterPhase::kRunning)
      latch(i, kDriveFault, now_us);
    return;
  }
  if (fn == 0x580U) {  // SDO response
    ++counters_.sdo;
    if (phase_ != MasterPhase::kConfiguring) return;
    CanFrame out;
    const SdoEvent e = r.sdo.on_frame(f, now_us, out);
    if (e != SdoEvent::kNone) handle_sdo_event(i, e, out, now_us);
    return;
  }
  const canopen::PdoResult p = r.pdo.decode_feedback(f, d.feedback);
  if (p == canopen::PdoResult::kTpdo1 || p == canopen::PdoResult::kTpdo2) {
    ++counters_.tpdo;
    if (p == canopen::PdoResult::kTpdo1) {
      d.fresh = true;
      d.cycles_since_tpdo1 = 0;
      const DriveState before = d.state;
      d.state = canopen::decode_statusword(d.feedback.statusword);
      if (phase_ == MasterPhase::kRunning &&
          (d.state == DriveState::kFault || d.state == DriveState::kFaultReactionActive))
        latch(i, kDriveFault, now_us);
      if (phase_ == MasterPhase::kRunning && faults_ == 0 && before == DriveState::kOperationEnabled &&
          d.state != DriveState::kOperationEnabled && d.state != DriveState::kFault &&
          d.state != DriveState::kFaultReactionActive)
        latch(i, kDisabledByDrive, now_us);
    }
    return;
  }
  if (p == canopen::PdoResult::kBadLength) {
    ++counters_.malformed;
    return;
  }
  ++counters_.ignored;  // an RPDO echo, another PDO number, an SDO request, ...
}

void Master::set_bus_condition(BusCondition bus, std::int64_t now_us) noexcept {
  bus_ = bus;
  if (bus == BusCondition::kBusOff) {
    bus_was_off_ = true;
    if (phase_ != MasterPhase::kIdle && phase_ != MasterPhase::kFailed) latch(-1, kBusOff, now_us);
  }
}

void Master::try_recover(std::int64_t now_us) noexcept {
  if (config_.bus_off_recovery != BusOffRecovery::kRestart || !(faults_ & kBusOff) || bus_ == BusCondition::kBusOff)
    return;
  for (int i = 0; i < num_drives(); ++i) {
    const DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
    if (!r.heartbeat.active() || r.heartbeat.timed_out()) return;  // wait for every drive to be heard again
  }
  // The bus is back and every drive speaks: clear everything that the outage caused and bring them up again.
  faults_ = 0;
  first_fault_us_ = -1;
  for (int i = 0; i < num_drives(); ++i) {
    DriveStatus& d = drives_[static_cast<std::size_t>(i)];
    d.faults = 0;
    d.first_fault_us = -1;
    d.cycles_since_tpdo1 = 0;
    if (d.nmt != NmtState::kOperational) {
      CanFrame f;
      canopen::make_nmt_frame(canopen::NmtCommand::kStart, config_.drives[static_cast<std::size_t>(i)].node_id, f);
      push(f);
    }
  }
  bus_was_off_ = false;
  phase_ = MasterPhase::kEnabling;
  phase_deadline_us_ = now_us + config_.enable_timeout_us;
  ++counters_.recoveries;
}

void Master::cycle(std::int64_t now_us, std::span<const double> motor_torque_Nm, bool enable) noexcept {
  const bool running = phase_ == MasterPhase::kEnabling || phase_ == MasterPhase::kRunning;
  if (!running) return;
  ++counters_.cycles;
  try_recover(now_us);
  if (phase_ == MasterPhase::kEnabling && faults_ == 0 && all_enabled()) phase_ = MasterPhase::kRunning;
  poll_heartbeats(now_us);
  for (int i = 0; i < num_drives(); ++i) {
    DriveStatus& d = drives_[static_cast<std::size_t>(i)];
    // Stale feedback matters once torque flows: during the enable (zero torque, run from a non-RT thread at
    // start-up) the enable's own deadline covers a drive that does not answer.
    if (!d.fresh && ++d.cycles_since_tpdo1 > config_.pdo_timeout_cycles && !(faults_ & kBusOff) &&
        phase_ == MasterPhase::kRunning)
      latch(i, kPdoTimeout, now_us);
    d.fresh = false;
  }
  const bool faulted = faults_ != 0;
  for (int i = 0; i < num_drives(); ++i) {
    DriveRuntime& r = rt_[static_cast<std::size_t>(i)];
    DriveStatus& d = drives_[static_cast<std::size_t>(i)];
    // While anything is latched every drive is told to quick stop. Otherwise up to Operation enabled, through a
    // fault reset for a drive found in Fault: at the start-up, or after a recovery (a drive that faults while
    // running latches kDriveFault, so it is never reset behind the controller's back).
    const DriveGoal goal = faulted                         ? DriveGoal::kQuickStop
                           : d.state == DriveState::kFault ? DriveGoal::kFaultReset
                                                           : DriveGoal::kEnableOperation;
    canopen::DriveCommand c;
    c.controlword = canopen::next_controlword(d.state, goal, d.last_controlword);
    std::int16_t t = 0;
    if (!faulted && enable && d.state == DriveState::kOperationEnabled && phase_ == MasterPhase::kRunning &&
        static_cast<std::size_t>(i) < motor_torque_Nm.size()) {
      // Motor torque (N m) to per mille of the rated motor torque, saturated at 0x6072's value.
      const double pm = motor_torque_Nm[static_cast<std::size_t>(i)] * 1000.0 / r.scaling.config().rated_torque_Nm;
      const double lim = r.scaling.config().max_torque_per_mille;
      if (!std::isfinite(pm)) {
        t = 0;
      } else {
        if (std::fabs(pm) > lim) ++counters_.saturated;
        t = static_cast<std::int16_t>(std::lround(std::clamp(pm, -lim, lim)));
      }
    }
    c.target_torque_per_mille = t;
    d.last_controlword = c.controlword;
    d.last_torque_per_mille = t;
    push(r.pdo.pack_command(c));
  }
  push(canopen::make_sync_frame());
  CanFrame hb;
  if (producer_.poll(now_us, NmtState::kOperational, hb)) push(hb);
}

void Master::poll_heartbeats(std::int64_t now_us) noexcept {
  if (phase_ != MasterPhase::kEnabling && phase_ != MasterPhase::kRunning) return;
  for (int i = 0; i < num_drives(); ++i)
    if (rt_[static_cast<std::size_t>(i)].heartbeat.poll(now_us) == canopen::HeartbeatEvent::kTimeout)
      latch(i, kHeartbeatLost, now_us);
}

void Master::report_send_refused(std::size_t n, std::uint32_t streak_limit, std::int64_t now_us) noexcept {
  if (n == 0) {
    refused_streak_ = 0;
    return;
  }
  counters_.send_refused += n;
  if (++refused_streak_ > streak_limit) latch(-1, kSendBlocked, now_us);
}

bool Master::all_enabled() const noexcept {
  for (int i = 0; i < num_drives(); ++i)
    if (drives_[static_cast<std::size_t>(i)].state != DriveState::kOperationEnabled) return false;
  return true;
}

double Master::joint_angle(int i) const noexcept {
  return rt_[static_cast<std::size_t>(i)].scaling.angle_rad(
      drives_[static_cast<std::size_t>(i)].feedback.position_counts);
}
double Master::joint_velocity(int i) const noexcept {
  return rt_[static_cast<std::size_t>(i)].scaling.velocity_rad_s(
      drives_[static_cast<std::size_t>(i)].feedback.velocity_counts_s);
}

bool Master::deadman_held() const noexcept {
  if (config_.deadman_drive < 0) return true;
  const DriveStatus& d = drives_[static_cast<std::size_t>(config_.deadman_drive)];
  return (d.feedback.statusword >> config_.deadman_statusword_bit) & 1U;
}

bool Master::ready() const noexcept {
  if (phase_ != MasterPhase::kRunning || faults_ != 0) return false;
  for (int i = 0; i < num_drives(); ++i) {
    const DriveStatus& d = drives_[static_cast<std::size_t>(i)];
    if (d.state != DriveState::kOperationEnabled || d.cycles_since_tpdo1 > 1) return false;
  }
  return true;
}

}  // namespace tensorhap::can
