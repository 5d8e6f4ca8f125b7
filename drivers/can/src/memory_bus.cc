#include "tensorhap/can/transport.h"

namespace tensorhap::can {

MemoryBus::Endpoint* MemoryBus::add_endpoint() {
  endpoints_.push_back(std::unique_ptr<Endpoint>(new Endpoint(this)));
  return endpoints_.back().get();
}

TxResult MemoryBus::Endpoint::send(const canopen::CanFrame& frame) noexcept {
  if (refuse_) return TxResult::kBusy;
  if (bus_->condition_ == BusCondition::kBusOff) return TxResult::kDown;
  ++sent_;
  if (bus_->record_) bus_->log_.push_back(frame);  // recording is a test aid: it may allocate
  for (auto& e : bus_->endpoints_)
    if (e.get() != this) e->deliver(frame);
  return TxResult::kSent;
}

void MemoryBus::Endpoint::deliver(const canopen::CanFrame& f) noexcept {
  if (count_ == kQueue) {
    ++dropped_;
    return;
  }
  q_[(head_ + count_) % kQueue] = f;
  ++count_;
}

bool MemoryBus::Endpoint::receive(canopen::CanFrame* out) noexcept {
  if (count_ == 0) return false;
  *out = q_[head_];
  head_ = (head_ + 1) % kQueue;
  --count_;
  return true;
}

}  // namespace tensorhap::can
