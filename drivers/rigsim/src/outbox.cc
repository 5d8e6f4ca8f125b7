#include "tensorhap/rigsim/outbox.h"

#include <stdexcept>

namespace tensorhap::rigsim {

Outbox::Outbox(std::size_t capacity) {
  if (capacity == 0) throw std::invalid_argument("Outbox capacity must be >= 1, got 0");
  ring_.resize(capacity);
}

bool Outbox::push(const OutFrame& frame) noexcept {
  if (count_ == ring_.size()) {
    ++dropped_;
    return false;
  }
  ring_[(head_ + count_) % ring_.size()] = frame;
  ++count_;
  return true;
}

bool Outbox::pop(OutFrame& out) noexcept {
  if (count_ == 0) return false;
  out = ring_[head_];
  head_ = (head_ + 1) % ring_.size();
  --count_;
  return true;
}

}  // namespace tensorhap::rigsim
