// A CAN_RAW socket on one interface for the CANopen master: set up once (may allocate, throws), then used every
// tick through send() and receive(), which are the real-time methods: noexcept, no allocation, and only
// non-blocking system calls (MSG_DONTWAIT). Error frames feed a BusStateMachine; drops, busy sends and ignored
// frames are counted. Linux only; on a kernel without SocketCAN the constructor throws.
#pragma once

#include <cstdint>

#include "tensorhap/canopen/can_frame.h"
#include "tensorhap/socketcan/bus_state.h"
#include "tensorhap/socketcan/error_frame.h"
#include "tensorhap/socketcan/results.h"
#include "tensorhap/socketcan/socket_config.h"
#include "tensorhap/socketcan/socket_counters.h"

namespace tensorhap::socketcan {

struct RxFrame {
  canopen::CanFrame frame{};      ///< kFrame: the 11-bit data frame; kErrorFrame: id = error classes, 8 data bytes
  std::int64_t kernel_ts_ns = 0;  ///< SO_TIMESTAMPNS: when the kernel received it, CLOCK_REALTIME; 0 if missing
  std::uint32_t raw_id = 0;       ///< the kernel's can_id with its flags (CAN_ERR_FLAG for error frames)
  bool own = false;               ///< this socket sent it (only with SocketConfig::receive_own; MSG_CONFIRM)
};

class CanSocket {
 public:
  /// Opens, configures and binds the socket: validate(config) (throws std::invalid_argument), then
  /// socket(PF_CAN), SIOCGIFINDEX / SIOCGIFFLAGS / SIOCGIFMTU, CAN_RAW_FILTER, CAN_RAW_ERR_FILTER,
  /// CAN_RAW_RECV_OWN_MSGS, CAN_RAW_FD_FRAMES, SO_RCVBUF, SO_TIMESTAMPNS, SO_RXQ_OVFL, bind. A failing call throws
  /// std::runtime_error with one line naming the interface, the call and errno, e.g.
  /// "socketcan: vcan0: socket(PF_CAN, SOCK_RAW, CAN_RAW): Address family not supported by protocol
  /// (EAFNOSUPPORT: this kernel has no SocketCAN)". Also throws when the interface is down, or fd is asked for on
  /// an interface whose MTU is not CAN FD's. Not RT-safe.
  explicit CanSocket(const SocketConfig& config);
  ~CanSocket();
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;
  /// Moving transfers the descriptor; the moved-from socket is closed (fd() == -1, send/receive return kError).
  CanSocket(CanSocket&& other) noexcept;
  CanSocket& operator=(CanSocket&& other) noexcept;

  /// Sends one classic 11-bit frame, non-blocking. kBusy when the socket buffer or the interface queue is full
  /// (drop it or retry next tick); busy_fault() says when that has lasted too long. Real-time: noexcept, no
  /// allocation, one send(2) with MSG_DONTWAIT.
  SendResult send(const canopen::CanFrame& frame) noexcept;

  /// Reads the next frame, non-blocking (recvmsg with MSG_DONTWAIT, control messages SO_TIMESTAMPNS and
  /// SO_RXQ_OVFL). Extended, remote and FD frames are counted and skipped (at most 16 per call, then kNone so the
  /// tick stays bounded). An error frame updates bus_state() before kErrorFrame is returned. Real-time: noexcept,
  /// no allocation. out must not be null.
  ReceiveResult receive(RxFrame* out) noexcept;

  BusState bus_state() const noexcept { return bus_.state(); }
  const BusStateMachine& bus() const noexcept { return bus_; }
  /// See BusStateMachine::acknowledge_restart(). RT-safe.
  void acknowledge_restart() noexcept { bus_.acknowledge_restart(); }
  const SocketCounters& counters() const noexcept { return counters_; }
  /// At least busy_fault_streak sends in a row returned kBusy (cleared by the next kSent).
  bool busy_fault() const noexcept { return busy_fault_; }
  /// The last error frame received (all zero before the first).
  const ErrorFrame& last_error_frame() const noexcept { return last_error_; }
  /// errno of the last send() / receive() that returned kBusy, kDown or kError (0 before any).
  int last_send_errno() const noexcept { return last_send_errno_; }
  int last_receive_errno() const noexcept { return last_receive_errno_; }

  /// The descriptor, for poll() by non-real-time users; do not read or write it directly.
  int fd() const noexcept { return fd_; }
  int interface_index() const noexcept { return ifindex_; }
  /// The receive buffer the kernel granted (getsockopt SO_RCVBUF, which the kernel doubles for bookkeeping).
  int receive_buffer_bytes() const noexcept { return rcvbuf_bytes_; }
  const SocketConfig& config() const noexcept { return config_; }

 private:
  void close_fd() noexcept;

  SocketConfig config_;
  int fd_ = -1;
  int ifindex_ = 0;
  int rcvbuf_bytes_ = 0;
  BusStateMachine bus_;
  SocketCounters counters_;
  ErrorFrame last_error_;
  bool busy_fault_ = false;
  int last_send_errno_ = 0;
  int last_receive_errno_ = 0;
};

}  // namespace tensorhap::socketcan
