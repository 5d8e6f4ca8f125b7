// Heartbeat consumer (one per monitored node) and producer (the master's own heartbeat), CiA 301 7.2.8.3.2.
// Time is an argument (microseconds, any monotonic origin); nothing here reads a clock. The constructors validate
// their config and may throw; every other method is RT-safe: noexcept, no allocation, no blocking.
#pragma once

#include <cstdint>

#include "tensorhap/canopen/can_frame.h"
#include "tensorhap/canopen/nmt.h"

namespace tensorhap::canopen {

struct HeartbeatConsumerConfig {
  std::uint8_t node_id = 0;  ///< the monitored node, 1..127
  /// Consumer time: a heartbeat later than this after the previous one is a timeout. > 0 and at most 65535 ms
  /// (the width of the 0x1016 entry).
  std::int64_t consumer_time_us = 0;
};

enum class HeartbeatEvent : std::uint8_t {
  kNone,          ///< nothing new (also: frame for another node or not a heartbeat)
  kFirst,         ///< first heartbeat since construction / reset(): monitoring is now active
  kStateChanged,  ///< a heartbeat with a different NMT state than the previous one
  kBootUp,        ///< a boot-up message: the node (re)started, whatever it was doing before
  kRecovered,     ///< a heartbeat after a timeout
  kTimeout,       ///< reported once per silence, by poll()
  kMalformed,     ///< this node's heartbeat id, but bad length or state byte (counted, otherwise ignored)
};

/// When one heartbeat fits several events, the first of kBootUp, kRecovered, kFirst, kStateChanged is returned.
/// Monitoring starts with the first heartbeat, as CiA 301 specifies: a node never heard from does not time out
/// here (the start-up sequence has its own deadline). A heartbeat that arrives exactly consumer_time_us after
/// the previous one is in time; one microsecond later is a timeout.
class HeartbeatConsumer {
 public:
  /// Throws std::invalid_argument naming the bad field.
  explicit HeartbeatConsumer(const HeartbeatConsumerConfig& config);

  /// Forgets everything heard (state kUnknown, monitoring off). RT-safe.
  void reset() noexcept;
  /// Feed every received frame (others are ignored cheaply). RT-safe.
  HeartbeatEvent on_frame(const CanFrame& frame, std::int64_t now_us) noexcept;
  /// Call every tick; returns kTimeout once when the node falls silent. RT-safe.
  HeartbeatEvent poll(std::int64_t now_us) noexcept;

  NmtState state() const noexcept { return state_; }  ///< last state heard, kUnknown before the first
  bool active() const noexcept { return active_; }    ///< a heartbeat has been heard since reset()
  bool timed_out() const noexcept { return timed_out_; }
  std::int64_t last_heartbeat_us() const noexcept { return last_us_; }
  std::uint32_t timeout_count() const noexcept { return timeouts_; }
  std::uint32_t malformed_count() const noexcept { return malformed_; }
  const HeartbeatConsumerConfig& config() const noexcept { return config_; }

 private:
  HeartbeatConsumerConfig config_;
  NmtState state_ = NmtState::kUnknown;
  bool active_ = false;
  bool timed_out_ = false;
  std::int64_t last_us_ = 0;
  std::uint32_t timeouts_ = 0;
  std::uint32_t malformed_ = 0;
};

struct HeartbeatProducerConfig {
  std::uint8_t node_id = 0;    ///< the master's own node-ID, 1..127
  std::int64_t period_us = 0;  ///< producer heartbeat time, > 0 and at most 65535 ms (0x1017 is u16 ms)
};

/// Says when the next heartbeat is due and builds it. The schedule is drift-free (next = previous due + period);
/// after a stall longer than a period it restarts from now instead of sending a burst.
class HeartbeatProducer {
 public:
  /// Throws std::invalid_argument naming the bad field.
  explicit HeartbeatProducer(const HeartbeatProducerConfig& config);

  /// Makes the first heartbeat due at now_us. RT-safe.
  void start(std::int64_t now_us) noexcept;
  /// Whether a heartbeat is due at now_us (false before start()). RT-safe.
  bool due(std::int64_t now_us) const noexcept { return started_ && now_us >= next_due_us_; }
  std::int64_t next_due_us() const noexcept { return next_due_us_; }
  /// If a heartbeat is due: fills out with it (state must not be kUnknown, else nothing is sent), schedules the
  /// next one and returns true. RT-safe.
  bool poll(std::int64_t now_us, NmtState state, CanFrame& out) noexcept;

 private:
  HeartbeatProducerConfig config_;
  bool started_ = false;
  std::int64_t next_due_us_ = 0;
};

}  // namespace tensorhap::canopen
