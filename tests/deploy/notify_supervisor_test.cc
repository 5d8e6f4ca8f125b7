// The systemd notify protocol and the watchdog supervisor of tensorhapd (apps/tensorhapd/notify.h): the pure logic
// with a fake counter and a fake notifier on synthetic time, the socket notifier against a socket this test binds,
// and the supervisor thread on real time with a fake counter.
#include "tensorhapd/notify.h"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace tensorhap::daemon {
namespace {

constexpr std::int64_t kMs = 1'000'000;

struct FakeNotifier final : Notifier {
  struct Msg {
    std::int64_t t_ns;
    std::string text;
  };
  std::int64_t now_ns = 0;
  std::vector<Msg> sent;
  std::mutex mutex;
  bool send(std::string_view m) noexcept override {
    std::lock_guard<std::mutex> lock(mutex);
    sent.push_back({now_ns, std::string(m)});
    return true;
  }
  bool enabled() const noexcept override { return true; }
  std::vector<std::int64_t> times(const std::string& prefix) {
    std::lock_guard<std::mutex> lock(mutex);
    std::vector<std::int64_t> t;
    for (const Msg& m : sent)
      if (m.text.rfind(prefix, 0) == 0) t.push_back(m.t_ns);
    return t;
  }
};

// Drives WatchdogLogic every 1 ms of synthetic time, with a counter that advances every tick until `stall_ns`
// (and again from `resume_ns`, if > 0), ready from `ready_ns`.
struct Scenario {
  FakeNotifier out;
  std::int64_t interval_ns, stall_ns, resume_ns, ready_ns, end_ns;
  std::uint64_t last_pets = 0;
  void go() {
    WatchdogLogic logic(interval_ns, 0, 1000 * kMs);
    std::uint64_t ticks = 0;
    for (std::int64_t t = 0; t <= end_ns; t += kMs) {
      const bool counting = t < stall_ns || (resume_ns > 0 && t >= resume_ns);
      if (counting && t >= ready_ns) ++ticks;
      out.now_ns = t;
      logic.poll(t, ticks, t >= ready_ns, "", out);
    }
    last_pets = logic.pets();
  }
};

TEST(WatchdogLogic, PetsAtHalfTheIntervalWhileTheCounterAdvances) {
  Scenario r{{}, 100 * kMs, 10'000 * kMs, 0, 50 * kMs, 2000 * kMs};
  r.go();
  const auto pets = r.out.times("WATCHDOG=1");
  ASSERT_GE(pets.size(), 2u);
  for (std::size_t i = 1; i < pets.size(); ++i) EXPECT_EQ(pets[i] - pets[i - 1], 50 * kMs) << i;
  EXPECT_EQ(pets.size(), 2000u / 50u + 1u);  // t = 0, 50, ..., 2000 ms
  EXPECT_EQ(r.out.times("READY=1"), std::vector<std::int64_t>{50 * kMs});
}

TEST(WatchdogLogic, StopsPettingWithinOneIntervalOfAStall) {
  for (const std::int64_t interval_ms : {20, 100, 1000, 2000}) {
    for (const std::int64_t stall_ms : {1000, 1003, 1049, 1050, 1051}) {
      Scenario r{{}, interval_ms * kMs, stall_ms * kMs, 0, 10 * kMs, stall_ms * kMs + 5 * interval_ms * kMs};
      r.go();
      const auto pets = r.out.times("WATCHDOG=1");
      ASSERT_FALSE(pets.empty());
      // The last pet is at most half an interval after the stall (the check that still saw progress), so systemd
      // (which fires one interval after the last pet) acts within 1.5 intervals of the stall.
      EXPECT_LE(pets.back(), stall_ms * kMs + interval_ms * kMs / 2) << interval_ms << " " << stall_ms;
      EXPECT_GT(pets.back(), stall_ms * kMs - interval_ms * kMs) << interval_ms << " " << stall_ms;
    }
  }
}

TEST(WatchdogLogic, ResumesWhenTheCounterAdvancesAgain) {
  Scenario r{{}, 100 * kMs, 1000 * kMs, 1500 * kMs, 10 * kMs, 2500 * kMs};
  r.go();
  const auto pets = r.out.times("WATCHDOG=1");
  std::size_t during = 0, after = 0;
  for (const auto t : pets) {
    if (t > 1050 * kMs && t < 1500 * kMs) ++during;
    if (t >= 1500 * kMs) ++after;
  }
  EXPECT_EQ(during, 0u);
  EXPECT_GE(after, 15u);  // 1500..2500 ms every 50 ms, less the first check after the resume
}

TEST(WatchdogLogic, PetsFreelyBeforeReadyOnly) {
  // The counter never moves: before READY (start-up) the supervisor pets anyway, after READY it stops.
  Scenario r{{}, 100 * kMs, 0, 0, 500 * kMs, 1500 * kMs};
  r.go();
  const auto pets = r.out.times("WATCHDOG=1");
  ASSERT_FALSE(pets.empty());
  EXPECT_LE(pets.back(), 500 * kMs);
  EXPECT_EQ(pets.size(), 500u / 50u + 1u);
}

TEST(WatchdogLogic, NoIntervalNoPets) {
  Scenario r{{}, 0, 10'000 * kMs, 0, 10 * kMs, 1000 * kMs};
  r.go();
  EXPECT_TRUE(r.out.times("WATCHDOG=1").empty());
  EXPECT_EQ(r.out.times("READY=1").size(), 1u);
}

TEST(WatchdogLogic, StatusEveryPeriodAndWithReady) {
  FakeNotifier out;
  WatchdogLogic logic(0, 0, 100 * kMs);
  for (std::int64_t t = 0; t <= 1000 * kMs; t += 10 * kMs) {
    out.now_ns = t;
    logic.poll(t, 0, t >= 200 * kMs, "running", out);
  }
  const auto ready = out.times("READY=1");
  ASSERT_EQ(ready.size(), 1u);
  EXPECT_EQ(ready[0], 200 * kMs);
  bool ready_has_status = false;
  for (const auto& m : out.sent) ready_has_status |= m.text == "READY=1\nSTATUS=running";
  EXPECT_TRUE(ready_has_status);
  const auto status = out.times("STATUS=running");  // every 100 ms, restarted at READY
  EXPECT_GE(status.size(), 9u);
  EXPECT_LE(status.size(), 11u);
}

TEST(WatchdogEnv, IntervalFromEnvironment) {
  EXPECT_EQ(watchdog_interval_ns("2000000", nullptr, 42), 2'000'000'000);
  EXPECT_EQ(watchdog_interval_ns("2000000", "42", 42), 2'000'000'000);
  EXPECT_EQ(watchdog_interval_ns("2000000", "43", 42), 0);  // meant for another process
  EXPECT_EQ(watchdog_interval_ns(nullptr, nullptr, 42), 0);
  EXPECT_EQ(watchdog_interval_ns("", nullptr, 42), 0);
  EXPECT_EQ(watchdog_interval_ns("12x", nullptr, 42), 0);
  EXPECT_EQ(watchdog_interval_ns("0", nullptr, 42), 0);
  EXPECT_EQ(watchdog_interval_ns("-5", nullptr, 42), 0);
}

// A datagram socket this test listens on, at a path or an abstract name.
class Listener {
 public:
  explicit Listener(const std::string& address) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un sa{};
    sa.sun_family = AF_UNIX;
    std::string raw = address[0] == '@' ? std::string(1, '\0') + address.substr(1) : address;
    std::memcpy(sa.sun_path, raw.data(), raw.size());
    const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + raw.size() + (raw[0] ? 1 : 0));
    if (raw[0]) ::unlink(address.c_str());
    ok_ = fd_ >= 0 && ::bind(fd_, reinterpret_cast<sockaddr*>(&sa), len) == 0;
    timeval tv{2, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  ~Listener() { ::close(fd_); }
  bool ok() const { return ok_; }
  std::string receive() {
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    return n < 0 ? std::string("<nothing>") : std::string(buf, static_cast<std::size_t>(n));
  }

 private:
  int fd_ = -1;
  bool ok_ = false;
};

TEST(SocketNotifier, PathAndAbstractAddresses) {
  const std::string path = ::testing::TempDir() + "notify_test." + std::to_string(::getpid());
  const std::string abstract = "@tensorhap-notify-test." + std::to_string(::getpid());
  for (const std::string& address : {path, abstract}) {
    Listener l(address);
    ASSERT_TRUE(l.ok()) << address;
    SocketNotifier n(address.c_str());
    ASSERT_TRUE(n.enabled()) << n.error();
    EXPECT_TRUE(n.send("READY=1\nSTATUS=hello"));
    EXPECT_EQ(l.receive(), "READY=1\nSTATUS=hello") << address;
    EXPECT_TRUE(n.send("WATCHDOG=1"));
    EXPECT_EQ(l.receive(), "WATCHDOG=1") << address;
  }
  ::unlink(path.c_str());
}

TEST(SocketNotifier, DisabledWithoutOrWithABadAddress) {
  EXPECT_FALSE(SocketNotifier(nullptr).enabled());
  EXPECT_FALSE(SocketNotifier("").enabled());
  SocketNotifier vsock("vsock:2:1234");
  EXPECT_FALSE(vsock.enabled());
  EXPECT_NE(vsock.error().find("vsock:2:1234"), std::string::npos);
  EXPECT_FALSE(vsock.send("READY=1"));
  SocketNotifier nobody("/nonexistent/dir/notify");  // a socket nobody listens on: send fails, no crash
  EXPECT_FALSE(nobody.send("READY=1"));
}

// The thread on real time with a fake counter: pets while it advances, stops after it stalls, STOPPING=1 at stop().
TEST(Supervisor, RealThreadStopsPettingAfterTheCounterStalls) {
  using clock = std::chrono::steady_clock;
  FakeNotifier out;
  const auto t0 = clock::now();
  auto now = [&] { return std::chrono::duration_cast<std::chrono::nanoseconds>(clock::now() - t0).count(); };
  struct Stamping final : Notifier {
    FakeNotifier* f;
    std::function<std::int64_t()> now;
    bool send(std::string_view m) noexcept override {
      {
        std::lock_guard<std::mutex> lock(f->mutex);
        f->now_ns = now();
      }
      return f->send(m);
    }
    bool enabled() const noexcept override { return true; }
  } stamping;
  stamping.f = &out;
  stamping.now = now;
  std::atomic<std::uint64_t> ticks{0};
  std::atomic<bool> counting{true};
  const std::int64_t interval_ns = 400 * kMs;
  std::thread loop([&] {
    while (counting.load()) {
      ticks.fetch_add(1);
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  Supervisor sup(stamping, interval_ns, Supervisor::Hooks{[&] { return ticks.load(); }, [] { return true; }, nullptr});
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  counting.store(false);
  loop.join();
  const std::int64_t stall_ns = now();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  sup.stop();
  const auto pets = out.times("WATCHDOG=1");
  ASSERT_GE(pets.size(), 3u);
  EXPECT_LE(pets.back(), stall_ns + interval_ns) << "petting went on after the counter stalled";
  EXPECT_EQ(out.times("READY=1").size(), 1u);
  ASSERT_FALSE(out.sent.empty());
  EXPECT_EQ(out.sent.back().text, "STOPPING=1");
}

}  // namespace
}  // namespace tensorhap::daemon
