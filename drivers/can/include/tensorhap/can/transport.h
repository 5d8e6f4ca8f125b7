// What the CAN rig needs from a CAN bus, so that the same code runs on SocketCAN (a real adapter or vcan) and on an
// in-memory bus (in-process tests and the in-process CAN rig simulation). send() and receive() are the RT path:
// noexcept, non-blocking, no allocation. wait() is for the start-up only.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "tensorhap/can/master.h"
#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::can {

enum class TxResult : std::uint8_t {
  kSent,
  kBusy,   ///< the queue is full (EAGAIN / ENOBUFS): try again next cycle
  kDown,   ///< the interface is down
  kError,  ///< anything else (counted)
};

class Transport {
 public:
  virtual ~Transport() = default;
  virtual TxResult send(const canopen::CanFrame& frame) noexcept = 0;
  /// The next received data frame, if any (error frames are consumed inside and show in bus()).
  virtual bool receive(canopen::CanFrame* out) noexcept = 0;
  /// The bus condition now (a restart after bus-off is acknowledged by reading it: kOk again).
  virtual BusCondition bus() noexcept = 0;
  /// Non-RT: blocks until a frame may be ready or timeout_us passed.
  virtual void wait(std::int64_t timeout_us) = 0;
  virtual const char* name() const noexcept = 0;
};

/// A transport that forwards to one it does not own (a MemoryBus endpoint, say), for owners that take a
/// unique_ptr<Transport> while the bus keeps the endpoint.
class TransportRef : public Transport {
 public:
  explicit TransportRef(Transport& t) noexcept : t_(t) {}
  TxResult send(const canopen::CanFrame& frame) noexcept override { return t_.send(frame); }
  bool receive(canopen::CanFrame* out) noexcept override { return t_.receive(out); }
  BusCondition bus() noexcept override { return t_.bus(); }
  void wait(std::int64_t timeout_us) override { t_.wait(timeout_us); }
  const char* name() const noexcept override { return t_.name(); }

 private:
  Transport& t_;
};

/// An in-memory CAN bus: every frame an endpoint sends reaches every other endpoint's queue, in order (a broadcast
/// medium, like CAN). Single-threaded: the test or the in-process simulation drives every endpoint in turn.
class MemoryBus {
 public:
  static constexpr std::size_t kQueue = 1024;  ///< per endpoint; a full queue drops (counted), like a socket buffer

  class Endpoint : public Transport {
   public:
    TxResult send(const canopen::CanFrame& frame) noexcept override;
    bool receive(canopen::CanFrame* out) noexcept override;
    BusCondition bus() noexcept override { return bus_->condition_; }
    void wait(std::int64_t) override {}
    const char* name() const noexcept override { return "memory"; }
    std::size_t pending() const noexcept { return count_; }
    std::uint64_t dropped() const noexcept { return dropped_; }
    std::uint64_t sent() const noexcept { return sent_; }

   private:
    friend class MemoryBus;
    explicit Endpoint(MemoryBus* bus) : bus_(bus) {}
    void deliver(const canopen::CanFrame& f) noexcept;
    MemoryBus* bus_;
    std::array<canopen::CanFrame, kQueue> q_{};
    std::size_t head_ = 0, count_ = 0;
    std::uint64_t dropped_ = 0, sent_ = 0;
    bool refuse_ = false;
  };

  /// A new endpoint (owned by the bus; the pointer stays valid for the bus's lifetime).
  Endpoint* add_endpoint();
  /// Fault injection: the bus state every endpoint reports, and an endpoint whose sends are refused (kBusy).
  void set_condition(BusCondition c) noexcept { condition_ = c; }
  void set_refuse(Endpoint* e, bool refuse) noexcept { e->refuse_ = refuse; }
  /// Every frame any endpoint sent, in order (for assertions); off by default.
  void record(bool on) { record_ = on; }
  const std::vector<canopen::CanFrame>& log() const noexcept { return log_; }

 private:
  std::vector<std::unique_ptr<Endpoint>> endpoints_;
  BusCondition condition_ = BusCondition::kOk;
  bool record_ = false;
  std::vector<canopen::CanFrame> log_;
};

}  // namespace tensorhap::can
