// tensorhap-bridge: the non-real-time LCM bridge (docs/bridge.md). Maps tensorhapd's telemetry read-only and the
// same bank, and publishes the tensorhap.* LCM types (msg/): a load message and the rest surface on attach and every
// --load-period, a draw message and the patches whose deformation changed at --rate. Survives tensorhapd restarts.
//
//   tensorhap-bridge --config config/rigs/sim.toml --scene config/scenes/liver.toml [--bank FILE] [--lcm-url URL]
//                    [--rate 60] [--load-period 2] [--duration S] [--stats-json FILE]
#include <signal.h>
#include <sys/resource.h>
#include <time.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <string>

#include "tensorhap/bank/bank.h"
#include "tensorhap/bridge/bridge.h"
#include "tensorhap/util/sha256.h"
#include "tensorhapd/config.h"

namespace fs = std::filesystem;
using namespace tensorhap;

namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) { g_stop.store(true); }

std::int64_t monotonic_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

double cpu_s() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

void write_channel(std::ostream& o, const char* name, const bridge::ChannelStats& c, double wall_s) {
  o << "    \"" << name << "\": {\"messages\": " << c.messages
    << ", \"per_s\": " << static_cast<double>(c.messages) / wall_s << ", \"bytes\": " << c.bytes
    << ", \"bytes_per_s\": " << static_cast<double>(c.bytes) / wall_s
    << ", \"mean_bytes\": " << (c.messages ? static_cast<double>(c.bytes) / static_cast<double>(c.messages) : 0.0)
    << ", \"max_bytes\": " << c.max_bytes << "}";
}

int run(int argc, char** argv) {
  CLI::App app{"tensorhap-bridge: tensorhapd telemetry -> LCM (docs/bridge.md)"};
  fs::path config_path, scene_path, bank_path, stats_path;
  std::string url;
  double rate_hz = 60, load_period_s = 2, duration_s = 0;
  app.add_option("--config", config_path, "the rig config tensorhapd runs (for the telemetry name and rate)")
      ->required();
  app.add_option("--scene", scene_path, "the scene tensorhapd runs (its tools and bank)")->required();
  app.add_option("--bank", bank_path, "tensor bank (default: <scene dir>/<scene name>.bank, as tensorhapd)");
  app.add_option("--lcm-url", url,
                 "LCM provider URL (default: LCM's, i.e. $LCM_DEFAULT_URL or udpm://239.255.76.67:7667)");
  app.add_option("--rate", rate_hz, "draw messages per second (0: flat out, as fast as it can)")
      ->check(CLI::Range(0.0, 100000.0));
  app.add_option("--load-period", load_period_s, "seconds between load messages")->check(CLI::Range(0.01, 3600.0));
  app.add_option("--duration", duration_s, "seconds to run (0: until SIGINT/SIGTERM)")->check(CLI::NonNegativeNumber);
  app.add_option("--stats-json", stats_path, "write message counts, sizes, rates and CPU use here at the end");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints the usage error (or the help)
    return rc == 0 ? 0 : 1;
  }

  // ---- Setup: everything that can be wrong is reported here, one line, exit 1.
  // The stats file is written at the end: find out now if it cannot be.
  if (!stats_path.empty() && !std::ofstream(stats_path))
    throw std::runtime_error(stats_path.string() + ": cannot write");
  const daemon::RigConfig cfg = daemon::load_rig_config(config_path);
  const daemon::SceneTools tools = daemon::load_scene_tools(scene_path);
  if (bank_path.empty()) bank_path = scene_path.parent_path() / (scene_path.stem().string() + ".bank");
  const bank::Bank bank = bank::Bank::open(bank_path, /*populate=*/false);
  bridge::BridgeConfig bc;
  bc.telemetry_name = cfg.telemetry.name;
  bc.contacts_name = daemon::contacts_telemetry(cfg.telemetry).name;
  bc.scene = scene_path.string();
  bc.bank_sha256 = sha256_file(bank_path);
  bc.period_s = 1.0 / cfg.realtime.rate_hz;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) bc.R_scene_device[i][j] = cfg.R_scene_device(i, j);
  for (const daemon::ToolConfig& t : tools.tools)
    bc.tools.push_back({t.name,
                        t.spec.shape == rt::ToolShape::kSphere ? "sphere" : "capsule",
                        t.spec.radius_m,
                        t.spec.length_m,
                        {t.spec.axis.x(), t.spec.axis.y(), t.spec.axis.z()}});
  bc.draw_period_s = rate_hz > 0 ? 1.0 / rate_hz : 0.0;
  bc.load_period_s = load_period_s;
  lcm::LCM lcm(url);
  if (!lcm.good()) throw std::runtime_error("cannot open LCM provider \"" + url + "\"");
  bridge::Bridge br(bc, bank, &lcm);
  std::printf("tensorhap-bridge: %s: %zu surface triangles in %zu patches; %s -> LCM %s at %g Hz\n", bank_path.c_str(),
              bank.triangles().size(), br.patches().size(), bc.telemetry_name.c_str(),
              url.empty() ? "(default)" : url.c_str(), rate_hz);
  std::fflush(stdout);

  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  // Wake at the draw rate, but at least every 100 ms (re-attach attempts, ring draining at low rates).
  const std::int64_t wake_ns = rate_hz > 0 ? static_cast<std::int64_t>(std::min(1.0 / rate_hz, 0.1) * 1e9) : 0;
  const std::int64_t t0 = monotonic_ns();
  const double cpu0 = cpu_s();
  const std::int64_t end_ns = duration_s > 0 ? t0 + static_cast<std::int64_t>(duration_s * 1e9) : INT64_MAX;
  std::int64_t next = t0;
  while (!g_stop.load()) {
    const std::int64_t now = monotonic_ns();
    if (now >= end_ns) break;
    br.step(now);
    for (const std::string& e : br.take_events()) std::printf("tensorhap-bridge: %s\n", e.c_str());
    std::fflush(stdout);
    if (wake_ns > 0) {
      next += wake_ns;
      if (next < now) next = now;  // fell behind: do not burst
      timespec ts{static_cast<time_t>(next / 1'000'000'000), static_cast<long>(next % 1'000'000'000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
    }
  }
  const double wall_s = 1e-9 * static_cast<double>(monotonic_ns() - t0);
  const double cpu = cpu_s() - cpu0;
  const bridge::BridgeStats& s = br.stats();
  std::printf(
      "tensorhap-bridge: %.1f s, CPU %.2f s (%.1f%%); sent load %llu, rest %llu, draw %llu (max %llu B), surface %llu "
      "(max %llu B); ticks read %llu, missed %llu; attaches %llu\n",
      wall_s, cpu, 100 * cpu / wall_s, static_cast<unsigned long long>(s.load.messages),
      static_cast<unsigned long long>(s.rest.messages), static_cast<unsigned long long>(s.draw.messages),
      static_cast<unsigned long long>(s.draw.max_bytes), static_cast<unsigned long long>(s.surface.messages),
      static_cast<unsigned long long>(s.surface.max_bytes), static_cast<unsigned long long>(s.ticks_read),
      static_cast<unsigned long long>(s.ticks_missed), static_cast<unsigned long long>(s.attaches));
  if (!stats_path.empty()) {
    std::ofstream o(stats_path);
    o << "{\n  \"wall_s\": " << wall_s << ", \"cpu_s\": " << cpu << ", \"cpu_percent\": " << 100 * cpu / wall_s
      << ",\n  \"patches\": " << br.patches().size() << ", \"attaches\": " << s.attaches
      << ", \"ticks_read\": " << s.ticks_read << ", \"ticks_missed\": " << s.ticks_missed << ",\n  \"channels\": {\n";
    write_channel(o, bridge::kLoadChannel, s.load, wall_s);
    o << ",\n";
    write_channel(o, bridge::kRestChannel, s.rest, wall_s);
    o << ",\n";
    write_channel(o, bridge::kDrawChannel, s.draw, wall_s);
    o << ",\n";
    write_channel(o, bridge::kSurfaceChannel, s.surface, wall_s);
    o << "\n  }\n}\n";
    if (!o) throw std::runtime_error(stats_path.string() + ": cannot write");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-bridge: %s\n", e.what());
    return 1;
  }
}
