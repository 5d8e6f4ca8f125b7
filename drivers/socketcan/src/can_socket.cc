#include "tensorhap/socketcan/can_socket.h"

#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <stdexcept>
#include <string>
#include <utility>

#include "tensorhap/socketcan/frame_codec.h"

namespace tensorhap::socketcan {
namespace {

// Ignored frames (extended, remote, FD, malformed) skipped in one receive() before it gives up for this tick.
constexpr int kMaxSkipsPerReceive = 16;

const char* errno_name(int err) {
  switch (err) {
    case EAFNOSUPPORT:
      return "EAFNOSUPPORT: this kernel has no SocketCAN (modules can, can-raw)";
    case EPROTONOSUPPORT:
      return "EPROTONOSUPPORT: no CAN_RAW protocol (module can-raw)";
    case ENODEV:
      return "ENODEV: no such interface";
    case ENETDOWN:
      return "ENETDOWN";
    case EPERM:
      return "EPERM";
    case EACCES:
      return "EACCES";
    case EINVAL:
      return "EINVAL";
    case ENOBUFS:
      return "ENOBUFS";
    case ENOMEM:
      return "ENOMEM";
    case EMFILE:
      return "EMFILE";
    default:
      return nullptr;
  }
}

[[noreturn]] void fail_errno(const std::string& interface, const char* call, int err) {
  std::string msg = "socketcan: " + interface + ": " + call + ": " + std::strerror(err);
  const char* name = errno_name(err);
  msg += " (";
  msg += name != nullptr ? name : ("errno " + std::to_string(err)).c_str();
  msg += ")";
  throw std::runtime_error(msg);
}

[[noreturn]] void fail(const std::string& interface, const std::string& what) {
  throw std::runtime_error("socketcan: " + interface + ": " + what);
}

// Closes the descriptor if setup throws half-way.
struct FdGuard {
  int fd;
  ~FdGuard() {
    if (fd >= 0) ::close(fd);
  }
};

void set_int_option(int fd, int level, int name, int value, const std::string& interface, const char* call) {
  if (::setsockopt(fd, level, name, &value, sizeof value) != 0) fail_errno(interface, call, errno);
}

}  // namespace

CanSocket::CanSocket(const SocketConfig& config) : config_(config) {
  validate(config_);
  const std::string& ifname = config_.interface;
  FdGuard guard{::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, CAN_RAW)};
  if (guard.fd < 0) fail_errno(ifname, "socket(PF_CAN, SOCK_RAW, CAN_RAW)", errno);
  const int fd = guard.fd;

  ifreq ifr;
  std::memset(&ifr, 0, sizeof ifr);
  std::memcpy(ifr.ifr_name, ifname.data(), ifname.size());  // validate() checked size < IFNAMSIZ
  if (::ioctl(fd, SIOCGIFINDEX, &ifr) != 0) fail_errno(ifname, "ioctl(SIOCGIFINDEX)", errno);
  ifindex_ = ifr.ifr_ifindex;
  if (::ioctl(fd, SIOCGIFFLAGS, &ifr) != 0) fail_errno(ifname, "ioctl(SIOCGIFFLAGS)", errno);
  if ((ifr.ifr_flags & IFF_UP) == 0) fail(ifname, "interface is down (ip link set " + ifname + " up)");
  if (config_.fd) {
    if (::ioctl(fd, SIOCGIFMTU, &ifr) != 0) fail_errno(ifname, "ioctl(SIOCGIFMTU)", errno);
    if (ifr.ifr_mtu != CANFD_MTU) {
      fail(ifname, "fd = true but the interface MTU is " + std::to_string(ifr.ifr_mtu) + ", not CAN FD's " +
                       std::to_string(CANFD_MTU));
    }
  }

  // Options before bind(), so that no unfiltered frame is queued in between.
  if (!config_.filters.empty()) {
    std::vector<can_filter> filters;
    filters.reserve(config_.filters.size());
    for (const Filter& f : config_.filters) filters.push_back(can_filter{f.id, f.mask});
    const auto bytes = static_cast<socklen_t>(filters.size() * sizeof(can_filter));
    if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(), bytes) != 0) {
      fail_errno(ifname, "setsockopt(CAN_RAW_FILTER)", errno);
    }
  }
  const can_err_mask_t err_mask = config_.error_frames ? CAN_ERR_MASK : 0U;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) != 0) {
    fail_errno(ifname, "setsockopt(CAN_RAW_ERR_FILTER)", errno);
  }
  set_int_option(fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, config_.receive_own ? 1 : 0, ifname,
                 "setsockopt(CAN_RAW_RECV_OWN_MSGS)");
  if (config_.fd) set_int_option(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, 1, ifname, "setsockopt(CAN_RAW_FD_FRAMES)");
  if (config_.receive_buffer_bytes > 0) {
    // SO_RCVBUFFORCE passes net.core.rmem_max when we have CAP_NET_ADMIN; otherwise SO_RCVBUF (capped).
    if (::setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &config_.receive_buffer_bytes,
                     sizeof config_.receive_buffer_bytes) != 0) {
      set_int_option(fd, SOL_SOCKET, SO_RCVBUF, config_.receive_buffer_bytes, ifname, "setsockopt(SO_RCVBUF)");
    }
  }
  socklen_t len = sizeof rcvbuf_bytes_;
  if (::getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf_bytes_, &len) != 0) {
    fail_errno(ifname, "getsockopt(SO_RCVBUF)", errno);
  }
  set_int_option(fd, SOL_SOCKET, SO_TIMESTAMPNS, 1, ifname, "setsockopt(SO_TIMESTAMPNS)");
  set_int_option(fd, SOL_SOCKET, SO_RXQ_OVFL, 1, ifname, "setsockopt(SO_RXQ_OVFL)");

  sockaddr_can addr;
  std::memset(&addr, 0, sizeof addr);
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifindex_;
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) fail_errno(ifname, "bind", errno);

  fd_ = fd;
  guard.fd = -1;
}

CanSocket::~CanSocket() { close_fd(); }

CanSocket::CanSocket(CanSocket&& other) noexcept
    : config_(std::move(other.config_)),
      fd_(std::exchange(other.fd_, -1)),
      ifindex_(other.ifindex_),
      rcvbuf_bytes_(other.rcvbuf_bytes_),
      bus_(other.bus_),
      counters_(other.counters_),
      last_error_(other.last_error_),
      busy_fault_(other.busy_fault_),
      last_send_errno_(other.last_send_errno_),
      last_receive_errno_(other.last_receive_errno_) {}

CanSocket& CanSocket::operator=(CanSocket&& other) noexcept {
  if (this != &other) {
    close_fd();
    config_ = std::move(other.config_);
    fd_ = std::exchange(other.fd_, -1);
    ifindex_ = other.ifindex_;
    rcvbuf_bytes_ = other.rcvbuf_bytes_;
    bus_ = other.bus_;
    counters_ = other.counters_;
    last_error_ = other.last_error_;
    busy_fault_ = other.busy_fault_;
    last_send_errno_ = other.last_send_errno_;
    last_receive_errno_ = other.last_receive_errno_;
  }
  return *this;
}

void CanSocket::close_fd() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

SendResult CanSocket::send(const canopen::CanFrame& frame) noexcept {
  ::can_frame f;
  SendResult r;
  if (!to_can_frame(frame, &f)) {
    ++counters_.invalid_frames;
    r = SendResult::kError;
    last_send_errno_ = EINVAL;
  } else if (fd_ < 0) {
    r = SendResult::kError;
    last_send_errno_ = EBADF;
  } else {
    const ssize_t n = ::send(fd_, &f, sizeof f, MSG_DONTWAIT);
    if (n == static_cast<ssize_t>(sizeof f)) {
      r = SendResult::kSent;
    } else if (n < 0) {
      last_send_errno_ = errno;
      r = send_result_from_errno(last_send_errno_);
    } else {
      last_send_errno_ = EMSGSIZE;  // a short write of a CAN frame: not expected from CAN_RAW
      r = SendResult::kError;
    }
  }
  busy_fault_ = count_send(r, config_.busy_fault_streak, counters_);
  return r;
}

ReceiveResult CanSocket::receive(RxFrame* out) noexcept {
  if (fd_ < 0) {
    last_receive_errno_ = EBADF;
    ++counters_.receive_errors;
    return ReceiveResult::kError;
  }
  for (int skip = 0; skip < kMaxSkipsPerReceive; ++skip) {
    canfd_frame buf;
    iovec iov{&buf, config_.fd ? sizeof(canfd_frame) : sizeof(can_frame)};
    alignas(cmsghdr) unsigned char control[CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t))];
    msghdr msg;
    std::memset(&msg, 0, sizeof msg);
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    if (n < 0) {
      const int err = errno;
      if (err == EAGAIN || err == EWOULDBLOCK) return ReceiveResult::kNone;
      if (err == EINTR) continue;
      last_receive_errno_ = err;
      ++counters_.receive_errors;
      return ReceiveResult::kError;
    }
    std::int64_t ts_ns = 0;
    bool have_ts = false;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level != SOL_SOCKET) continue;
      if (c->cmsg_type == SCM_TIMESTAMPNS && c->cmsg_len >= CMSG_LEN(sizeof(timespec))) {
        timespec ts;
        std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
        ts_ns = static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
        have_ts = true;
      } else if (c->cmsg_type == SO_RXQ_OVFL && c->cmsg_len >= CMSG_LEN(sizeof(std::uint32_t))) {
        std::uint32_t drops;
        std::memcpy(&drops, CMSG_DATA(c), sizeof drops);
        count_kernel_drops(drops, counters_);
      }
    }
    if ((msg.msg_flags & MSG_TRUNC) != 0) {
      ++counters_.malformed;
      continue;
    }
    canopen::CanFrame frame{};
    std::uint32_t raw_id = 0;
    switch (from_raw(&buf, static_cast<std::size_t>(n), &frame, &raw_id)) {
      case FrameKind::kData:
        ++counters_.received;
        break;
      case FrameKind::kError: {
        ++counters_.error_frames;
        ErrorFrame e;
        (void)decode_error_frame(raw_id, frame.data, frame.len, &e);
        last_error_ = e;
        const bool was_bus_off = bus_.state() == BusState::kBusOff;
        (void)bus_.on_error_frame(e);
        if (!was_bus_off && bus_.state() == BusState::kBusOff) ++counters_.bus_off_events;
        counters_.restarts = bus_.restart_count();
        break;
      }
      case FrameKind::kExtended:
        ++counters_.ignored_extended;
        continue;
      case FrameKind::kRemote:
        ++counters_.ignored_remote;
        continue;
      case FrameKind::kFd:
        ++counters_.ignored_fd;
        continue;
      case FrameKind::kMalformed:
        ++counters_.malformed;
        continue;
    }
    if (!have_ts) ++counters_.missing_timestamps;
    out->frame = frame;
    out->kernel_ts_ns = ts_ns;
    out->raw_id = raw_id;
    out->own = (msg.msg_flags & MSG_CONFIRM) != 0;
    return (raw_id & CAN_ERR_FLAG) != 0 ? ReceiveResult::kErrorFrame : ReceiveResult::kFrame;
  }
  return ReceiveResult::kNone;
}

}  // namespace tensorhap::socketcan
