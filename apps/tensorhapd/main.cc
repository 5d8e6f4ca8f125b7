// tensorhapd: the real-time haptic controller. Loads a rig config and a scene's tools, maps the scene's tensor
// bank, and runs the 1 kHz loop (SCHED_FIFO thread, memory locked, cpu_dma_latency held, per realtime policy) on
// the configured rig, publishing every tick to shared-memory telemetry. A non-RT thread drains the telemetry ring
// into a CSV trace; at the end it prints a summary and writes it as JSON.
//
//   tensorhapd --config config/rigs/sim.toml --scene config/scenes/liver.toml [--bank FILE] [--duration 10]
//              [--out DIR] [--realtime enforce|ignore] [--check-config]
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>

#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rt/controller.h"
#include "tensorhap/rt/periodic.h"
#include "tensorhap/rt/telemetry.h"
#include "tensorhap/util/sha256.h"
#include "tensorhapd/config.h"
#include "tensorhapd/notify.h"

namespace fs = std::filesystem;
using namespace tensorhap;

namespace {

std::int64_t monotonic_ns() noexcept {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

std::atomic<rt::PeriodicLoop*> g_loop{nullptr};
extern "C" void on_signal(int) {
  if (rt::PeriodicLoop* l = g_loop.load()) l->request_stop();
}

// The RT task: one controller step per tick, then the sample into telemetry (wait-free). The contact set goes to a
// second, snapshot-only segment (a 2.1 kB seqlocked copy per tick; too big to be worth a ring slot per tick).
class HapticTask final : public rt::Task {
 public:
  HapticTask(const rt::Controller& c, rt::ControllerState* s, rt::TelemetryWriter<rt::TickSample>* t,
             rt::TelemetryWriter<rt::ContactSample>* contacts)
      : controller_(c), state_(s), telemetry_(t), contacts_(contacts) {}
  void on_start(std::int64_t first_deadline_ns) noexcept override {
    first_deadline_ns_ = first_deadline_ns;
    // Effective where Eigen's assertions are compiled in (EIGEN_RUNTIME_NO_MALLOC, no NDEBUG): any heap use by
    // Eigen on this thread then aborts. controller_no_alloc_test proves step() allocates nothing at all.
#ifdef EIGEN_RUNTIME_NO_MALLOC
    Eigen::internal::set_is_malloc_allowed(false);
#endif
  }
  void tick(const rt::TickInfo& info) noexcept override {
    controller_.step(info.deadline_ns, info.overrun_fault, state_);
    // The loop's statistics as readers see them, from TickInfo alone (the loop's own counters are only safe to
    // read after join): a streak > 0 means the previous tick overran, each overrun is seen once that way.
    if (info.overrun_streak > 0) ++overruns_;
    rt::TickSample& o = state_->sample;
    o.wake_jitter_ns = info.wake_ns - info.deadline_ns;
    o.overruns = overruns_;
    const std::int64_t deadlines = (info.deadline_ns - first_deadline_ns_) / info.period_ns;
    o.skipped_deadlines =
        deadlines > static_cast<std::int64_t>(info.tick) ? static_cast<std::uint64_t>(deadlines) - info.tick : 0;
    telemetry_->push(o);
    telemetry_->publish(o);
    contacts_->publish(state_->contacts);
  }
  void on_stop() noexcept override {
#ifdef EIGEN_RUNTIME_NO_MALLOC
    Eigen::internal::set_is_malloc_allowed(true);
#endif
  }

 private:
  const rt::Controller& controller_;
  rt::ControllerState* state_;
  rt::TelemetryWriter<rt::TickSample>* telemetry_;
  rt::TelemetryWriter<rt::ContactSample>* contacts_;
  std::int64_t first_deadline_ns_ = 0;
  std::uint64_t overruns_ = 0;
};

// The value of "key": "..." after the first occurrence of `section` in the provenance JSON ("" if absent).
std::string provenance_field(std::string_view json, std::string_view section, std::string_view key) {
  const auto s = json.find("\"" + std::string(section) + "\"");
  if (s == std::string_view::npos) return "";
  const auto k = json.find("\"" + std::string(key) + "\": \"", s);
  if (k == std::string_view::npos) return "";
  const auto b = k + key.size() + 5;
  const auto e = json.find('"', b);
  return e == std::string_view::npos ? "" : std::string(json.substr(b, e - b));
}

// Refuses a bank built from another version of the scene or mesh: the loop would render the wrong organ.
void check_bank_fresh(const bank::Bank& b, const fs::path& scene) {
  const std::string want = provenance_field(b.provenance(), "scene", "sha256");
  const std::string have = sha256_file(scene);
  if (want != have)
    throw std::runtime_error(b.name() + ": stale: built from a scene with sha256 " + want.substr(0, 12) + "…, " +
                             scene.string() + " is now " + have.substr(0, 12) +
                             "…: rebuild it with tensorhap-build build " + scene.string());
  const fs::path mesh = provenance_field(b.provenance(), "mesh", "path");
  const std::string mesh_want = provenance_field(b.provenance(), "mesh", "sha256");
  if (!mesh.empty() && fs::exists(mesh) && sha256_file(mesh) != mesh_want)
    throw std::runtime_error(b.name() + ": stale: the mesh " + mesh.string() + " changed since the bank was built");
}

double us(std::int64_t ns) { return 1e-3 * static_cast<double>(ns); }

struct Percentiles {
  double p50, p99, p999, max;
};
Percentiles pct(const rt::LatencyHistogram& h) {
  return {us(h.percentile(50)), us(h.percentile(99)), us(h.percentile(99.9)), us(h.max())};
}

std::string fault_names(std::uint32_t bits) {
  char buf[256];
  rt::describe(bits, buf, sizeof buf);
  return bits ? buf : "none";
}

void write_csv_header(std::ostream& o, int tools) {
  o << "tick,t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,fx_model_N,fy_model_N,fz_model_N,fx_N,fy_N,fz_N,tau0_Nm,tau1_Nm,"
       "tau2_Nm";
  for (int t = 0; t < tools; ++t) o << ",tool" << t << "_points,tool" << t << "_indentation_m";
  o << ",faults,contact_status,enable,live,passivity_energy_J,passivity_damping_Ns_per_m";
  for (int s = 0; s < rt::kNumStages; ++s) o << "," << rt::stage_name(s) << "_us";
  o << ",wake_jitter_us,overruns,skipped_deadlines\n";
}

void write_csv_row(std::ostream& o, const rt::TickSample& s, int tools, std::int64_t t0_ns) {
  char buf[128];
  o << s.tick << ',' << 1e-9 * static_cast<double>(s.t_ns - t0_ns);
  auto put3 = [&](const double* v) {
    for (int i = 0; i < 3; ++i) {
      std::snprintf(buf, sizeof buf, ",%.9g", v[i]);
      o << buf;
    }
  };
  put3(s.x_device_m);
  put3(s.v_device_m_s);
  put3(s.f_model_N);
  put3(s.f_out_N);
  put3(s.tau_motor_Nm);
  for (int t = 0; t < tools; ++t) {
    std::snprintf(buf, sizeof buf, ",%d,%.9g", s.points[t], s.indentation_m[t]);
    o << buf;
  }
  o << ',' << s.faults << ',' << s.contact_status << ',' << int{s.enable} << ',' << int{s.live};
  std::snprintf(buf, sizeof buf, ",%.6g,%.6g", s.passivity_energy_J, s.passivity_damping_Ns_per_m);
  o << buf;
  for (int i = 0; i < rt::kNumStages; ++i) {
    std::snprintf(buf, sizeof buf, ",%.3f", 1e-3 * s.stage_ns[i]);
    o << buf;
  }
  std::snprintf(buf, sizeof buf, ",%.3f,%llu,%llu\n", 1e-3 * static_cast<double>(s.wake_jitter_ns),
                static_cast<unsigned long long>(s.overruns), static_cast<unsigned long long>(s.skipped_deadlines));
  o << buf;
}

int run(int argc, char** argv) {
  CLI::App app{"tensorhapd: the real-time haptic controller (docs/ARCHITECTURE.md, docs/config.md)"};
  fs::path config_path, scene_path, bank_path, out_dir = "tensorhapd-out";
  double duration_s = 10.0;
  std::string realtime;
  bool check_only = false;
  app.add_option("--config", config_path, "rig config (config/rigs/*.toml)")->required();
  app.add_option("--scene", scene_path, "scene whose bank and tools to use (config/scenes/*.toml)")->required();
  app.add_option("--bank", bank_path, "tensor bank (default: <scene dir>/<scene name>.bank)");
  app.add_option("--duration", duration_s, "seconds to run (0: until SIGINT/SIGTERM)")->check(CLI::NonNegativeNumber);
  app.add_option("--out", out_dir, "where summary.json and trace.csv go");
  bool no_trace = false;
  app.add_flag("--no-trace", no_trace,
               "write no trace.csv (about 200 bytes per tick: 17 GB a day at 1 kHz); summary.json is still written");
  app.add_option("--realtime", realtime, "override the config's realtime policy")
      ->check(CLI::IsMember({"enforce", "ignore"}));
  app.add_flag("--check-config", check_only, "validate config, scene tools and bank, then exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  // ---- systemd (Type=notify, WatchdogSec=): READY=1 once the loop runs and the rig reports ready, WATCHDOG=1 from
  // the supervisor thread (never the RT thread) only while the loop's tick counter advances (notify.h). Without
  // $NOTIFY_SOCKET this sends nothing.
  daemon::SocketNotifier notifier(std::getenv("NOTIFY_SOCKET"));
  if (!notifier.error().empty()) std::printf("tensorhapd: warning: %s\n", notifier.error().c_str());
  daemon::LoopProbe probe;
  std::unique_ptr<daemon::Supervisor> supervisor;
  if (!check_only && notifier.enabled())
    supervisor = std::make_unique<daemon::Supervisor>(
        notifier, daemon::watchdog_interval_ns(std::getenv("WATCHDOG_USEC"), std::getenv("WATCHDOG_PID"), getpid()),
        daemon::Supervisor::Hooks{[&probe] { return probe.ticks(); }, [&probe] { return probe.ready(); },
                                  [&probe] { return probe.status(); }});

  // ---- Setup (may allocate and throw).
  daemon::RigConfig cfg = daemon::load_rig_config(config_path);
  if (!realtime.empty())
    cfg.realtime.policy = realtime == "enforce" ? rt::RealtimePolicy::kEnforce : rt::RealtimePolicy::kIgnore;
  const daemon::SceneTools scene_tools = daemon::load_scene_tools(scene_path);
  if (bank_path.empty()) bank_path = scene_path.parent_path() / (scene_path.stem().string() + ".bank");
  const bank::Bank bank = bank::Bank::open(bank_path, /*populate=*/true);
  check_bank_fresh(bank, scene_path);
  const rt::ContactModel model(bank);
  // The same helpers the tests and the HIL replay use: tools coupled to the handle, mounts, frame.
  const std::vector<rt::ToolSpec> specs = daemon::tool_specs(scene_tools, cfg);
  const rt::ControllerConfig cc = daemon::controller_config(cfg, scene_tools);
  const rt::ContactSolver solver(model, cfg.contact, specs);
  const std::unique_ptr<rt::Device> device = rt::make_device(cfg.device);
  std::unique_ptr<rt::Rig> rig_owner;
  if (cfg.rig_kind == "can") {
    for (const std::string& w : cfg.can.master.warnings()) std::printf("tensorhapd: warning: %s\n", w.c_str());
    if (!check_only) rig_owner = std::make_unique<can::CanRig>(cfg.can, can::make_socketcan_transport(cfg.can));
  } else {
    drivers::SimRigConfig sim = cfg.sim;
    sim.clock_from_first_read = true;  // the script starts at the loop's first tick, after its real-time set-up
    rig_owner = std::make_unique<drivers::SimRig>(*device, std::move(sim));
  }
  if (check_only) {
    std::printf("tensorhapd: config, scene tools and bank are valid (rig %s)\n", cfg.rig_kind.c_str());
    return 0;
  }
  rt::Rig& rig = *rig_owner;
  const rt::Controller controller(*device, rig, solver, cc, &monotonic_ns);
  auto state = std::make_unique<rt::ControllerState>(model, cfg.safety);
  std::printf("tensorhapd: %s (%zu stored nodes, %zu candidates, %s), %zu tool(s), device %s, rig %s, %.0f Hz\n",
              bank_path.c_str(), model.num_stored(), bank.candidates().size(),
              bank.precision() == bank::Precision::kFloat32 ? "float32" : "float64", specs.size(), device->name(),
              rig.name(), cfg.realtime.rate_hz);
  fs::create_directories(out_dir);
  rt::TelemetryWriter<rt::TickSample> telemetry(cfg.telemetry);
  rt::TelemetryWriter<rt::ContactSample> contacts(daemon::contacts_telemetry(cfg.telemetry));
  rt::PeriodicLoop loop(cfg.realtime);
  HapticTask task(controller, state.get(), &telemetry, &contacts);
  probe.set_status("starting: rig " + std::string(rig.name()));
  probe.attach([&loop](std::uint64_t* ticks) {
    rt::LoopCounters lc;
    if (!loop.counters(&lc)) return false;
    *ticks = lc.ticks;
    return true;
  });
  struct Detach {
    daemon::LoopProbe& p;
    ~Detach() { p.detach(); }
  } detach_probe{probe};  // before `loop` goes away, exceptions included

  // ---- The non-RT side: drain the ring into the CSV while the loop runs (never touches the RT state).
  std::ofstream csv;
  if (!no_trace) {
    csv.open(out_dir / "trace.csv.tmp");
    if (!csv) throw std::runtime_error((out_dir / "trace.csv.tmp").string() + ": cannot open for writing");
    write_csv_header(csv, static_cast<int>(specs.size()));
  }
  rt::TelemetryReader<rt::TickSample> reader(cfg.telemetry.name);
  std::uint64_t traced = 0;
  std::int64_t t0_ns = 0;
  auto drain = [&] {
    rt::TickSample s;
    while (reader.next(&s)) {
      if (no_trace) continue;  // the ring is still drained: its missed() count stays meaningful
      if (traced == 0) t0_ns = s.t_ns;
      write_csv_row(csv, s, static_cast<int>(specs.size()), t0_ns);
      ++traced;
    }
  };

  g_loop.store(&loop);
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  rig.start(monotonic_ns());
  rt::LoopLimits limits;
  limits.max_duration_ns = static_cast<std::int64_t>(duration_s * 1e9);
  loop.start(task, limits);
  std::printf("tensorhapd: running: %s\n", loop.report().summary().c_str());
  for (const auto& w : loop.report().warnings) std::printf("tensorhapd: warning: %s\n", w.c_str());
  std::fflush(stdout);
  std::int64_t next_status_ns = 0;
  while (loop.running()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    drain();
    rt::TickSample snap;
    const bool have = reader.snapshot(&snap);
    if (have && snap.rig_ok && !probe.ready()) probe.set_ready();
    if (have && monotonic_ns() >= next_status_ns) {
      probe.set_status("running: tick " + std::to_string(snap.tick) + ", faults " + fault_names(snap.faults) +
                       (snap.rig_ok ? ", rig ok" : ", rig not ok") + (snap.live ? ", live" : ""));
      next_status_ns = monotonic_ns() + 250'000'000;  // fresher than the supervisor's 1 s STATUS= period
    }
  }
  if (supervisor) supervisor->stop("stopping");
  loop.join();
  g_loop.store(nullptr);
  drain();
  rig.stop();
  if (!no_trace) {
    csv.close();
    fs::rename(out_dir / "trace.csv.tmp", out_dir / "trace.csv");
  }

  // ---- Summary.
  const rt::LoopStats& ls = loop.stats();
  const rt::LoopCounters& c = ls.counters;
  const Percentiles jitter = pct(ls.wake_jitter_ns);
  std::ostringstream text;
  text << "tensorhapd summary\n";
  char line[512];
  std::snprintf(
      line, sizeof line, "  ticks %llu at %.0f Hz (%.2f s); overruns %llu (longest streak %u), skipped %llu\n",
      static_cast<unsigned long long>(c.ticks), cfg.realtime.rate_hz,
      1e-9 * static_cast<double>(c.last_deadline_ns - c.first_deadline_ns), static_cast<unsigned long long>(c.overruns),
      c.longest_overrun_streak, static_cast<unsigned long long>(c.skipped_deadlines));
  text << line;
  std::snprintf(line, sizeof line, "  realtime: %s\n", loop.report().summary().c_str());
  text << line;
  text << "  latency (us)            p50      p99    p99.9      max\n";
  auto row = [&](const char* name, const Percentiles& p) {
    std::snprintf(line, sizeof line, "  %-18s %8.1f %8.1f %8.1f %8.1f\n", name, p.p50, p.p99, p.p999, p.max);
    text << line;
  };
  row("wake-up jitter", jitter);
  for (int s = 0; s < rt::kNumStages; ++s) row(rt::stage_name(s), pct(state->stage_hist[static_cast<std::size_t>(s)]));
  std::snprintf(line, sizeof line,
                "  contact: up to %d points; cap reached in %llu ticks, not converged in %llu, ill-conditioned in "
                "%llu, beyond the linear regime (a point moved more than an element size) in %llu\n",
                state->peak_points, static_cast<unsigned long long>(state->cap_ticks),
                static_cast<unsigned long long>(state->not_converged_ticks),
                static_cast<unsigned long long>(state->ill_conditioned_ticks),
                static_cast<unsigned long long>(state->outside_linear_ticks));
  text << line;
  std::snprintf(line, sizeof line, "  peak force %.3f N; passivity dissipated %.4f J\n", state->peak_force_N,
                state->safety.stats().pc_dissipated_J);
  text << line;
  const rt::FaultRecord& ff = state->safety.first_fault();
  std::snprintf(line, sizeof line, "  faults: %s%s%s%s\n", fault_names(state->safety.faults()).c_str(),
                state->safety.faults() ? " (first: " : "", state->safety.faults() ? ff.reason : "",
                state->safety.faults() ? (", tick " + std::to_string(ff.tick) + ")").c_str() : "");
  text << line;
  const std::string rig_report = rig.report();
  if (!rig_report.empty()) text << "  rig " << rig.name() << ": " << rig_report << "\n";
  if (no_trace)
    std::snprintf(line, sizeof line, "  trace: off (--no-trace)\n");
  else
    std::snprintf(line, sizeof line, "  trace: %s (%llu rows, %llu missed)\n", (out_dir / "trace.csv").c_str(),
                  static_cast<unsigned long long>(traced), static_cast<unsigned long long>(reader.missed()));
  text << line;
  std::cout << text.str();

  std::ofstream js(out_dir / "summary.json.tmp");
  auto jp = [&](const char* name, const Percentiles& p) {
    js << "\"" << name << "\": {\"p50_us\": " << p.p50 << ", \"p99_us\": " << p.p99 << ", \"p999_us\": " << p.p999
       << ", \"max_us\": " << p.max << "}";
  };
  js << "{\n  \"ticks\": " << c.ticks << ", \"rate_hz\": " << cfg.realtime.rate_hz << ", \"overruns\": " << c.overruns
     << ", \"longest_overrun_streak\": " << c.longest_overrun_streak
     << ", \"skipped_deadlines\": " << c.skipped_deadlines
     << ",\n  \"realtime\": {\"fifo\": " << (loop.report().fifo ? "true" : "false")
     << ", \"memory_locked\": " << (loop.report().memory_locked ? "true" : "false")
     << ", \"dma_latency_held\": " << (loop.report().dma_latency_held ? "true" : "false") << "},\n  ";
  jp("wake_jitter", jitter);
  for (int s = 0; s < rt::kNumStages; ++s) {
    js << ",\n  ";
    jp(rt::stage_name(s), pct(state->stage_hist[static_cast<std::size_t>(s)]));
  }
  js << ",\n  \"peak_points\": " << state->peak_points << ", \"cap_ticks\": " << state->cap_ticks
     << ", \"outside_linear_ticks\": " << state->outside_linear_ticks << ", \"peak_force_N\": " << state->peak_force_N
     << ",\n  \"faults\": \"" << fault_names(state->safety.faults()) << "\", \"rig\": \"" << rig_report
     << "\", \"trace\": \"" << (no_trace ? std::string() : (out_dir / "trace.csv").string())
     << "\", \"trace_rows\": " << traced << "\n}\n";
  js.close();
  fs::rename(out_dir / "summary.json.tmp", out_dir / "summary.json");
  std::printf("  summary: %s\n", (out_dir / "summary.json").c_str());
  return state->safety.faults() ? 2 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhapd: %s\n", e.what());
    return 1;
  }
}
