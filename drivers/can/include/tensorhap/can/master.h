// The CANopen master for N CiA 402 torque amplifiers: the start-up sequence (NMT reset, SDO configuration with
// read-back, NMT start, CiA 402 enable) and the cyclic exchange (RPDO controlword + target torque, SYNC, TPDO
// statusword + position [+ velocity, torque], heartbeat producer and consumers, EMCY), with latched faults.
//
// Pure and deterministic, like the protocol core under it: no sockets and no clock. Time is an argument; received
// frames go in through on_frame(); frames to send collect in an outbox that the owner drains after every call, in
// order (the CanRig drains it into SocketCAN, tests into simulated drives). Construction and the start-up phase may
// allocate and throw; on_frame() and cycle() are noexcept and allocation-free.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "tensorhap/canopen/can_frame.h"
#include "tensorhap/canopen/cia402.h"
#include "tensorhap/canopen/emcy.h"
#include "tensorhap/canopen/heartbeat.h"
#include "tensorhap/canopen/joint_scaling.h"
#include "tensorhap/canopen/nmt.h"
#include "tensorhap/canopen/pdo.h"
#include "tensorhap/canopen/sdo_client.h"

namespace tensorhap::can {

inline constexpr int kMaxDrives = 8;

struct DriveConfig {
  std::uint8_t node_id = 0;             ///< 1..127, distinct, not the master's
  canopen::JointScalingConfig scaling;  ///< counts/rev, gear, direction, offset, rated torque (0x6076), max (0x6072)
};

/// What happens after the bus went bus-off and came back (restarted).
enum class BusOffRecovery : std::uint8_t {
  kLatch,    ///< the rig stays faulted until it is started again
  kRestart,  ///< once the bus is back and every drive's heartbeat is fresh, the fault clears and the drives are
             ///< reset and enabled again through the CiA 402 state machine (the controller keeps its own latch)
};

struct MasterConfig {
  std::uint8_t master_node_id = 100;                 ///< the master's heartbeat id (0x700 + id), 1..127
  std::vector<DriveConfig> drives;                   ///< 1..kMaxDrives; drive i drives joint i
  std::int64_t sync_period_us = 1000;                ///< the loop period: one SYNC per cycle(); 0x60C2 gets it too
  std::int64_t master_heartbeat_period_us = 20000;   ///< the master's heartbeat producer
  std::int64_t master_heartbeat_timeout_us = 60000;  ///< written to each drive's 0x1016 (its watch on the master)
  std::int64_t drive_heartbeat_period_us = 10000;    ///< written to each drive's 0x1017
  std::int64_t drive_heartbeat_timeout_us = 30000;   ///< the master's watch on each drive
  /// Consecutive cycles without a TPDO1 from a running drive before it is a fault (the feedback is stale).
  int pdo_timeout_cycles = 3;
  std::int16_t abort_connection_option = 2;  ///< 0x6007: 0 none, 1 fault, 2 disable voltage, 3 quick stop
  std::int16_t quick_stop_option = 2;        ///< 0x605A: 2 = quick stop ramp, then switch on disabled
  std::int16_t fault_reaction_option = 0;    ///< 0x605E: 0 = disable drive function (torque off at once)
  bool velocity_pdo = true;                  ///< TPDO2 with velocity actual 0x606C (else: none, qd from positions)
  bool torque_actual_mapped = false;         ///< TPDO2 carries torque actual 0x6077 too (needs velocity_pdo)
  /// The dead-man / enable input: a statusword bit (manufacturer-specific 8, 14 or 15, where many amplifiers can
  /// report a digital input) of drive `deadman_drive`; -1: the rig has none and reports it held (a warning).
  int deadman_drive = -1;
  int deadman_statusword_bit = 14;
  std::int64_t sdo_timeout_us = 200000;
  std::int64_t boot_timeout_us = 3000000;    ///< reset to boot-up of every drive
  std::int64_t start_timeout_us = 2000000;   ///< NMT start to every drive heard operational
  std::int64_t enable_timeout_us = 2000000;  ///< CiA 402 enable of every drive
  BusOffRecovery bus_off_recovery = BusOffRecovery::kLatch;
  /// Bus bit rate for the load check (frames per SYNC period against the bus capacity); 0: a virtual bus (vcan).
  std::int64_t bitrate = 1000000;

  /// Throws std::invalid_argument naming the key ("rig.can.<key>: ...").
  void validate() const;
  /// Worst-case bits on the bus per SYNC period (classic CAN, 11-bit ids, worst-case bit stuffing) and its share of
  /// the bus (0 when bitrate is 0). validate() rejects more than 100%.
  std::int64_t bits_per_cycle() const noexcept;
  double bus_load() const noexcept;
  /// Advice for the log (high bus load, no dead-man): empty when none.
  std::vector<std::string> warnings() const;
};

/// Latched fault bits (a bitset), per drive and for the master.
enum MasterFault : std::uint32_t {
  kMasterOk = 0,
  kHeartbeatLost = 1u << 0,    ///< a drive's heartbeat timed out
  kDriveFault = 1u << 1,       ///< a drive reports Fault / Fault reaction active, or an EMCY with an error set
  kUnexpectedBoot = 1u << 2,   ///< a drive sent a boot-up message while running (it was reset)
  kNotOperational = 1u << 3,   ///< a drive's heartbeat says it left NMT operational
  kPdoTimeout = 1u << 4,       ///< no TPDO1 from a drive for pdo_timeout_cycles
  kBusOff = 1u << 5,           ///< the CAN controller went bus-off
  kSendBlocked = 1u << 6,      ///< the send queue refused frames for too many cycles in a row
  kDisabledByDrive = 1u << 7,  ///< a running drive left Operation enabled on its own (quick stop input, STO, ...)
};
/// "heartbeat lost|drive fault" style text of a fault set into buf (for messages, not the RT path). Returns buf.
const char* describe_faults(std::uint32_t faults, char* buf, std::size_t size) noexcept;

enum class MasterPhase : std::uint8_t {
  kIdle,
  kBooting,      ///< NMT reset communication sent; waiting for every boot-up
  kConfiguring,  ///< SDO writes with read-back
  kStarting,     ///< NMT start sent; waiting for every heartbeat to say operational
  kEnabling,     ///< cyclic: CiA 402 shutdown -> switch on -> enable operation (call cycle() every period)
  kRunning,
  kFailed,  ///< the start-up failed: error() says why
};
const char* to_string(MasterPhase phase) noexcept;

/// The bus as the socket layer sees it.
enum class BusCondition : std::uint8_t { kOk, kWarning, kPassive, kBusOff };

struct DriveStatus {
  canopen::DriveFeedback feedback;  ///< last statusword, position, velocity (torque)
  canopen::DriveState state = canopen::DriveState::kUnknown;
  canopen::NmtState nmt = canopen::NmtState::kUnknown;
  std::uint16_t last_controlword = 0;
  std::int16_t last_torque_per_mille = 0;
  int cycles_since_tpdo1 = 0;
  bool fresh = false;        ///< a TPDO1 arrived since the last cycle()
  std::uint32_t faults = 0;  ///< latched MasterFault bits caused by this drive
  canopen::Emcy last_emcy;   ///< the last EMCY heard (error_code 0: none or reset)
  std::uint32_t emcy_count = 0;
  std::int64_t first_fault_us = -1;
};

struct MasterCounters {
  std::uint64_t cycles = 0, frames_in = 0, tpdo = 0, heartbeats = 0, emcy = 0, sdo = 0;
  std::uint64_t ignored = 0;       ///< frames for no configured node and no protocol object we use
  std::uint64_t malformed = 0;     ///< right id, wrong length or content
  std::uint64_t saturated = 0;     ///< torque commands clipped to the max torque
  std::uint64_t send_refused = 0;  ///< outbox frames the owner reported as not sent
  std::uint64_t recoveries = 0;
};

class Master {
 public:
  static constexpr std::size_t kOutboxCapacity = 64;

  explicit Master(const MasterConfig& config);  // validates; throws std::invalid_argument

  // ---- start-up (non-RT: may allocate; call begin, then poll() every period and on_frame() for every frame)
  void begin_startup(std::int64_t now_us);
  /// Advances the start-up; in kEnabling the caller must also call cycle() once per period (with zero torque).
  MasterPhase poll_startup(std::int64_t now_us);
  MasterPhase phase() const noexcept { return phase_; }
  /// Why the start-up failed ("node 2: 0x6060:00 read back 8, wrote 10"); empty otherwise.
  const std::string& error() const noexcept { return error_; }

  // ---- RT: every received frame, then one cycle() per period
  void on_frame(const canopen::CanFrame& frame, std::int64_t now_us) noexcept;
  void set_bus_condition(BusCondition bus, std::int64_t now_us) noexcept;
  /// Heartbeat timeouts up to now (cycle() does it too; the rig calls it after draining, so that the state it
  /// reports already knows).
  void poll_heartbeats(std::int64_t now_us) noexcept;
  /// One SYNC period: checks heartbeats and PDO freshness, then queues each drive's RPDO1 (controlword toward
  /// Operation enabled, or quick stop while faulted; target torque from motor_torque_Nm when `enable`, the drive
  /// is enabled and nothing is faulted, else 0), the SYNC and, when due, the master's heartbeat.
  void cycle(std::int64_t now_us, std::span<const double> motor_torque_Nm, bool enable) noexcept;
  /// The owner could not send `n` frames of the last outbox this cycle (busy): counted; a streak of cycles with
  /// refusals longer than `streak_limit` latches kSendBlocked.
  void report_send_refused(std::size_t n, std::uint32_t streak_limit, std::int64_t now_us) noexcept;

  // ---- outbox (frames queued by any call above, in order)
  std::span<const canopen::CanFrame> outbox() const noexcept { return {outbox_.data(), num_out_}; }
  void clear_outbox() noexcept { num_out_ = 0; }

  // ---- state
  int num_drives() const noexcept { return static_cast<int>(config_.drives.size()); }
  const DriveStatus& drive(int i) const noexcept { return drives_[static_cast<std::size_t>(i)]; }
  /// Joint angle / velocity of drive i from its last feedback (rad, rad/s).
  double joint_angle(int i) const noexcept;
  double joint_velocity(int i) const noexcept;
  bool deadman_held() const noexcept;
  std::uint32_t faults() const noexcept { return faults_; }  ///< latched, union over the drives and the bus
  std::int64_t first_fault_us() const noexcept { return first_fault_us_; }
  /// Running, nothing latched, every drive in Operation enabled with fresh feedback.
  bool ready() const noexcept;
  BusCondition bus() const noexcept { return bus_; }
  const MasterCounters& counters() const noexcept { return counters_; }
  const MasterConfig& config() const noexcept { return config_; }

 private:
  struct SdoOp {
    std::uint16_t index;
    std::uint8_t sub;
    std::uint8_t size;    // 1, 2 or 4
    std::uint32_t value;  // written (little-endian, size bytes); for a check: the expected value
    bool write;           // false: read and compare with value (masked by check_mask)
    std::uint32_t check_mask;
    const char* what;  // for messages
  };
  struct DriveRuntime {
    canopen::SdoClient sdo;
    canopen::HeartbeatConsumer heartbeat;
    canopen::PdoCodec pdo;
    canopen::JointScaling scaling;
    std::vector<SdoOp> ops;  // the start-up configuration, in order
    std::size_t next_op = 0;
    bool reading_back = false;
    std::uint8_t buf[8] = {};
    bool booted = false;
  };

  void push(const canopen::CanFrame& f) noexcept;
  void latch(int drive, std::uint32_t fault, std::int64_t now_us) noexcept;
  void fail(std::string message);
  void build_ops(int i);
  bool advance_sdo(int i, std::int64_t now_us);  // false: failed (error_ set)
  void handle_sdo_event(int i, canopen::SdoEvent e, const canopen::CanFrame& out, std::int64_t now_us);
  void try_recover(std::int64_t now_us) noexcept;
  bool all_enabled() const noexcept;

  MasterConfig config_;
  std::vector<DriveRuntime> rt_;
  std::array<DriveStatus, kMaxDrives> drives_{};
  std::array<canopen::CanFrame, kOutboxCapacity> outbox_{};
  std::size_t num_out_ = 0;
  canopen::HeartbeatProducer producer_;
  MasterPhase phase_ = MasterPhase::kIdle;
  std::int64_t phase_deadline_us_ = 0;
  std::string error_;
  std::uint32_t faults_ = 0;
  std::int64_t first_fault_us_ = -1;
  BusCondition bus_ = BusCondition::kOk;
  bool bus_was_off_ = false;
  std::uint32_t refused_streak_ = 0;
  MasterCounters counters_;
};

}  // namespace tensorhap::can
