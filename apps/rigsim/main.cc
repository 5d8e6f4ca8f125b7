// tensorhap-rigsim: the rig on the other side of the bus. Simulated CiA 402 amplifiers (drivers/rigsim) on a
// SocketCAN interface, driving the sim rig's dynamics and scripted hand, with scheduled faults.
//
//   tensorhap-rigsim --config config/rigs/vcan.toml [--interface vcan0] [--nodes 1,2,3]
//                    [--fault "2.0 heartbeat-stop node=2" ...] [--fault-file FILE] [--duration S] [--log FILE]
//
// Loop: ppoll() on the socket with a timeout to the next simulation event (at most 1 ms, so the physics and the
// hand keep pace), every received frame into the simulation, then its outbox onto the bus. Error frames (bus-off,
// error passive) go out through a second raw socket with CAN_ERR_FLAG set, which vcan delivers to sockets that
// set CAN_RAW_ERR_FILTER. A `die` fault raises SIGKILL. On a kernel without SocketCAN it fails at once with one
// line. Exit codes: 0 done (duration or SIGINT/SIGTERM), 1 bus or system error, 2 bad arguments or config.
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rigsim/rigsim_config.h"
#include "tensorhap/rigsim/fault_script.h"
#include "tensorhap/rigsim/rig_simulation.h"
#include "tensorhap/socketcan/can_socket.h"

using namespace tensorhap;

static_assert(rigsim::can_error::kControllerClass == CAN_ERR_CRTL);
static_assert(rigsim::can_error::kBusOffClass == CAN_ERR_BUSOFF);
static_assert(rigsim::can_error::kRestartedClass == CAN_ERR_RESTARTED);
static_assert(rigsim::can_error::kCrtlRxWarning == CAN_ERR_CRTL_RX_WARNING);
static_assert(rigsim::can_error::kCrtlTxWarning == CAN_ERR_CRTL_TX_WARNING);
static_assert(rigsim::can_error::kCrtlRxPassive == CAN_ERR_CRTL_RX_PASSIVE);
static_assert(rigsim::can_error::kCrtlTxPassive == CAN_ERR_CRTL_TX_PASSIVE);
static_assert(rigsim::can_error::kCrtlActive == CAN_ERR_CRTL_ACTIVE);
static_assert(rigsim::can_error::kDlc == CAN_ERR_DLC);

namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) { g_stop.store(true); }

std::int64_t monotonic_ns() noexcept {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// A raw CAN socket for error frames only (CanSocket sends 11-bit data frames). Bound to the interface, sends
// nothing else and reads nothing (CAN_RAW_FILTER empty).
class ErrorFrameSender {
 public:
  explicit ErrorFrameSender(const std::string& interface) {
    fd_ = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd_ < 0) fail(interface, "socket(PF_CAN, SOCK_RAW, CAN_RAW)");
    ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, nullptr, 0);
    ifreq ifr{};
    std::strncpy(ifr.ifr_name, interface.c_str(), IFNAMSIZ - 1);
    if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) fail(interface, "SIOCGIFINDEX");
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) fail(interface, "bind");
  }
  ~ErrorFrameSender() {
    if (fd_ >= 0) ::close(fd_);
  }
  ErrorFrameSender(const ErrorFrameSender&) = delete;
  ErrorFrameSender& operator=(const ErrorFrameSender&) = delete;

  /// Sends an error frame: can_id = CAN_ERR_FLAG | classes. False (errno kept) when the kernel refused it.
  bool send(const canopen::CanFrame& f) noexcept {
    can_frame cf{};
    cf.can_id = CAN_ERR_FLAG | (f.id & CAN_ERR_MASK);
    cf.len = CAN_ERR_DLC;
    std::memcpy(cf.data, f.data, 8);
    return ::send(fd_, &cf, sizeof cf, MSG_DONTWAIT) == static_cast<ssize_t>(sizeof cf);
  }

 private:
  [[noreturn]] void fail(const std::string& interface, const char* call) {
    const int e = errno;
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    throw std::runtime_error("rigsim: " + interface + ": " + call + ": " + std::strerror(e) +
                             (e == EAFNOSUPPORT ? " (EAFNOSUPPORT: this kernel has no SocketCAN)" : ""));
  }
  int fd_ = -1;
};

class Log {
 public:
  explicit Log(const std::string& path) {
    if (path.empty()) return;
    file_.open(path, std::ios::out | std::ios::trunc);
    if (!file_) throw std::runtime_error("--log: cannot open " + path + ": " + std::strerror(errno));
  }
  void line(double t_s, const std::string& what) {
    if (!file_.is_open()) return;
    char stamp[32];
    std::snprintf(stamp, sizeof stamp, "%10.6f ", t_s);
    file_ << stamp << what << '\n';
    file_.flush();  // a `die` fault must not lose the last lines
  }
  bool enabled() const { return file_.is_open(); }

 private:
  std::ofstream file_;
};

struct NodeView {
  canopen::NmtState nmt = canopen::NmtState::kUnknown;
  canopen::DriveState drive = canopen::DriveState::kUnknown;
  std::uint32_t boot_ups = 0, emcys = 0, consumer_timeouts = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tensorhap-rigsim: simulated CiA 402 amplifiers and the rig's dynamics on a SocketCAN interface"};
  std::string config_path, interface, nodes_text, fault_file, log_path;
  std::vector<std::string> fault_lines;
  double duration_s = 0.0;
  app.add_option("--config", config_path, "rig file with [rig.can] and [rig.sim] (config/rigs/vcan.toml)")->required();
  app.add_option("--interface", interface, "CAN interface (default: rig.can.interface)");
  app.add_option("--nodes", nodes_text, "simulate only these node ids, e.g. 1,2 (default: rig.can.node_ids)");
  app.add_option("--fault", fault_lines, "a fault: '<t_s> <kind> [key=value ...]' (repeatable)");
  app.add_option("--fault-file", fault_file, "a fault script, one fault a line");
  app.add_option("--duration", duration_s, "seconds to run (0: until SIGINT/SIGTERM)")->check(CLI::NonNegativeNumber);
  app.add_option("--log", log_path, "write events (faults, NMT and drive state changes, EMCYs) to this file");
  CLI11_PARSE(app, argc, argv);

  // ---- Configuration (exit 2 on any error, one line).
  rigsim_app::RigsimConfig config;
  std::unique_ptr<rt::Device> device;
  std::unique_ptr<rigsim::RigSimulation> sim;
  std::vector<socketcan::Filter> filters;
  std::optional<Log> log;
  try {
    config = rigsim_app::load_rigsim_config(config_path);
    if (interface.empty()) interface = config.rig.can.interface;
    std::vector<rigsim::FaultEvent> faults;
    for (std::size_t i = 0; i < fault_lines.size(); ++i)
      faults.push_back(rigsim::parse_fault_line(fault_lines[i], "--fault #" + std::to_string(i + 1)));
    if (!fault_file.empty())
      for (const rigsim::FaultEvent& e : rigsim::load_fault_script(fault_file)) faults.push_back(e);
    device = rt::make_device(config.rig.device);
    const std::vector<std::uint8_t> only =
        nodes_text.empty() ? std::vector<std::uint8_t>{} : rigsim_app::parse_node_list(nodes_text);
    rigsim::RigSimulationConfig rc = rigsim_app::simulation_config(config, only);
    rc.faults = faults;
    // Kernel filters for what CiA 402 drives consume, as a real drive's CAN controller filters in hardware: NMT,
    // SYNC, their RPDOs and SDO requests, and the master's heartbeat. Everything else (a cangen flood, the other
    // drives' traffic) never costs the simulator a system call.
    for (std::uint32_t id :
         {canopen::cob::kNmtId, canopen::cob::kSyncId, canopen::cob::heartbeat(config.rig.can.master.master_node_id)})
      filters.push_back({id, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG});
    for (const rigsim::DriveNodeConfig& n : rc.nodes) {
      for (int p = 1; p <= 4; ++p)
        filters.push_back({canopen::cob::rpdo(p, n.node_id), CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG});
      filters.push_back({canopen::cob::sdo_rx(n.node_id), CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG});
    }
    sim = std::make_unique<rigsim::RigSimulation>(*device, config.rig.sim, std::move(rc));
    log.emplace(log_path);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-rigsim: %s\n", e.what());
    return 2;
  }

  // ---- The bus (exit 1: no SocketCAN, no such interface, ...).
  std::unique_ptr<socketcan::CanSocket> bus;
  std::unique_ptr<ErrorFrameSender> error_sender;
  try {
    socketcan::SocketConfig sc;
    sc.interface = interface;
    sc.error_frames = false;  // the simulated drives do not listen to controller errors
    sc.receive_own = false;
    sc.filters = filters;
    bus = std::make_unique<socketcan::CanSocket>(sc);
    bool need_error_frames = false;
    for (const rigsim::FaultEvent& e : sim->faults())
      need_error_frames = need_error_frames || e.kind == rigsim::FaultKind::kBusOff ||
                          e.kind == rigsim::FaultKind::kErrorPassive || e.kind == rigsim::FaultKind::kErrorActive;
    if (need_error_frames) error_sender = std::make_unique<ErrorFrameSender>(interface);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-rigsim: %s\n", e.what());
    return 1;
  }

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  const std::int64_t t0 = monotonic_ns();
  const std::int64_t end_ns =
      duration_s > 0 ? t0 + static_cast<std::int64_t>(duration_s * 1e9) : std::numeric_limits<std::int64_t>::max();
  sim->start(t0);
  std::fprintf(stderr, "tensorhap-rigsim: %zu drive(s) on %s, %zu fault(s) scheduled\n", sim->node_count(),
               interface.c_str(), sim->faults().size());
  auto seconds = [t0](std::int64_t t) { return static_cast<double>(t - t0) * 1e-9; };
  std::vector<NodeView> views(sim->node_count());
  std::size_t faults_logged = 0;
  std::uint64_t sent = 0, received = 0, send_busy = 0, send_errors = 0;
  std::optional<rigsim::OutFrame> pending;  // a frame the socket was too busy for: retried first
  int exit_code = 0;

  auto log_changes = [&](std::int64_t t) {
    if (!log->enabled()) return;
    while (faults_logged < sim->faults_applied())
      log->line(seconds(t), "fault: " + rigsim::describe(sim->faults()[faults_logged++]));
    for (std::size_t i = 0; i < sim->node_count(); ++i) {
      const rigsim::DriveNode& n = sim->node(i);
      NodeView& v = views[i];
      const std::string who = "node " + std::to_string(n.node_id()) + ": ";
      if (n.stats().boot_ups != v.boot_ups) log->line(seconds(t), who + "boot-up");
      if (n.nmt_state() != v.nmt) log->line(seconds(t), who + "NMT " + canopen::to_string(n.nmt_state()));
      if (n.drive_state() != v.drive) log->line(seconds(t), who + "drive " + canopen::to_string(n.drive_state()));
      if (n.stats().consumer_timeouts != v.consumer_timeouts) log->line(seconds(t), who + "master heartbeat lost");
      if (n.stats().emcys != v.emcys) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "EMCY sent (now 0x603F = 0x%04X, 0x1001 = 0x%02X)", n.error_code(),
                      n.error_register());
        log->line(seconds(t), who + buf);
      }
      v = NodeView{n.nmt_state(), n.drive_state(), n.stats().boot_ups, n.stats().emcys, n.stats().consumer_timeouts};
    }
  };

  auto flush_outbox = [&]() -> bool {
    rigsim::OutFrame f;
    while (pending || sim->outbox().pop(f)) {
      if (pending) {
        f = *pending;
        pending.reset();
      }
      if (f.error_frame) {
        if (!error_sender || !error_sender->send(f.frame)) ++send_errors;
        continue;
      }
      const socketcan::SendResult r = bus->send(f.frame);
      if (r == socketcan::SendResult::kSent) {
        ++sent;
      } else if (r == socketcan::SendResult::kBusy) {
        ++send_busy;
        pending = f;  // the socket is full: try again after the next wait
        return true;
      } else {
        ++send_errors;
        if (r == socketcan::SendResult::kDown) return false;
      }
    }
    return true;
  };

  while (!g_stop.load()) {
    const std::int64_t now = monotonic_ns();
    if (now >= end_ns) break;
    // Wait for a frame or the next event, at most 1 ms (physics and hand pace), at once when a send is pending.
    std::int64_t wait_ns = std::min<std::int64_t>(sim->next_event_ns() - now, 1'000'000);
    wait_ns = std::min(wait_ns, end_ns - now);
    if (pending) wait_ns = std::min<std::int64_t>(wait_ns, 100'000);
    if (wait_ns < 0) wait_ns = 0;
    pollfd pfd{bus->fd(), POLLIN, 0};
    const timespec ts{static_cast<time_t>(wait_ns / 1'000'000'000), static_cast<long>(wait_ns % 1'000'000'000)};
    const int pr = ::ppoll(&pfd, 1, &ts, nullptr);
    if (pr < 0 && errno != EINTR) {
      std::fprintf(stderr, "tensorhap-rigsim: %s: ppoll: %s\n", interface.c_str(), std::strerror(errno));
      exit_code = 1;
      break;
    }
    // Everything readable now, each at the time it is handled (bounded, so timers still run under a flood).
    for (int i = 0; i < 256; ++i) {
      socketcan::RxFrame rx;
      const socketcan::ReceiveResult r = bus->receive(&rx);
      if (r == socketcan::ReceiveResult::kFrame) {
        ++received;
        sim->on_frame(rx.frame, monotonic_ns());
      } else if (r == socketcan::ReceiveResult::kError) {
        std::fprintf(stderr, "tensorhap-rigsim: %s: receive failed: %s\n", interface.c_str(),
                     std::strerror(bus->last_receive_errno()));
        exit_code = 1;
        break;
      } else if (r == socketcan::ReceiveResult::kNone) {
        break;
      }
    }
    if (exit_code != 0) break;
    const std::int64_t t = monotonic_ns();
    sim->poll(t);
    log_changes(t);
    if (sim->die_requested()) {
      flush_outbox();
      if (log->enabled()) log->line(seconds(t), "die: raising SIGKILL");
      std::fprintf(stderr, "tensorhap-rigsim: die fault at %.3f s: SIGKILL\n", seconds(t));
      std::fflush(stderr);
      ::raise(SIGKILL);
    }
    if (!flush_outbox()) {
      std::fprintf(stderr, "tensorhap-rigsim: %s is down\n", interface.c_str());
      exit_code = 1;
      break;
    }
  }
  const std::int64_t t_end = monotonic_ns();
  log_changes(t_end);
  std::fprintf(stderr,
               "tensorhap-rigsim: %.3f s, %llu frames received, %llu sent, %llu busy, %llu send errors, "
               "%llu outbox overflows, %llu TPDOs dropped, %llu delayed, %zu of %zu faults applied\n",
               seconds(t_end), static_cast<unsigned long long>(received), static_cast<unsigned long long>(sent),
               static_cast<unsigned long long>(send_busy), static_cast<unsigned long long>(send_errors),
               static_cast<unsigned long long>(sim->outbox().dropped()),
               static_cast<unsigned long long>(sim->tpdos_dropped()),
               static_cast<unsigned long long>(sim->tpdos_delayed()), sim->faults_applied(), sim->faults().size());
  return exit_code;
}
