// CanSocket on a real kernel: vcan0 inside user-mode Linux (run by tests/hil/uml_run.sh; the host kernel has no
// CAN). Frames between two sockets, kernel filters, injected error frames driving the bus state, kernel
// timestamps, SO_RXQ_OVFL drops, kBusy from a full interface queue (a tbf qdisc: vcan itself never queues), an
// interface going down, no allocation on the real send/receive path, and candump (can-utils) as an independent
// peer. The tests run in one guest, one after another; each leaves vcan0 up and without a qdisc.
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "malloc_guard.h"
#include "tensorhap/socketcan/can_socket.h"

namespace tensorhap::socketcan {
namespace {

constexpr const char* kIf = "vcan0";

bool have_vcan0() {
  const int fd = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (fd < 0) return false;
  ::close(fd);
  return if_nametoindex(kIf) != 0;
}

class Hil : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!have_vcan0()) GTEST_SKIP() << "no SocketCAN / vcan0 here: run through tests/hil/uml_run.sh";
  }
};

int run(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

SocketConfig config() {
  SocketConfig c;
  c.interface = kIf;
  return c;
}

canopen::CanFrame frame(std::uint32_t id, std::uint8_t len, std::uint8_t seed = 0) {
  canopen::CanFrame f = canopen::make_frame(id, len);
  for (std::uint8_t i = 0; i < len; ++i) f.data[i] = static_cast<std::uint8_t>(seed + i);
  return f;
}

/// Waits (poll on fd()) up to timeout_ms for the next frame or error frame; kNone on timeout.
ReceiveResult receive_within(CanSocket& s, RxFrame* out, int timeout_ms = 1000) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    const ReceiveResult r = s.receive(out);
    if (r != ReceiveResult::kNone) return r;
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) return ReceiveResult::kNone;
    pollfd p{s.fd(), POLLIN, 0};
    (void)::poll(&p, 1, static_cast<int>(left));
  }
}

/// Everything queued now (short timeout: on vcan a frame is delivered within the send call).
std::vector<RxFrame> drain(CanSocket& s, int quiet_ms = 50) {
  std::vector<RxFrame> v;
  RxFrame rx;
  while (receive_within(s, &rx, quiet_ms) == ReceiveResult::kFrame) v.push_back(rx);
  return v;
}

/// A plain CAN_RAW socket that writes what CanSocket refuses to: error frames, extended, remote and FD frames.
class RawSender {
 public:
  explicit RawSender(bool fd_frames = false) {
    fd_ = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd_ < 0) throw std::runtime_error("raw socket");
    const int on = 1;
    if (fd_frames) (void)::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on);
    sockaddr_can a{};
    a.can_family = AF_CAN;
    a.can_ifindex = static_cast<int>(if_nametoindex(kIf));
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) throw std::runtime_error("raw bind");
  }
  ~RawSender() { ::close(fd_); }
  RawSender(const RawSender&) = delete;
  RawSender& operator=(const RawSender&) = delete;

  bool send(std::uint32_t can_id, std::uint8_t len, const std::uint8_t* data = nullptr) {
    can_frame f{};
    f.can_id = can_id;
    f.len = len;
    if (data != nullptr) std::memcpy(f.data, data, len);
    return ::write(fd_, &f, sizeof f) == static_cast<ssize_t>(sizeof f);
  }
  bool send_fd(std::uint32_t can_id, std::uint8_t len) {
    canfd_frame f{};
    f.can_id = can_id;
    f.len = len;
    return ::write(fd_, &f, sizeof f) == static_cast<ssize_t>(sizeof f);
  }
  bool send_error(std::uint32_t classes, std::uint8_t controller = 0) {
    std::uint8_t d[CAN_ERR_DLC] = {};
    d[1] = controller;
    return send(CAN_ERR_FLAG | classes, CAN_ERR_DLC, d);
  }

 private:
  int fd_ = -1;
};

TEST_F(Hil, TwoSocketsExchangeFrames) {
  CanSocket a(config());
  CanSocket b(config());
  SocketConfig own_cfg = config();
  own_cfg.receive_own = true;
  CanSocket own(own_cfg);
  EXPECT_GT(a.interface_index(), 0);
  EXPECT_GE(a.fd(), 0);

  const canopen::CanFrame f = frame(0x181, 8, 0x10);
  ASSERT_EQ(a.send(f), SendResult::kSent);
  RxFrame rx;
  ASSERT_EQ(receive_within(b, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.frame.id, 0x181U);
  EXPECT_EQ(rx.raw_id, 0x181U);
  EXPECT_EQ(rx.frame.len, 8);
  EXPECT_EQ(std::memcmp(rx.frame.data, f.data, 8), 0);
  EXPECT_FALSE(rx.own);
  EXPECT_EQ(a.receive(&rx), ReceiveResult::kNone) << "receive_own is off: a does not see its own frame";
  ASSERT_EQ(receive_within(own, &rx), ReceiveResult::kFrame);
  EXPECT_FALSE(rx.own);  // sent by a, not by own

  // The other way, with short frames; and own sees its own frame marked as such.
  for (std::uint8_t len = 0; len <= 8; ++len) ASSERT_EQ(b.send(frame(0x600 + len, len, len)), SendResult::kSent);
  const std::vector<RxFrame> got = drain(a);
  ASSERT_EQ(got.size(), 9U);
  for (std::uint8_t len = 0; len <= 8; ++len) {
    EXPECT_EQ(got[len].frame.id, 0x600U + len);
    EXPECT_EQ(got[len].frame.len, len);
    for (std::uint8_t i = 0; i < len; ++i) EXPECT_EQ(got[len].frame.data[i], len + i);
  }
  (void)drain(own);
  ASSERT_EQ(own.send(frame(0x701, 1, 5)), SendResult::kSent);
  ASSERT_EQ(receive_within(own, &rx), ReceiveResult::kFrame);
  EXPECT_TRUE(rx.own);
  EXPECT_EQ(rx.frame.id, 0x701U);
  for (CanSocket* s : {&a, &b}) {
    ASSERT_EQ(receive_within(*s, &rx), ReceiveResult::kFrame);
    EXPECT_EQ(rx.frame.id, 0x701U);
    EXPECT_FALSE(rx.own);
  }
  EXPECT_EQ(a.counters().sent, 1U);
  EXPECT_EQ(b.counters().sent, 9U);
  EXPECT_EQ(b.counters().received, 2U);   // a's 0x181, own's 0x701
  EXPECT_EQ(a.counters().received, 10U);  // 9 from b, own's 0x701

  // A frame CANopen does not send is refused before the system call.
  canopen::CanFrame bad = frame(0x181, 1);
  bad.id = 0x800;
  EXPECT_EQ(a.send(bad), SendResult::kError);
  EXPECT_EQ(a.counters().invalid_frames, 1U);
  EXPECT_EQ(a.last_send_errno(), EINVAL);
  EXPECT_TRUE(drain(b).empty());
}

TEST_F(Hil, KernelFiltersDeliverExactlyTheConfiguredIds) {
  SocketConfig fc = config();
  fc.filters = {{0x181, 0x7FF}, {0x200, 0x780}};  // TPDO1 of node 1, and 0x200..0x27F
  CanSocket filtered(fc);
  SocketConfig strict = config();
  strict.filters = {{0x181, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG}};  // the kernel also drops EFF / RTR
  CanSocket strict_socket(strict);
  CanSocket tx(config());

  std::vector<std::uint32_t> got;
  for (std::uint32_t id = 0; id <= CAN_SFF_MASK; ++id) {
    ASSERT_EQ(tx.send(frame(id, 2, static_cast<std::uint8_t>(id))), SendResult::kSent) << id;
    if ((id & 0x3F) == 0x3F) {
      for (const RxFrame& r : drain(filtered, 1)) got.push_back(r.frame.id);
    }
  }
  for (const RxFrame& r : drain(filtered)) got.push_back(r.frame.id);
  std::vector<std::uint32_t> want{0x181};
  for (std::uint32_t id = 0x200; id < 0x280; ++id) want.push_back(id);
  EXPECT_EQ(got, want);
  EXPECT_EQ(filtered.counters().dropped, 0U);

  // Extended and remote frames whose low bits match 0x181 pass the first filter (its mask has no flag bits):
  // CanSocket reads them, counts them and does not deliver them. The strict filter never lets them in.
  std::vector<RxFrame> strict_got = drain(strict_socket);
  ASSERT_EQ(strict_got.size(), 1U);
  RawSender raw;
  ASSERT_TRUE(raw.send(CAN_EFF_FLAG | 0x181, 8));
  ASSERT_TRUE(raw.send(CAN_RTR_FLAG | 0x181, 0));
  ASSERT_TRUE(raw.send(0x181, 1));
  RxFrame rx;
  ASSERT_EQ(receive_within(filtered, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.raw_id, 0x181U);
  EXPECT_EQ(filtered.counters().ignored_extended, 1U);
  EXPECT_EQ(filtered.counters().ignored_remote, 1U);
  ASSERT_EQ(receive_within(strict_socket, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.raw_id, 0x181U);
  EXPECT_EQ(strict_socket.counters().ignored_extended, 0U);
  EXPECT_EQ(strict_socket.counters().ignored_remote, 0U);
}

TEST_F(Hil, InjectedErrorFramesDriveTheBusState) {
  CanSocket errs(config());
  SocketConfig quiet_cfg = config();
  quiet_cfg.error_frames = false;
  CanSocket quiet(quiet_cfg);
  RawSender raw;
  RxFrame rx;
  EXPECT_EQ(errs.bus_state(), BusState::kErrorActive);

  struct Step {
    std::uint32_t classes;
    std::uint8_t controller;
    BusState expect;
  };
  const Step steps[] = {
      {CAN_ERR_CRTL, CAN_ERR_CRTL_TX_WARNING, BusState::kWarning},
      {CAN_ERR_PROT, 0, BusState::kWarning},  // a protocol error alone changes nothing
      {CAN_ERR_CRTL, CAN_ERR_CRTL_TX_PASSIVE | CAN_ERR_CRTL_RX_WARNING, BusState::kPassive},
      {CAN_ERR_BUSOFF, 0, BusState::kBusOff},
      {CAN_ERR_RESTARTED, 0, BusState::kRestarted},
      {CAN_ERR_CRTL, CAN_ERR_CRTL_ACTIVE, BusState::kErrorActive},
  };
  for (const Step& s : steps) {
    ASSERT_TRUE(raw.send_error(s.classes, s.controller));
    ASSERT_EQ(receive_within(errs, &rx), ReceiveResult::kErrorFrame) << describe_error_frame(errs.last_error_frame());
    EXPECT_EQ(rx.raw_id, CAN_ERR_FLAG | s.classes);
    EXPECT_EQ(rx.frame.id, s.classes);
    EXPECT_EQ(rx.frame.data[1], s.controller);
    EXPECT_NE(rx.kernel_ts_ns, 0);
    EXPECT_EQ(errs.last_error_frame().classes, s.classes);
    EXPECT_EQ(errs.bus_state(), s.expect)
        << to_string(errs.bus_state()) << " after " << describe_error_frame(errs.last_error_frame());
  }
  EXPECT_EQ(errs.counters().error_frames, std::size(steps));
  EXPECT_EQ(errs.counters().bus_off_events, 1U);
  EXPECT_EQ(errs.counters().restarts, 1U);
  EXPECT_EQ(errs.counters().received, 0U);

  // Bus-off again, restart, and the layer above acknowledges instead of waiting for "active".
  ASSERT_TRUE(raw.send_error(CAN_ERR_BUSOFF));
  ASSERT_TRUE(raw.send_error(CAN_ERR_RESTARTED));
  ASSERT_EQ(receive_within(errs, &rx), ReceiveResult::kErrorFrame);
  ASSERT_EQ(receive_within(errs, &rx), ReceiveResult::kErrorFrame);
  EXPECT_EQ(errs.bus_state(), BusState::kRestarted);
  EXPECT_EQ(errs.counters().bus_off_events, 2U);
  errs.acknowledge_restart();
  EXPECT_EQ(errs.bus_state(), BusState::kErrorActive);

  // Without CAN_RAW_ERR_FILTER the socket sees none of them.
  EXPECT_EQ(receive_within(quiet, &rx, 100), ReceiveResult::kNone);
  EXPECT_EQ(quiet.counters().error_frames, 0U);
  EXPECT_EQ(quiet.bus_state(), BusState::kErrorActive);
}

TEST_F(Hil, KernelTimestampsArePresentAndMonotone) {
  CanSocket tx(config());
  CanSocket rx_socket(config());
  std::int64_t previous = 0;
  for (int i = 0; i < 50; ++i) {
    ASSERT_EQ(tx.send(frame(0x281, 4, static_cast<std::uint8_t>(i))), SendResult::kSent);
    RxFrame rx;
    ASSERT_EQ(receive_within(rx_socket, &rx), ReceiveResult::kFrame);
    timespec now;
    ::clock_gettime(CLOCK_REALTIME, &now);
    const std::int64_t now_ns = static_cast<std::int64_t>(now.tv_sec) * 1'000'000'000 + now.tv_nsec;
    ASSERT_GT(rx.kernel_ts_ns, 0);
    EXPECT_GE(rx.kernel_ts_ns, previous) << i;
    EXPECT_LE(rx.kernel_ts_ns, now_ns) << "stamped in the future";
    EXPECT_GT(rx.kernel_ts_ns, now_ns - 5'000'000'000) << "not CLOCK_REALTIME?";
    previous = rx.kernel_ts_ns;
    if ((i % 10) == 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(rx_socket.counters().missing_timestamps, 0U);
}

TEST_F(Hil, FloodingASmallReceiveBufferCountsDrops) {
  SocketConfig small = config();
  small.receive_buffer_bytes = 1;  // the kernel raises it to its minimum: a handful of frames
  CanSocket slow(small);
  EXPECT_GT(slow.receive_buffer_bytes(), 0);
  CanSocket tx(config());
  constexpr int kFlood = 300;
  for (int i = 0; i < kFlood; ++i) ASSERT_EQ(tx.send(frame(0x381, 8, static_cast<std::uint8_t>(i))), SendResult::kSent);
  // The frames still queued were queued before the drops: they carry no drop count yet ...
  const std::vector<RxFrame> queued = drain(slow);
  ASSERT_GT(queued.size(), 0U);
  ASSERT_LT(queued.size(), static_cast<std::size_t>(kFlood)) << "receive buffer " << slow.receive_buffer_bytes();
  for (std::size_t i = 0; i < queued.size(); ++i) EXPECT_EQ(queued[i].frame.data[0], i) << "not in order";
  // ... the next frame queued after them carries the kernel's running total (SO_RXQ_OVFL).
  ASSERT_EQ(tx.send(frame(0x381, 1, 0xEE)), SendResult::kSent);
  RxFrame rx;
  ASSERT_EQ(receive_within(slow, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.frame.data[0], 0xEE);
  EXPECT_EQ(slow.counters().dropped, static_cast<std::uint64_t>(kFlood) - queued.size());
  EXPECT_EQ(slow.counters().received, queued.size() + 1);
  std::printf("receive buffer %d bytes: %zu of %d frames queued, %llu dropped\n", slow.receive_buffer_bytes(),
              queued.size(), kFlood, static_cast<unsigned long long>(slow.counters().dropped));
}

// vcan has no queue of its own (noqueue: a send is delivered inside the call), so a full queue cannot happen
// there. A token-bucket qdisc (sch_tbf) gives vcan0 a small, slow queue; once it is full the kernel drops the
// frame and send() fails with ENOBUFS, as a real adapter's full tx queue does.
class QdiscGuard {
 public:
  explicit QdiscGuard(const std::string& spec) {
    ok_ = run("tc qdisc replace dev " + std::string(kIf) + " root " + spec) == 0;
  }
  ~QdiscGuard() { (void)run("tc qdisc del dev " + std::string(kIf) + " root 2>/dev/null"); }
  QdiscGuard(const QdiscGuard&) = delete;
  QdiscGuard& operator=(const QdiscGuard&) = delete;
  bool ok() const { return ok_; }

 private:
  bool ok_ = false;
};

TEST_F(Hil, FullInterfaceQueueGivesBusyAndABusyFault) {
  SocketConfig c = config();
  c.busy_fault_streak = 5;
  CanSocket tx(c);
  CanSocket rx_socket(config());
  {
    // 2 kbit/s = 15 frames of 16 bytes per second: a burst of 10 frames, then a queue of 10. Slow enough that
    // the queue stays full through the 60 sends even when the guest is descheduled for a second.
    QdiscGuard tbf("tbf rate 2kbit burst 160 limit 160");
    ASSERT_TRUE(tbf.ok()) << "tc qdisc tbf failed (sch_tbf module loaded by uml_run.sh?)";
    int sent = 0;
    int busy = 0;
    bool fault_seen = false;
    for (int i = 0; i < 60; ++i) {
      const SendResult r = tx.send(frame(0x481, 8, static_cast<std::uint8_t>(i)));
      if (r == SendResult::kSent) ++sent;
      if (r == SendResult::kBusy) ++busy;
      fault_seen = fault_seen || tx.busy_fault();
      ASSERT_TRUE(r == SendResult::kSent || r == SendResult::kBusy)
          << to_string(r) << " errno " << tx.last_send_errno();
    }
    std::printf("tbf queue: %d sent, %d busy, longest busy streak %llu, last errno %s\n", sent, busy,
                static_cast<unsigned long long>(tx.counters().longest_busy_streak),
                std::strerror(tx.last_send_errno()));
    EXPECT_GE(sent, 10);
    EXPECT_GE(busy, 20);
    EXPECT_EQ(tx.counters().busy, static_cast<std::uint64_t>(busy));
    EXPECT_EQ(tx.last_send_errno(), ENOBUFS) << "the qdisc drops: ENOBUFS, not EAGAIN (socket buffer)";
    EXPECT_TRUE(fault_seen);
    EXPECT_TRUE(tx.busy_fault());
    EXPECT_GE(tx.counters().longest_busy_streak, 5U);
    EXPECT_GE(tx.counters().busy_faults, 1U);
    // Once the queue has drained (10 frames: 0.7 s), a send goes out again and clears the fault.
    SendResult r = SendResult::kBusy;
    for (int i = 0; i < 50 && r != SendResult::kSent; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      r = tx.send(frame(0x481, 1, 0xAA));
    }
    EXPECT_EQ(r, SendResult::kSent);
    EXPECT_FALSE(tx.busy_fault());
    EXPECT_EQ(tx.counters().busy_streak, 0U);
  }
  const std::vector<RxFrame> got = drain(rx_socket);
  EXPECT_EQ(got.size(), tx.counters().sent) << "every frame the kernel took arrived, the busy ones did not";
  ASSERT_FALSE(got.empty());
  EXPECT_EQ(got.back().frame.data[0], 0xAA);
}

class LinkUpGuard {
 public:
  ~LinkUpGuard() { (void)run("ip link set " + std::string(kIf) + " up"); }
};

TEST_F(Hil, InterfaceDownAndBadNames) {
  CanSocket tx(config());
  CanSocket rx_socket(config());
  {
    LinkUpGuard up;
    ASSERT_EQ(run("ip link set vcan0 down"), 0);
    EXPECT_EQ(tx.send(frame(0x181, 1)), SendResult::kDown);
    EXPECT_EQ(tx.last_send_errno(), ENETDOWN);
    EXPECT_EQ(tx.counters().down, 1U);
    RxFrame rx;
    EXPECT_EQ(rx_socket.receive(&rx), ReceiveResult::kError);
    EXPECT_EQ(rx_socket.last_receive_errno(), ENETDOWN);
    EXPECT_EQ(rx_socket.counters().receive_errors, 1U);
    try {
      CanSocket s(config());
      ADD_FAILURE() << "opened a socket on a down interface";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "socketcan: vcan0: interface is down (ip link set vcan0 up)");
    }
  }
  EXPECT_EQ(tx.send(frame(0x181, 1, 3)), SendResult::kSent);
  RxFrame rx;
  ASSERT_EQ(receive_within(rx_socket, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.frame.data[0], 3);

  SocketConfig missing = config();
  missing.interface = "vcan9";
  try {
    CanSocket s(missing);
    ADD_FAILURE() << "opened a socket on a missing interface";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "socketcan: vcan9: ioctl(SIOCGIFINDEX): No such device (ENODEV: no such interface)");
  }
}

TEST_F(Hil, FdSocketSkipsFdFramesAndKeepsClassicOnes) {
  SocketConfig c = config();
  c.fd = true;
  CanSocket fd_socket(c);
  CanSocket classic(config());
  RawSender raw(/*fd_frames=*/true);
  ASSERT_TRUE(raw.send_fd(0x181, 12));
  ASSERT_TRUE(raw.send(0x182, 2));
  RxFrame rx;
  ASSERT_EQ(receive_within(fd_socket, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.frame.id, 0x182U);
  EXPECT_EQ(fd_socket.counters().ignored_fd, 1U);
  ASSERT_EQ(receive_within(classic, &rx), ReceiveResult::kFrame);  // a classic socket never sees FD frames
  EXPECT_EQ(rx.frame.id, 0x182U);
  EXPECT_EQ(classic.counters().ignored_fd, 0U);
}

TEST_F(Hil, MoveKeepsTheSocket) {
  CanSocket a(config());
  CanSocket b(config());
  CanSocket moved(std::move(a));
  EXPECT_EQ(a.fd(), -1);  // NOLINT(bugprone-use-after-move): the moved-from state is specified
  EXPECT_EQ(a.send(frame(0x181, 1)), SendResult::kError);
  ASSERT_EQ(moved.send(frame(0x181, 1, 9)), SendResult::kSent);
  RxFrame rx;
  ASSERT_EQ(receive_within(b, &rx), ReceiveResult::kFrame);
  EXPECT_EQ(rx.frame.data[0], 9);
}

TEST_F(Hil, SendAndReceiveAllocateNothing) {
  SocketConfig c = config();
  c.filters = {{0x181, 0x7FF}};
  CanSocket tx(config());
  CanSocket rx_socket(c);
  RawSender raw;
  int frames = 0;
  int errors = 0;
  {
    test::NoAllocScope guard;  // aborts the process on any allocation in this thread
    RxFrame rx;
    for (int i = 0; i < 200; ++i) {
      (void)tx.send(frame(0x181, 8, static_cast<std::uint8_t>(i)));
      if ((i % 50) == 0) (void)raw.send(CAN_ERR_FLAG | CAN_ERR_PROT, CAN_ERR_DLC);
      if ((i % 40) == 0) (void)raw.send(CAN_EFF_FLAG | 0x181, 1);
      for (;;) {
        const ReceiveResult r = rx_socket.receive(&rx);
        if (r == ReceiveResult::kNone) break;
        frames += r == ReceiveResult::kFrame ? 1 : 0;
        errors += r == ReceiveResult::kErrorFrame ? 1 : 0;
      }
    }
  }
  EXPECT_EQ(frames, 200);
  EXPECT_EQ(errors, 4);
  EXPECT_EQ(rx_socket.counters().ignored_extended, 5U);
}

// candump from can-utils, an independent reader, logs what CanSocket sends (candump -l into a scratch dir).
TEST_F(Hil, CandumpRecordsWhatCanSocketSends) {
  if (run("command -v candump > /dev/null") != 0) GTEST_SKIP() << "candump not installed (package can-utils)";
  const char* base = std::getenv("TH_HIL_TMPDIR");
  char tmpl[] = "/tmp/th-candump.XXXXXX";
  const std::string dir = base != nullptr ? std::string(base) : std::string(::mkdtemp(tmpl));
  namespace fs = std::filesystem;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().rfind("candump-", 0) == 0) fs::remove(e.path());
  }
  const auto filter_line = [] {
    std::ifstream in("/proc/net/can/rcvlist_fil");
    std::string line;
    int n = 0;
    while (std::getline(in, line))
      n += (line.find(" 5a0 ") != std::string::npos && line.find("7f0") != std::string::npos);
    return n;
  };
  const int before = filter_line();
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
    ::execlp("candump", "candump", "-l", "vcan0,5A0:7F0", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // candump is ready once its filter shows in the kernel's receive list.
  bool ready = false;
  for (int i = 0; i < 500 && !ready; ++i) {
    ready = filter_line() > before;
    if (!ready) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::vector<canopen::CanFrame> sent;
  if (ready) {
    CanSocket tx(config());
    for (int i = 0; i < 24; ++i) {
      const canopen::CanFrame f =
          frame(0x5A0 + (i % 16), static_cast<std::uint8_t>(i % 9), static_cast<std::uint8_t>(i));
      ASSERT_EQ(tx.send(f), SendResult::kSent);
      sent.push_back(f);
    }
    ASSERT_EQ(tx.send(frame(0x181, 1)), SendResult::kSent);  // outside candump's filter
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ::kill(pid, SIGINT);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(ready) << "candump did not register its filter within 5 s";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;

  std::vector<fs::path> logs;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().rfind("candump-", 0) == 0) logs.push_back(e.path());
  }
  ASSERT_EQ(logs.size(), 1U);
  // Each line: "(1765912345.123456) vcan0 5A1#0102". Compare id, length and bytes with what was sent.
  std::ifstream in(logs[0]);
  std::string line;
  std::vector<std::string> got;
  double previous_ts = 0;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string ts, itf, body;
    ls >> ts >> itf >> body;
    EXPECT_EQ(itf, "vcan0") << line;
    const double t = std::stod(ts.substr(1));
    EXPECT_GE(t, previous_ts) << line;
    previous_ts = t;
    got.push_back(body);
  }
  std::vector<std::string> want;
  for (const canopen::CanFrame& f : sent) {
    char buf[32];
    int n = std::snprintf(buf, sizeof buf, "%03X#", f.id);
    for (std::uint8_t i = 0; i < f.len; ++i) n += std::snprintf(buf + n, sizeof buf - n, "%02X", f.data[i]);
    want.emplace_back(buf);
  }
  EXPECT_EQ(got, want);
}

}  // namespace
}  // namespace tensorhap::socketcan
