// One simulated CiA 402 amplifier on the bus (node-ID 1..127): the slave side of everything the master core in
// drivers/canopen speaks, reusing its constants, PDO layouts and frame helpers so that both agree by construction.
//
//   NMT slave      boot-up message at power-on and after reset node / reset communication; pre-operational,
//                  operational, stopped (CiA 301 7.3.2). Stopped answers only NMT (and keeps its heartbeat).
//   heartbeat      producer per 0x1017 (ms, 0 = off; first one a period after boot-up), consumer per 0x1016
//                  (up to 4 monitored nodes, monitoring starts with the first heartbeat heard). On a consumer
//                  timeout: EMCY 0x8130 and the 0x6007 reaction (0 none, 1 fault, 2 disable voltage, 3 quick stop).
//   SDO server     SdoServer over this node's object dictionary (see object_dictionary() in the .cc for the list).
//   PDO            4 RPDOs and 4 TPDOs with configurable communication (0x1400.., 0x1800..) and mapping (0x1600..,
//                  0x1A00..) parameters; defaults are the layouts of canopen/pdo.h (RPDO1 controlword + target
//                  torque; TPDO1 statusword + position; TPDO2 velocity). Synchronous RPDOs (type 0..240) are
//                  latched and applied at the next SYNC; 254/255 at once. On SYNC (operational only) the drive first
//                  sends its synchronous TPDOs (inputs sampled at the SYNC), then applies the latched RPDOs.
//   CiA 402        DriveStateMachine driven by 0x6040; torque = target 0x6071 (per mille of 0x6076), clamped to
//                  +-0x6072, only in operation enabled with 0x6061 = 10 (cyclic synchronous torque, the only mode
//                  0x6060 accepts).
//   EMCY           on faults (code in 0x603F), heartbeat loss, PDO length errors; error register 0x1001; "error
//                  reset" (0x0000) once the last error has cleared. Only sent in pre-operational and operational.
//
// Time is an argument (ns, any monotonic origin). The constructor validates and may throw; every other method is
// RT-safe: noexcept, no allocation, no blocking. Frames go out through a FrameSink the caller provides.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include "tensorhap/canopen/can_frame.h"
#include "tensorhap/canopen/cia402.h"
#include "tensorhap/canopen/heartbeat.h"
#include "tensorhap/canopen/nmt.h"
#include "tensorhap/rigsim/drive_state_machine.h"
#include "tensorhap/rigsim/outbox.h"
#include "tensorhap/rigsim/sdo_server.h"

namespace tensorhap::rigsim {

/// Power-on values (what reset node restores).
struct DriveNodeConfig {
  std::uint8_t node_id = 0;                                    ///< 1..127
  std::string device_name = "tensorhap-rigsim CiA 402 drive";  ///< 0x1008, 1..32 characters
  std::uint32_t vendor_id = 0x00000000U;                       ///< 0x1018:1 (none assigned: a simulator)
  std::uint32_t product_code = 0x00000402U;                    ///< 0x1018:2
  std::uint32_t revision = 0x00010000U;                        ///< 0x1018:3
  std::uint32_t serial = 0;                                    ///< 0x1018:4; 0: the node-ID
  std::uint16_t heartbeat_producer_ms = 0;                     ///< 0x1017
  std::uint32_t rated_torque_mNm = 100;                        ///< 0x6076, > 0
  std::uint16_t max_torque_per_mille = 1000;                   ///< 0x6072, 1..32767
  std::int16_t abort_connection_option = 1;                    ///< 0x6007, 0..3
  std::int16_t quick_stop_option = 2;                          ///< 0x605A, 0..8
  std::int16_t fault_reaction_option = 2;                      ///< 0x605E, 0..4
  std::int64_t sdo_timeout_ns = 1'000'000'000;                 ///< SDO server segment timeout, > 0
  std::int32_t standstill_counts_s = 100;                      ///< |velocity| at or below: stopped, >= 0
  /// Statusword bit (8, 14 or 15: manufacturer-specific) that mirrors the enable input (0x60FD bit 16), as
  /// amplifiers report a digital input; -1: none.
  int deadman_statusword_bit = -1;
};

/// Bit of 0x60FD that carries the hand's enable (dead-man) input.
inline constexpr std::uint32_t kDigitalInputEnable = 1U << 16;

/// Counters for tests and the log.
struct DriveNodeStats {
  std::uint32_t syncs = 0;  ///< SYNCs processed in operational
  std::uint32_t rpdos = 0;  ///< RPDOs accepted
  std::uint32_t rpdo_length_errors = 0;
  std::uint32_t tpdos = 0;       ///< TPDO frames sent
  std::uint32_t heartbeats = 0;  ///< heartbeats sent (boot-up messages not counted)
  std::uint32_t boot_ups = 0;
  std::uint32_t emcys = 0;
  std::uint32_t consumer_timeouts = 0;
  std::uint32_t nmt_commands = 0;
};

class DriveNode final : private ObjectAccess {
 public:
  static constexpr int kPdos = 4;       ///< RPDOs and TPDOs each
  static constexpr int kMaxMapped = 8;  ///< entries per PDO mapping
  static constexpr int kConsumers = 4;  ///< 0x1016 entries

  /// Throws std::invalid_argument naming the bad field.
  explicit DriveNode(const DriveNodeConfig& config);
  DriveNode(const DriveNode&) = delete;
  DriveNode& operator=(const DriveNode&) = delete;

  /// Power on (also a power cycle): every object to its power-on value, drive state machine through
  /// transition 0 and 1 to switch on disabled, boot-up message, NMT pre-operational. RT-safe.
  void power_on(std::int64_t t_ns, FrameSink& out) noexcept;
  /// Feed every frame seen on the bus (not only this node's). RT-safe.
  void on_frame(const canopen::CanFrame& frame, std::int64_t t_ns, FrameSink& out) noexcept;
  /// Timers: heartbeat production, consumer timeouts, SDO timeout, the drive's automatic transitions, event-
  /// timer TPDOs. Call at least at next_event_ns(). RT-safe.
  void poll(std::int64_t t_ns, FrameSink& out) noexcept;
  /// The earliest time poll() has something to do (INT64_MAX: nothing scheduled).
  std::int64_t next_event_ns() const noexcept;

  /// The motor's state, sampled by the next SYNC's TPDOs (position 0x6064 counts, velocity 0x606C counts/s).
  void set_feedback(std::int32_t position_counts, std::int32_t velocity_counts_s) noexcept;
  /// Digital inputs 0x60FD (bit 16: the simulated dead-man / enable input).
  void set_digital_inputs(std::uint32_t bits) noexcept { digital_inputs_ = bits; }
  /// The torque the drive produces now, per mille of 0x6076: the target clamped to +-0x6072 in operation
  /// enabled with mode 10, else 0.
  std::int16_t torque_per_mille() const noexcept;
  /// The same in N m at the motor (per mille * 0x6076 mN m).
  double motor_torque_Nm() const noexcept { return torque_per_mille() * 1e-6 * rated_torque_mNm_; }

  // ---- Fault injection (RT-safe; t is the current time).
  /// Drive fault: fault reaction, 0x603F = code, EMCY. persistent: fault reset fails until clear_fault().
  void force_fault(std::uint16_t code, bool persistent, std::int64_t t_ns, FrameSink& out) noexcept;
  void clear_fault() noexcept { fsm_.clear_fault_cause(); }
  /// Sends an EMCY as given (no state change), if NMT allows EMCY.
  void send_emcy(std::uint16_t code, std::uint8_t error_register, FrameSink& out) noexcept;
  /// Suppresses (true) or resumes heartbeat production; the schedule keeps running.
  void suppress_heartbeat(bool suppressed) noexcept { heartbeat_suppressed_ = suppressed; }

  // ---- State, for tests and the log.
  std::uint8_t node_id() const noexcept { return config_.node_id; }
  canopen::NmtState nmt_state() const noexcept { return nmt_; }
  canopen::DriveState drive_state() const noexcept { return fsm_.state(); }
  const DriveStateMachine& state_machine() const noexcept { return fsm_; }
  std::uint16_t statusword() const noexcept;
  std::uint16_t controlword() const noexcept { return controlword_; }
  std::int16_t target_torque_per_mille() const noexcept { return target_torque_; }
  std::int8_t mode_display() const noexcept { return mode_display_; }
  std::uint8_t error_register() const noexcept;
  std::uint16_t error_code() const noexcept { return error_code_; }
  std::uint16_t heartbeat_producer_ms() const noexcept { return heartbeat_ms_; }
  std::int64_t next_heartbeat_ns() const noexcept { return next_heartbeat_ns_; }
  const SdoServer& sdo_server() const noexcept { return sdo_; }
  const DriveNodeStats& stats() const noexcept { return stats_; }
  const DriveNodeConfig& config() const noexcept { return config_; }

 private:
  enum class Access : std::uint8_t { kRo, kRw };
  enum class Pdo : std::uint8_t { kNo, kRx, kTx };  // which PDO direction may map the object
  struct Entry {
    std::uint16_t index;
    std::uint8_t sub;
    std::uint8_t size;  // bytes; strings: capacity
    Access access;
    Pdo pdo;
    void* data;
    std::uint8_t* length;  // strings only: current length
  };
  struct PdoComm {
    std::uint32_t cob_id = 0;
    std::uint8_t type = 1;
    std::uint16_t inhibit_100us = 0;
    std::uint16_t event_timer_ms = 0;
  };
  struct PdoMapping {
    std::uint8_t count = 0;
    std::array<std::uint32_t, kMaxMapped> entry{};
    std::array<const Entry*, kMaxMapped> resolved{};  // valid for [0, count)
    std::uint8_t bytes = 0;                           // total length of the mapped objects
  };

  // ObjectAccess (the SDO server's view).
  std::uint32_t sdo_read(std::uint16_t index, std::uint8_t sub, std::uint8_t* out, std::size_t capacity,
                         std::size_t& n) noexcept override;
  std::uint32_t sdo_check_download(std::uint16_t index, std::uint8_t sub, std::size_t n) noexcept override;
  std::uint32_t sdo_write(std::uint16_t index, std::uint8_t sub, const std::uint8_t* data,
                          std::size_t n) noexcept override;

  void build_dictionary();
  void reset_application() noexcept;
  void reset_communication() noexcept;
  void boot_up(std::int64_t t_ns, FrameSink& out) noexcept;
  const Entry* find(std::uint16_t index, std::uint8_t sub, std::uint32_t& abort_code) const noexcept;
  std::uint32_t validate_and_apply(const Entry& e, const std::uint8_t* data, std::size_t n) noexcept;
  std::uint32_t resolve_mapping(PdoMapping& m, std::uint8_t count, Pdo direction) const noexcept;
  void on_nmt(const canopen::CanFrame& f, std::int64_t t_ns, FrameSink& out) noexcept;
  void on_sync(std::int64_t t_ns, FrameSink& out) noexcept;
  void on_rpdo(int n, const canopen::CanFrame& f, std::int64_t t_ns, FrameSink& out) noexcept;
  void apply_rpdo(int n, std::int64_t t_ns, FrameSink& out) noexcept;
  void send_tpdo(int n, FrameSink& out) noexcept;
  void apply_controlword(std::int64_t t_ns, FrameSink& out) noexcept;
  void after_transition(int transition, FrameSink& out) noexcept;
  void communication_lost(std::int64_t t_ns, FrameSink& out) noexcept;
  void emit_emcy(std::uint16_t code, FrameSink& out) noexcept;
  bool emcy_allowed() const noexcept;
  void update_inputs() noexcept;

  DriveNodeConfig config_;
  SdoServer sdo_;
  DriveStateMachine fsm_;
  std::array<Entry, 160> entries_{};
  std::size_t entry_count_ = 0;
  std::int64_t now_ns_ = 0;
  FrameSink* sink_ = nullptr;  // during on_frame() / poll(): where SDO-triggered frames go
  canopen::NmtState nmt_ = canopen::NmtState::kUnknown;
  bool powered_ = false;
  DriveNodeStats stats_;

  // ---- Object values (the dictionary's storage).
  std::uint32_t device_type_ = 0;
  std::uint8_t error_register_value_ = 0;  // refreshed before reads
  std::uint8_t name_len_ = 0;
  std::uint8_t name_[32] = {};
  std::uint8_t note_len_ = 0;
  std::uint8_t note_[32] = {};  // 0x2000: a writable string (segmented download target)
  std::uint32_t emcy_cob_id_ = 0;
  std::uint8_t consumer_count_ = kConsumers;
  std::array<std::uint32_t, kConsumers> consumer_entry_{};
  std::uint16_t heartbeat_ms_ = 0;
  std::uint8_t identity_count_ = 4;
  std::array<std::uint32_t, 4> identity_{};
  std::uint8_t rpdo_comm_count_ = 2;
  std::uint8_t tpdo_comm_count_ = 5;
  std::array<PdoComm, kPdos> rpdo_comm_{};
  std::array<PdoComm, kPdos> tpdo_comm_{};
  std::array<PdoMapping, kPdos> rpdo_map_{};
  std::array<PdoMapping, kPdos> tpdo_map_{};
  std::int16_t abort_connection_option_ = 0;
  std::int16_t quick_stop_option_ = 0;
  std::int16_t fault_reaction_option_ = 0;
  std::uint16_t error_code_ = 0;  // 0x603F
  std::uint16_t controlword_ = 0;
  std::uint16_t statusword_value_ = 0;  // refreshed before reads / TPDOs
  std::int8_t mode_ = 0;
  std::int8_t mode_display_ = 0;
  std::int32_t position_ = 0;
  std::int32_t velocity_ = 0;
  std::int16_t target_torque_ = 0;
  std::uint16_t max_torque_ = 0;
  std::uint32_t rated_torque_mNm_ = 0;
  std::int16_t torque_actual_ = 0;
  std::uint8_t interpolation_count_ = 2;
  std::uint8_t interpolation_value_ = 1;
  std::int8_t interpolation_index_ = -3;
  std::uint32_t digital_inputs_ = 0;
  std::uint32_t supported_modes_ = 1U << 9;  // 0x6502 bit 9: cyclic synchronous torque

  // ---- Run-time state.
  std::int64_t next_heartbeat_ns_ = 0;
  bool heartbeat_suppressed_ = false;
  std::array<std::optional<canopen::HeartbeatConsumer>, kConsumers> consumers_{};
  bool heartbeat_error_ = false;  // a consumer timed out and has not recovered
  bool device_error_ = false;     // a drive fault is latched (until fault reset)
  std::array<std::array<std::uint8_t, 8>, kPdos> rpdo_latch_{};
  std::array<bool, kPdos> rpdo_pending_{};
  std::array<std::uint8_t, kPdos> tpdo_sync_count_{};
  std::array<std::int64_t, kPdos> tpdo_event_due_ns_{};
};

}  // namespace tensorhap::rigsim
