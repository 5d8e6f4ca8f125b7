#include "tensorhap/viz/log_player.h"

#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <string>

namespace tensorhap::viz {

PlayerClock PlayerClock::monotonic() {
  PlayerClock c;
  c.now_ns = [] {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
  };
  c.sleep_until_ns = [](std::int64_t t_ns) {
    timespec ts{static_cast<time_t>(t_ns / 1'000'000'000), static_cast<long>(t_ns % 1'000'000'000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
  };
  return c;
}

LogPlayer::LogPlayer(std::filesystem::path path, LogPlayerOptions options, PlayerClock clock)
    : path_(std::move(path)), options_(options), clock_(std::move(clock)) {
  if (!(options_.speed > 0) || !std::isfinite(options_.speed))
    throw std::invalid_argument("--speed must be a positive number");
  // lcm::LogFile says only "not good" when it fails: find out why with an ordinary open first.
  {
    std::ifstream probe(path_, std::ios::binary);
    if (!probe) throw LogError(path_.string() + ": cannot open: " + std::strerror(errno));
  }
  if (std::filesystem::is_directory(path_)) throw LogError(path_.string() + ": is a directory, not an LCM log file");
  lcm::LogFile log(path_.string(), "r");
  if (!log.good() || log.readNextEvent() == nullptr)
    throw LogError(path_.string() + ": not an LCM log file (no event could be read)");
}

std::uint64_t LogPlayer::run(const Sink& sink, const std::atomic<bool>& stop) {
  constexpr std::int64_t kSliceNs = 50'000'000;
  std::uint64_t delivered = 0;
  while (!stop.load()) {
    lcm::LogFile log(path_.string(), "r");
    if (!log.good()) throw LogError(path_.string() + ": cannot open any more");
    const std::int64_t start_ns = clock_.now_ns();
    std::int64_t first_utime = 0;
    bool first = true;
    bool any = false;
    while (!stop.load()) {
      const lcm::LogEvent* ev = log.readNextEvent();
      if (ev == nullptr) break;
      if (first) {
        first_utime = ev->timestamp;
        first = false;
      }
      // Timestamps are µs; a log whose clock went backwards plays the earlier event at once.
      const double offset_ns = static_cast<double>(std::max<std::int64_t>(0, ev->timestamp - first_utime)) * 1e3;
      const std::int64_t due_ns = start_ns + static_cast<std::int64_t>(offset_ns / options_.speed);
      for (std::int64_t now = clock_.now_ns(); now < due_ns && !stop.load(); now = clock_.now_ns())
        clock_.sleep_until_ns(std::min(due_ns, now + kSliceNs));
      if (stop.load()) break;
      sink(ev->channel, ev->data, static_cast<std::size_t>(ev->datalen), ev->timestamp);
      ++delivered;
      any = true;
    }
    ++passes_;
    if (!options_.loop || !any) break;
  }
  return delivered;
}

}  // namespace tensorhap::viz
