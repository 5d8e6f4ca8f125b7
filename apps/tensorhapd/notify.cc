#include "tensorhapd/notify.h"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstddef>
#include <cstdlib>
#include <cstring>

namespace tensorhap::daemon {

SocketNotifier::SocketNotifier(const char* notify_socket) {
  if (notify_socket == nullptr || notify_socket[0] == '\0') return;
  const std::string a = notify_socket;
  if (a[0] == '@') {
    address_ = std::string(1, '\0') + a.substr(1);
  } else if (a[0] == '/') {
    address_ = a;
  } else {
    error_ = "NOTIFY_SOCKET=" + a + ": only '/path' and '@abstract' addresses are supported";
    return;
  }
  if (address_.size() > sizeof(sockaddr_un::sun_path) - (a[0] == '/' ? 1 : 0)) {
    error_ = "NOTIFY_SOCKET=" + a + ": longer than sun_path";
    return;
  }
  fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) error_ = std::string("NOTIFY_SOCKET: socket(AF_UNIX, SOCK_DGRAM): ") + std::strerror(errno);
}

SocketNotifier::~SocketNotifier() {
  if (fd_ >= 0) ::close(fd_);
}

bool SocketNotifier::send(std::string_view message) noexcept {
  if (fd_ < 0) return false;
  sockaddr_un sa{};
  sa.sun_family = AF_UNIX;
  std::memcpy(sa.sun_path, address_.data(), address_.size());
  // A path address is NUL-terminated inside sun_path; an abstract one is exactly its bytes (no terminator).
  const auto len =
      static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + address_.size() + (address_[0] == '\0' ? 0 : 1));
  const ssize_t n =
      ::sendto(fd_, message.data(), message.size(), MSG_NOSIGNAL, reinterpret_cast<const sockaddr*>(&sa), len);
  return n == static_cast<ssize_t>(message.size());
}

std::int64_t watchdog_interval_ns(const char* watchdog_usec, const char* watchdog_pid, pid_t pid) noexcept {
  if (watchdog_usec == nullptr || watchdog_usec[0] == '\0') return 0;
  if (watchdog_pid != nullptr && watchdog_pid[0] != '\0') {
    char* end = nullptr;
    errno = 0;
    const long long p = std::strtoll(watchdog_pid, &end, 10);
    if (errno != 0 || *end != '\0' || p != static_cast<long long>(pid)) return 0;
  }
  char* end = nullptr;
  errno = 0;
  const unsigned long long us = std::strtoull(watchdog_usec, &end, 10);
  if (errno != 0 || *end != '\0' || us == 0 || us > 1'000'000'000'000ull) return 0;
  return static_cast<std::int64_t>(us) * 1000;
}

WatchdogLogic::WatchdogLogic(std::int64_t interval_ns, std::int64_t start_ns, std::int64_t status_period_ns)
    : interval_ns_(interval_ns > 0 ? interval_ns : 0),
      status_period_ns_(status_period_ns),
      next_pet_ns_(start_ns),
      next_status_ns_(start_ns) {}

std::int64_t WatchdogLogic::poll(std::int64_t now_ns, std::uint64_t ticks, bool ready, const std::string& status,
                                 Notifier& out) {
  const bool was_ready = ready_sent_;  // the check of the poll that sends READY still counts as start-up
  if (!ready_sent_ && ready) {
    out.send(status.empty() ? "READY=1" : "READY=1\nSTATUS=" + status);
    ready_sent_ = true;
    next_status_ns_ = now_ns + status_period_ns_;
    // The counter's baseline is taken now: the first check after READY compares with the value at READY.
    last_ticks_ = ticks;
    have_ticks_ = true;
  }
  if (!status.empty() && now_ns >= next_status_ns_) {
    out.send("STATUS=" + status);
    next_status_ns_ = now_ns + status_period_ns_;
  }
  std::int64_t next = next_status_ns_;
  if (interval_ns_ > 0) {
    if (now_ns >= next_pet_ns_) {
      const bool advanced = !have_ticks_ || ticks > last_ticks_;
      if (!was_ready || advanced) {
        out.send("WATCHDOG=1");
        ++pets_;
      } else {
        ++withheld_;
      }
      if (ready_sent_) {
        last_ticks_ = ticks;
        have_ticks_ = true;
      }
      // From now, not from the missed due time: a late check does not cause a burst of pets.
      next_pet_ns_ = now_ns + pet_period_ns();
    }
    if (next_pet_ns_ < next) next = next_pet_ns_;
  }
  return next;
}

void LoopProbe::attach(Counter counter) {
  std::lock_guard<std::mutex> lock(mutex_);
  counter_ = std::move(counter);
}

void LoopProbe::detach() {
  std::lock_guard<std::mutex> lock(mutex_);
  counter_ = nullptr;
}

void LoopProbe::set_status(std::string status) {
  std::lock_guard<std::mutex> lock(mutex_);
  status_ = std::move(status);
}

std::uint64_t LoopProbe::ticks() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::uint64_t t = 0;
  if (counter_ && counter_(&t)) last_ = t;
  return last_;
}

std::string LoopProbe::status() {
  std::lock_guard<std::mutex> lock(mutex_);
  return status_;
}

namespace {
std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

Supervisor::Supervisor(Notifier& notifier, std::int64_t watchdog_interval_ns, Hooks hooks)
    : notifier_(notifier), interval_ns_(watchdog_interval_ns), hooks_(std::move(hooks)) {
  thread_ = std::thread([this] { run(); });
}

Supervisor::~Supervisor() { stop(); }

void Supervisor::run() {
  WatchdogLogic logic(interval_ns_, now_ns());
  constexpr std::int64_t kMaxSleepNs = 50'000'000;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    lock.unlock();
    const std::uint64_t ticks = hooks_.ticks ? hooks_.ticks() : 0;
    const bool ready = hooks_.ready ? hooks_.ready() : false;
    const std::string status = hooks_.status ? hooks_.status() : std::string();
    const std::int64_t t = now_ns();
    const std::int64_t next = logic.poll(t, ticks, ready, status, notifier_);
    pets_.store(logic.pets());
    ready_.store(logic.ready_sent());
    const std::int64_t sleep_ns = std::min(std::max<std::int64_t>(next - t, 1'000'000), kMaxSleepNs);
    lock.lock();
    cv_.wait_for(lock, std::chrono::nanoseconds(sleep_ns), [this] { return stop_; });
  }
}

void Supervisor::stop(const std::string& status) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopped_) return;
    stop_ = true;
    stopped_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  notifier_.send(status.empty() ? "STOPPING=1" : "STOPPING=1\nSTATUS=" + status);
}

}  // namespace tensorhap::daemon
