// The can rig's SocketCAN transport: a CanSocket with kernel filters for exactly the objects the master listens to
// (each drive's TPDO1/TPDO2, EMCY, SDO response and heartbeat), error frames on. Bus state: warning and passive pass
// through; bus-off stays bus-off until the controller restarts, then the restart is acknowledged (the master
// decides what a restart means: latch or recover).
#include <linux/can.h>
#include <poll.h>

#include <memory>
#include <stdexcept>

#include "tensorhap/can/can_rig.h"
#include "tensorhap/canopen/object_dictionary.h"
#include "tensorhap/socketcan/can_socket.h"

namespace tensorhap::can {
namespace {

class SocketCanTransport : public Transport {
 public:
  explicit SocketCanTransport(const socketcan::SocketConfig& c) : socket_(c) {}

  TxResult send(const canopen::CanFrame& f) noexcept override {
    switch (socket_.send(f)) {
      case socketcan::SendResult::kSent:
        return TxResult::kSent;
      case socketcan::SendResult::kBusy:
        return TxResult::kBusy;
      case socketcan::SendResult::kDown:
        return TxResult::kDown;
      default:
        return TxResult::kError;
    }
  }

  bool receive(canopen::CanFrame* out) noexcept override {
    // Error frames are consumed here (they have updated the bus state); give the caller the next data frame.
    for (int n = 0; n < 16; ++n) {
      socketcan::RxFrame rx;
      const socketcan::ReceiveResult r = socket_.receive(&rx);
      if (r == socketcan::ReceiveResult::kFrame) {
        *out = rx.frame;
        return true;
      }
      if (r != socketcan::ReceiveResult::kErrorFrame) return false;
    }
    return false;
  }

  BusCondition bus() noexcept override {
    switch (socket_.bus_state()) {
      case socketcan::BusState::kWarning:
        return BusCondition::kWarning;
      case socketcan::BusState::kPassive:
        return BusCondition::kPassive;
      case socketcan::BusState::kBusOff:
        return BusCondition::kBusOff;
      case socketcan::BusState::kRestarted:
        socket_.acknowledge_restart();
        return BusCondition::kOk;
      default:
        return BusCondition::kOk;
    }
  }

  void wait(std::int64_t timeout_us) override {
    pollfd p{socket_.fd(), POLLIN, 0};
    ::poll(&p, 1, static_cast<int>((timeout_us + 999) / 1000));
  }

  const char* name() const noexcept override { return "socketcan"; }

 private:
  socketcan::CanSocket socket_;
};

}  // namespace

std::unique_ptr<Transport> make_socketcan_transport(const CanRigConfig& config) {
  socketcan::SocketConfig sc;
  sc.interface = config.interface;
  sc.error_frames = true;
  sc.fd = config.fd;
  sc.busy_fault_streak = config.send_busy_fault_streak;
  namespace cob = canopen::cob;
  for (const DriveConfig& d : config.master.drives) {
    for (std::uint32_t id : {cob::tpdo(1, d.node_id), cob::tpdo(2, d.node_id), cob::emcy(d.node_id),
                             cob::kSdoTxBase + d.node_id, cob::kHeartbeatBase + d.node_id})
      sc.filters.push_back({id, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG});  // data frames, 11-bit only
  }
  try {
    return std::make_unique<SocketCanTransport>(sc);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("can rig: ") + e.what());
  }
}

}  // namespace tensorhap::can
