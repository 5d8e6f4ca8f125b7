// systemd's service notification protocol (sd_notify(3)) and the watchdog supervisor of tensorhapd. Non-RT only:
// nothing here may be called from the loop thread. The supervisor runs on its own ordinary (SCHED_OTHER) thread,
// reads the loop's tick counter and sends WATCHDOG=1 only while that counter advances, so a stuck loop (a tick that
// never returns, a rig call that blocks) stops the petting and systemd restarts the service (WatchdogSec=).
//
// The protocol is implemented here (a datagram to $NOTIFY_SOCKET, "@name" meaning the abstract name "\0name")
// rather than with libsystemd, so the daemon keeps no extra run-time dependency and the tests can listen on the
// socket themselves (tests/deploy/).
#pragma once

#include <sys/types.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>

namespace tensorhap::daemon {

/// Where notifications go. send() returns whether the message left (false: no socket, or the send failed).
class Notifier {
 public:
  virtual ~Notifier() = default;
  virtual bool send(std::string_view message) noexcept = 0;
  virtual bool enabled() const noexcept = 0;
};

/// The real one: an AF_UNIX SOCK_DGRAM socket to the address in $NOTIFY_SOCKET ("/path" or "@abstract").
/// Without $NOTIFY_SOCKET (not started by systemd, or Type= other than notify) it is disabled and send() is a no-op.
class SocketNotifier final : public Notifier {
 public:
  /// Reads `notify_socket` (normally getenv("NOTIFY_SOCKET"); nullptr or "" disables). An unsupported address
  /// (neither '/' nor '@', or too long for sun_path) disables it and sets error().
  explicit SocketNotifier(const char* notify_socket);
  ~SocketNotifier() override;
  SocketNotifier(const SocketNotifier&) = delete;
  SocketNotifier& operator=(const SocketNotifier&) = delete;
  bool send(std::string_view message) noexcept override;
  bool enabled() const noexcept override { return fd_ >= 0; }
  /// Why the notifier is disabled although $NOTIFY_SOCKET was set ("" otherwise).
  const std::string& error() const noexcept { return error_; }

 private:
  int fd_ = -1;
  std::string address_;  // sun_path bytes ('\0' first for an abstract name)
  std::string error_;
};

/// The watchdog interval systemd asks for: $WATCHDOG_USEC, honoured only when $WATCHDOG_PID is unset or is `pid`
/// (sd_watchdog_enabled(3)). 0 when the watchdog is off or the values do not parse.
std::int64_t watchdog_interval_ns(const char* watchdog_usec, const char* watchdog_pid, pid_t pid) noexcept;

/// The supervisor's decisions, pure (time and the counter are inputs, so tests drive it with synthetic time).
///   - READY=1 once, the first time `ready` is true (the loop is running and the rig reports ready);
///   - before READY (start-up: bank mapping, CAN start-up, memory locking), WATCHDOG=1 every interval/2 whatever
///     the counter: a start-up that hangs is TimeoutStartSec='s business;
///   - after READY, WATCHDOG=1 every interval/2, but only when the tick counter is larger than at the previous
///     check: once the counter stalls, the next check (at most interval/2 later) sends nothing, so systemd, which
///     waits a whole interval after the last WATCHDOG=1, fires at most 1.5 intervals after the stall. Petting
///     resumes if the counter advances again: a stall shorter than WatchdogSec is tolerated, a longer one has
///     already been acted on by systemd;
///   - STATUS=... every status period (when status text is given).
/// With a zero interval it never pets (and still sends READY and STATUS).
class WatchdogLogic {
 public:
  WatchdogLogic(std::int64_t interval_ns, std::int64_t start_ns, std::int64_t status_period_ns = 1'000'000'000);
  /// One check at now_ns with the current counter; sends what is due through `out`. Returns the time of the next
  /// thing due (the caller sleeps until then, or until it is woken).
  std::int64_t poll(std::int64_t now_ns, std::uint64_t ticks, bool ready, const std::string& status, Notifier& out);
  std::int64_t pet_period_ns() const noexcept { return interval_ns_ / 2; }
  std::uint64_t pets() const noexcept { return pets_; }
  std::uint64_t withheld() const noexcept { return withheld_; }  ///< checks that found the counter stalled
  bool ready_sent() const noexcept { return ready_sent_; }

 private:
  std::int64_t interval_ns_;
  std::int64_t status_period_ns_;
  std::int64_t next_pet_ns_;
  std::int64_t next_status_ns_;
  std::uint64_t last_ticks_ = 0;
  bool have_ticks_ = false;
  bool ready_sent_ = false;
  std::uint64_t pets_ = 0;
  std::uint64_t withheld_ = 0;
};

/// What the supervisor watches, shared between the main thread (which attaches the loop once it exists, marks it
/// ready and sets the status text) and the supervisor thread. Mutex-protected: neither side is real-time. Detach
/// before the loop is destroyed (tensorhapd does it with a scope guard, exceptions included).
class LoopProbe {
 public:
  using Counter = std::function<bool(std::uint64_t* ticks)>;  ///< false: no consistent value this time
  void attach(Counter counter);
  void detach();
  void set_ready() noexcept { ready_.store(true); }
  void set_status(std::string status);
  /// The counter's latest value (the previous one while detached or when the counter gives none).
  std::uint64_t ticks();
  bool ready() const noexcept { return ready_.load(); }
  std::string status();

 private:
  std::mutex mutex_;
  Counter counter_;
  std::uint64_t last_ = 0;
  std::string status_;
  std::atomic<bool> ready_{false};
};

/// The supervisor thread: polls WatchdogLogic at least every 50 ms (READY is sent within 50 ms of `ready()`
/// becoming true) and at every pet time. `ticks`, `ready` and `status` are called on the supervisor thread: they
/// must be safe to call concurrently with the loop (e.g. PeriodicLoop::counters(), a telemetry snapshot).
/// stop() (or the destructor) sends STOPPING=1 and joins.
class Supervisor {
 public:
  struct Hooks {
    std::function<std::uint64_t()> ticks;
    std::function<bool()> ready;
    std::function<std::string()> status;  // may be empty
  };
  Supervisor(Notifier& notifier, std::int64_t watchdog_interval_ns, Hooks hooks);
  ~Supervisor();
  Supervisor(const Supervisor&) = delete;
  Supervisor& operator=(const Supervisor&) = delete;
  /// Stops petting, sends STOPPING=1 with `status` (if not empty) and joins. Idempotent.
  void stop(const std::string& status = "");
  std::uint64_t pets() const noexcept { return pets_.load(); }
  bool ready_sent() const noexcept { return ready_.load(); }

 private:
  void run();
  Notifier& notifier_;
  std::int64_t interval_ns_;
  Hooks hooks_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  bool stopped_ = false;
  std::atomic<std::uint64_t> pets_{0};
  std::atomic<bool> ready_{false};
  std::thread thread_;
};

}  // namespace tensorhap::daemon
