#include "tensorhap/canopen/heartbeat.h"

#include <stdexcept>
#include <string>

#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::canopen {
namespace {

constexpr std::int64_t kMaxHeartbeatUs = 65535LL * 1000;  // u16 milliseconds in 0x1016 / 0x1017

void check_node(std::uint8_t node, const char* what) {
  if (!cob::valid_node_id(node))
    throw std::invalid_argument(std::string(what) + ".node_id must be 1..127, got " + std::to_string(node));
}

void check_time(std::int64_t t_us, const char* what) {
  if (t_us <= 0 || t_us > kMaxHeartbeatUs)
    throw std::invalid_argument(std::string(what) + " must be in (0, 65535000] us, got " + std::to_string(t_us));
}

}  // namespace

HeartbeatConsumer::HeartbeatConsumer(const HeartbeatConsumerConfig& config) : config_(config) {
  check_node(config.node_id, "HeartbeatConsumerConfig");
  check_time(config.consumer_time_us, "HeartbeatConsumerConfig.consumer_time_us");
}

void HeartbeatConsumer::reset() noexcept {
  state_ = NmtState::kUnknown;
  active_ = false;
  timed_out_ = false;
  last_us_ = 0;
}

HeartbeatEvent HeartbeatConsumer::on_frame(const CanFrame& frame, std::int64_t now_us) noexcept {
  if (frame.id != cob::heartbeat(config_.node_id)) return HeartbeatEvent::kNone;
  Heartbeat hb;
  if (decode_heartbeat(frame, hb) != NmtResult::kOk) {
    ++malformed_;
    return HeartbeatEvent::kMalformed;
  }
  const bool was_active = active_;
  const bool was_timed_out = timed_out_;
  const NmtState previous = state_;
  state_ = hb.state;
  active_ = true;
  timed_out_ = false;
  last_us_ = now_us;
  if (hb.state == NmtState::kBootUp) return HeartbeatEvent::kBootUp;
  if (was_timed_out) return HeartbeatEvent::kRecovered;
  if (!was_active) return HeartbeatEvent::kFirst;
  if (previous != hb.state) return HeartbeatEvent::kStateChanged;
  return HeartbeatEvent::kNone;
}

HeartbeatEvent HeartbeatConsumer::poll(std::int64_t now_us) noexcept {
  if (!active_ || timed_out_) return HeartbeatEvent::kNone;
  // A clock that steps back yields a negative age: never a timeout.
  if (now_us - last_us_ > config_.consumer_time_us) {
    timed_out_ = true;
    ++timeouts_;
    return HeartbeatEvent::kTimeout;
  }
  return HeartbeatEvent::kNone;
}

HeartbeatProducer::HeartbeatProducer(const HeartbeatProducerConfig& config) : config_(config) {
  check_node(config.node_id, "HeartbeatProducerConfig");
  check_time(config.period_us, "HeartbeatProducerConfig.period_us");
}

void HeartbeatProducer::start(std::int64_t now_us) noexcept {
  started_ = true;
  next_due_us_ = now_us;
}

bool HeartbeatProducer::poll(std::int64_t now_us, NmtState state, CanFrame& out) noexcept {
  if (!due(now_us)) return false;
  if (make_heartbeat_frame(config_.node_id, state, out) != NmtResult::kOk) return false;
  next_due_us_ += config_.period_us;
  if (next_due_us_ <= now_us) next_due_us_ = now_us + config_.period_us;  // stalled: no burst
  return true;
}

}  // namespace tensorhap::canopen
