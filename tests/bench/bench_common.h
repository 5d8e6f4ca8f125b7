// What the benchmarks share (tensorhap-bench-build, -tick, -tradeoff): the clock, machine facts, exact percentiles,
// CSV/JSON number formatting. No rt/ dependency: bench_contact.h adds the contact-side helpers.
#pragma once

#include <sys/utsname.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

namespace tensorhap::bench {

inline std::int64_t now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// Back-to-back ticks on a SCHED_FIFO thread would run into the kernel's RT throttling (95 % of each second,
// sched_rt_runtime_us) and show a 50 ms stall in the samples: after every 200 ms of work, an untimed 20 ms sleep.
class Breather {
 public:
  void maybe_rest() noexcept {
    const std::int64_t t = now_ns();
    if (t - since_ < 200'000'000) return;
    const timespec rest{0, 20'000'000};
    nanosleep(&rest, nullptr);
    since_ = now_ns();
  }

 private:
  std::int64_t since_ = now_ns();
};

// ---- machine facts ----------------------------------------------------------------------------------------------
struct Machine {
  long nproc = 0;
  std::string cpu = "unknown", kernel = "unknown", host = "unknown";
};

inline Machine machine() {
  Machine m;
  m.nproc = sysconf(_SC_NPROCESSORS_ONLN);
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) m.cpu = line.substr(line.find_first_not_of(" \t", colon + 1));
      break;
    }
  }
  utsname u{};
  if (uname(&u) == 0) {
    m.kernel = std::string(u.sysname) + " " + u.release + " " + u.version + " " + u.machine;
    m.host = u.nodename;
  }
  return m;
}

/// The three load averages of /proc/loadavg, "a b c".
inline std::string loadavg() {
  std::ifstream in("/proc/loadavg");
  double a = -1, b = -1, c = -1;
  in >> a >> b >> c;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f %.2f %.2f", a, b, c);
  return buf;
}

// ---- statistics -------------------------------------------------------------------------------------------------
struct Summary {
  std::uint64_t n = 0;
  double min = 0, p50 = 0, p99 = 0, p999 = 0, max = 0, mean = 0;  // ns
};

/// Exact nearest-rank percentiles of raw samples.
inline Summary summarize(std::vector<std::int64_t> v) {
  Summary s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto rank = [&](double p) {
    const auto r = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
    return static_cast<double>(v[std::clamp<std::size_t>(r, 1, v.size()) - 1]);
  };
  s.n = v.size();
  s.min = static_cast<double>(v.front());
  s.max = static_cast<double>(v.back());
  s.p50 = rank(50);
  s.p99 = rank(99);
  s.p999 = rank(99.9);
  double sum = 0;
  for (auto x : v) sum += static_cast<double>(x);
  s.mean = sum / static_cast<double>(v.size());
  return s;
}

// ---- output -----------------------------------------------------------------------------------------------------
/// A CSV number: %.6g, empty when not finite.
inline std::string num(double v) {
  if (!std::isfinite(v)) return "";
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

/// A JSON number: %.6g, null when not finite.
inline std::string json_num(double v) { return std::isfinite(v) ? num(v) : "null"; }

inline std::string json_str(const std::string& s) {
  std::string o = "\"";
  for (char ch : s) {
    if (ch == '"' || ch == '\\') o += '\\';
    if (static_cast<unsigned char>(ch) < 0x20) continue;
    o += ch;
  }
  return o + "\"";
}

}  // namespace tensorhap::bench
