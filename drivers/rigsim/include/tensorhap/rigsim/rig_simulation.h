// The simulated rig on the far side of the bus: one DriveNode per joint (default 3) driving drivers/sim's SimRig
// (the same dynamics and scripted hand as the in-process sim rig), plus the scheduled faults of a fault script.
//
//   encoder   0x6064 = JointScaling::counts(q) of the true joint angle (the inverse of the master's angle_rad:
//             direction, offset, counts per motor rev * gear); 0x606C from the sim's drive-like velocity estimate,
//             in counts/s the same way.
//   torque    a drive's torque (per mille * 0x6076, only in operation enabled, clamped to 0x6072) is a motor
//             torque in the drive's sense; the joint gets direction * gear * that (JointScaling's convention) and
//             SimRig receives the device transmission's motor torque for it.
//   dead-man  the hand's enable input is bit 16 of every node's digital inputs 0x60FD (mappable), and the
//             statusword bit DriveNodeConfig::deadman_statusword_bit where one is configured.
//
// Transport-agnostic and deterministic: frames in through on_frame(frame, t_ns), frames out through outbox(), time
// is an argument. The constructor and start() may allocate and throw; on_frame(), poll() and the accessors are
// RT-safe (noexcept, no allocation). Physics advances lazily to each call's t_ns in the sim's fixed substeps.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "tensorhap/canopen/joint_scaling.h"
#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rigsim/drive_node.h"
#include "tensorhap/rigsim/fault_script.h"
#include "tensorhap/rigsim/outbox.h"

namespace tensorhap::rigsim {

struct RigSimulationConfig {
  /// One node per joint, joint i <-> nodes[i]; 1..3 nodes with distinct ids. Joints without a node get no torque.
  std::vector<DriveNodeConfig> nodes;
  /// Encoder and torque scaling per joint (counts per motor rev, gear, direction, offset; rated torque and the
  /// limit are the drives' 0x6076 / 0x6072 and are not read from here).
  std::array<canopen::JointScalingConfig, rt::kJoints> joints{};
  std::size_t outbox_capacity = 1024;  ///< frames; overflow is counted, frames lost
  std::size_t delay_capacity = 1024;   ///< TPDOs held back by pdo-delay
  std::vector<FaultEvent> faults;      ///< any order; nodes must be among `nodes`
};

/// Three nodes 1, 2, 3 on the phantom defaults (4000 counts per motor rev, the device's gears and directions).
RigSimulationConfig default_rig_simulation_config(const rt::Device& device);

class RigSimulation {
 public:
  /// `device` must outlive the simulation. Throws std::invalid_argument (config, the SimRig's or a fault's).
  RigSimulation(const rt::Device& device, drivers::SimRigConfig sim, RigSimulationConfig config);
  RigSimulation(const RigSimulation&) = delete;
  RigSimulation& operator=(const RigSimulation&) = delete;

  /// Power on at t_ns: the sim starts, every node sends its boot-up message. Fault times count from here.
  void start(std::int64_t t_ns);
  /// A frame from the bus (the master's, or anyone's). RT-safe.
  void on_frame(const canopen::CanFrame& frame, std::int64_t t_ns) noexcept;
  /// Timers and due faults. Call at least at next_event_ns(), and regularly (the physics and the hand run on
  /// regardless). RT-safe.
  void poll(std::int64_t t_ns) noexcept;
  /// The earliest time poll() has something to do (INT64_MAX: nothing scheduled).
  std::int64_t next_event_ns() const noexcept;

  /// Frames to send, oldest first. Drain after every on_frame() / poll().
  Outbox& outbox() noexcept { return outbox_; }
  /// A `die` fault came due: the program should kill itself now.
  bool die_requested() const noexcept { return die_; }
  /// Faults applied so far (index into faults()); for logs.
  std::size_t faults_applied() const noexcept { return next_fault_; }
  const std::vector<FaultEvent>& faults() const noexcept { return config_.faults; }
  std::uint64_t tpdos_dropped() const noexcept { return tpdos_dropped_; }
  std::uint64_t rpdos_dropped() const noexcept { return rpdos_dropped_; }
  std::uint64_t tpdos_delayed() const noexcept { return tpdos_delayed_; }

  std::size_t node_count() const noexcept { return nodes_.size(); }
  DriveNode& node(std::size_t i) noexcept { return *nodes_[i]; }
  const DriveNode& node(std::size_t i) const noexcept { return *nodes_[i]; }
  /// The node with this id, or null.
  DriveNode* find_node(std::uint8_t id) noexcept;
  drivers::SimRig& sim() noexcept { return sim_; }
  const drivers::SimRig& sim() const noexcept { return sim_; }
  const canopen::JointScaling& scaling(std::size_t joint) const noexcept { return scaling_[joint]; }
  /// The motor torques last given to the sim (device motor space, N m).
  const rt::Vec3& commanded_motor_torque_Nm() const noexcept { return command_.motor_torque; }

 private:
  // Per node: the sink its frames go through (drop / delay windows) and the fault windows.
  class NodeSink final : public FrameSink {
   public:
    bool push(const OutFrame& frame) noexcept override;
    RigSimulation* sim = nullptr;
    std::uint8_t node = 0;
    std::int64_t drop_tx_until_ns = 0;
    std::int64_t drop_rx_until_ns = 0;
    std::int64_t delay_until_ns = 0;
    std::int64_t delay_ns = 0;
    std::int64_t heartbeat_stop_until_ns = 0;
    std::int64_t fault_cause_until_ns = 0;
    bool heartbeat_stopped = false;
    bool fault_cause = false;
  };
  struct Delayed {
    std::int64_t release_ns;
    OutFrame frame;
  };

  void advance(std::int64_t t_ns) noexcept;
  void write_torques(std::int64_t t_ns) noexcept;
  void apply_fault(const FaultEvent& e, std::int64_t t_ns) noexcept;
  void expire_windows(std::int64_t t_ns) noexcept;
  void release_delayed(std::int64_t t_ns) noexcept;
  void garbage(const FaultEvent& e) noexcept;
  std::int64_t fault_time_ns(const FaultEvent& e) const noexcept;
  static std::int64_t window_end(std::int64_t t_ns, double duration_s) noexcept;

  const rt::Device& device_;
  RigSimulationConfig config_;
  drivers::SimRig sim_;
  std::vector<canopen::JointScaling> scaling_;
  std::vector<std::unique_ptr<DriveNode>> nodes_;
  std::vector<NodeSink> sinks_;
  Outbox outbox_;
  std::vector<Delayed> delayed_;  // FIFO ring, capacity fixed at construction
  std::size_t delayed_head_ = 0;
  std::size_t delayed_count_ = 0;
  std::int64_t now_ns_ = 0;
  std::int64_t start_ns_ = 0;
  bool started_ = false;
  bool die_ = false;
  std::size_t next_fault_ = 0;
  rt::RigState state_;
  rt::RigCommand command_;
  std::uint64_t tpdos_dropped_ = 0;
  std::uint64_t rpdos_dropped_ = 0;
  std::uint64_t tpdos_delayed_ = 0;
};

}  // namespace tensorhap::rigsim
