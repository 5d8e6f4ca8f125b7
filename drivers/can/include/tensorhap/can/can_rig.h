// The `can` rig: the loop's Rig interface over a CANopen bus of CiA 402 torque amplifiers, one per joint.
// start() runs the master's start-up sequence to the end (NMT reset, SDO configuration with read-back, NMT start,
// CiA 402 enable) with its own clock, blocking, and throws with the reason when it fails. Then read() drains the
// received frames into the master and reports the joint state; write() queues the RPDOs, the SYNC and the
// master's heartbeat and sends them, never blocking (a full queue is counted; a streak of them is a fault).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "tensorhap/can/master.h"
#include "tensorhap/can/transport.h"
#include "tensorhap/rt/rig.h"

namespace tensorhap::can {

struct CanRigConfig {
  MasterConfig master;              ///< drives 0, 1, 2 are joints 0, 1, 2
  std::string interface = "vcan0";  ///< for SocketCAN (make_socketcan_transport)
  /// Open the socket for CAN FD (CAN_RAW_FD_FRAMES; the interface must have the FD MTU). The master still sends
  /// classic frames, which an FD bus carries unchanged: the CiA 402 objects it exchanges fit 8 bytes.
  bool fd = false;
  std::uint32_t send_busy_fault_streak = 10;  ///< cycles in a row with refused frames before kSendBlocked
  int max_frames_per_read = 64;  ///< frames read() takes per tick at most (the rest wait for the next tick)
  /// Without the velocity PDO, qd is the positions' finite difference through a first-order filter at this cut-off.
  double velocity_filter_hz = 100.0;
  void validate() const;  ///< master.validate() and the rest; throws std::invalid_argument
};

class CanRig : public rt::Rig {
 public:
  /// The transport is the rig's from now on. Throws std::invalid_argument on a bad config.
  CanRig(const CanRigConfig& config, std::unique_ptr<Transport> transport);

  /// Runs the whole start-up on CLOCK_MONOTONIC (blocking, up to the configured timeouts); throws
  /// std::runtime_error("can rig (vcan0): node 2: ...") when it fails.
  void start(std::int64_t t_ns) override;
  bool read(std::int64_t t_ns, rt::RigState* state) noexcept override;
  bool write(std::int64_t t_ns, const rt::RigCommand& cmd) noexcept override;
  /// Zero torque and disable voltage to every drive, then NMT pre-operational (best effort, non-RT).
  void stop() noexcept override;
  const char* name() const noexcept override { return "can"; }
  /// "phase running; faults heartbeat lost (node 2, 1.234 s after start); frames in 12345 (...)".
  std::string report() const override;

  const Master& master() const noexcept { return master_; }
  Transport& transport() noexcept { return *transport_; }

  /// For tests that drive the start-up themselves with synthetic time (an in-memory bus and simulated drives on
  /// the same thread): one start-up step at now_us; returns the phase. start() is a loop over this.
  MasterPhase startup_step(std::int64_t now_us);
  void begin_startup(std::int64_t now_us);

  /// Everything but the transport, for a replay that tries a tick more than once (tests/hil/can_replay.cc). Not RT.
  struct Snapshot {
    Master master;
    std::int64_t next_cycle_us, started_us, t_last_us;
    double q_last[rt::kJoints], qd_filt[rt::kJoints];
  };
  Snapshot snapshot() const;
  void restore(const Snapshot& s);

 private:
  void flush(std::int64_t now_us) noexcept;
  void drain(std::int64_t now_us, int max_frames) noexcept;

  CanRigConfig config_;
  std::unique_ptr<Transport> transport_;
  Master master_;
  std::int64_t next_cycle_us_ = 0;
  std::int64_t started_us_ = 0;
  // Velocity from positions (no velocity PDO).
  double q_last_[rt::kJoints] = {};
  double qd_filt_[rt::kJoints] = {};
  std::int64_t t_last_us_ = -1;
};

/// A SocketCAN transport on `interface` with kernel filters for exactly the configured nodes' objects and error
/// frames on. Throws std::runtime_error naming the interface when the socket cannot be set up (no AF_CAN, no such
/// interface). Only in builds with the SocketCAN layer.
std::unique_ptr<Transport> make_socketcan_transport(const CanRigConfig& config);

}  // namespace tensorhap::can
