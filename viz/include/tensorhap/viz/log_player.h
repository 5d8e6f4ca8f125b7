// Plays an LCM log file (lcm-logger's format, read with lcm::LogFile) into a sink at the recorded pace: event i is
// delivered at start + (timestamp_i - timestamp_0) / speed on CLOCK_MONOTONIC, so a 60 Hz recording replays at
// 60 Hz and --speed 2 at 120 Hz. Not real-time; runs on its own thread in the gateway.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string_view>

namespace tensorhap::viz {

/// A log file that cannot be opened or holds no LCM event: one line naming the file.
class LogError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct LogPlayerOptions {
  double speed = 1.0;  ///< > 0; 2 plays twice as fast
  bool loop = false;   ///< start again at the end (until stopped)
};

/// Time as an input, so the pacing is testable: the defaults read CLOCK_MONOTONIC and clock_nanosleep.
struct PlayerClock {
  std::function<std::int64_t()> now_ns;
  std::function<void(std::int64_t)> sleep_until_ns;
  static PlayerClock monotonic();
};

class LogPlayer {
 public:
  using Sink =
      std::function<void(std::string_view channel, const void* data, std::size_t size, std::int64_t log_utime)>;

  /// Opens the file and reads its first event; throws LogError ("x.lcm: cannot open: No such file or directory",
  /// "x.lcm: not an LCM log file (no event)") or std::invalid_argument for speed <= 0.
  LogPlayer(std::filesystem::path path, LogPlayerOptions options, PlayerClock clock = PlayerClock::monotonic());

  /// Delivers every event to `sink` on time, from the calling thread, until the end of the file (or forever with
  /// loop) or until `stop` becomes true; waits are cut into slices of at most 50 ms so that a stop is seen
  /// promptly. A truncated last event ends the pass like the end of the file. Returns the number delivered.
  std::uint64_t run(const Sink& sink, const std::atomic<bool>& stop);

  std::uint64_t passes() const noexcept { return passes_; }

 private:
  std::filesystem::path path_;
  LogPlayerOptions options_;
  PlayerClock clock_;
  std::uint64_t passes_ = 0;
};

}  // namespace tensorhap::viz
