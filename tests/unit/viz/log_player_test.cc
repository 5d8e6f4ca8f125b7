// LogPlayer: an LCM log delivered in order, at its recorded pace scaled by the speed, with a fake clock.
#include "tensorhap/viz/log_player.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <string>
#include <vector>

namespace tensorhap::viz {
namespace {

struct TempLog {
  std::filesystem::path path = std::filesystem::temp_directory_path() /
                               ("viz_log_player_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
  static inline int counter = 0;
  ~TempLog() { std::filesystem::remove(path); }
};

// Events at the given µs timestamps on channel "C<i>", one payload byte each.
void write_log(const std::filesystem::path& path, const std::vector<std::int64_t>& utimes) {
  lcm::LogFile log(path.string(), "w");
  ASSERT_TRUE(log.good());
  for (std::size_t i = 0; i < utimes.size(); ++i) {
    std::uint8_t byte = static_cast<std::uint8_t>(i);
    lcm::LogEvent ev{};
    ev.timestamp = utimes[i];
    ev.channel = "C" + std::to_string(i);
    ev.datalen = 1;
    ev.data = &byte;
    ASSERT_EQ(log.writeEvent(&ev), 0);
  }
}

// A clock that jumps to wherever it is asked to sleep until, and remembers the delivery times.
struct FakeClock {
  std::int64_t now = 1'000'000'000;
  PlayerClock clock() {
    return {[this] { return now; }, [this](std::int64_t t) { now = std::max(now, t); }};
  }
};

struct Got {
  std::string channel;
  std::int64_t at_ns;
  std::int64_t log_utime;
};

TEST(LogPlayer, DeliversInOrderAtTheRecordedPace) {
  TempLog t;
  write_log(t.path, {5'000'000, 5'010'000, 5'500'000, 6'000'000});
  FakeClock fc;
  LogPlayer player(t.path, LogPlayerOptions{2.0, false}, fc.clock());
  std::vector<Got> got;
  std::atomic<bool> stop{false};
  const auto n = player.run(
      [&](std::string_view ch, const void* data, std::size_t size, std::int64_t utime) {
        ASSERT_EQ(size, 1u);
        EXPECT_EQ(static_cast<const std::uint8_t*>(data)[0], got.size());
        got.push_back({std::string(ch), fc.now, utime});
      },
      stop);
  ASSERT_EQ(n, 4u);
  const std::int64_t t0 = 1'000'000'000;
  // Offsets 0, 10 ms, 500 ms, 1 s, halved by speed 2.
  EXPECT_EQ(got[0].at_ns, t0);
  EXPECT_EQ(got[1].at_ns, t0 + 5'000'000);
  EXPECT_EQ(got[2].at_ns, t0 + 250'000'000);
  EXPECT_EQ(got[3].at_ns, t0 + 500'000'000);
  EXPECT_EQ(got[3].channel, "C3");
  EXPECT_EQ(got[3].log_utime, 6'000'000);
  EXPECT_EQ(player.passes(), 1u);
}

TEST(LogPlayer, WaitsInSlicesSoAStopIsSeenPromptly) {
  TempLog t;
  write_log(t.path, {0, 10'000'000});  // 10 s apart
  FakeClock fc;
  std::atomic<bool> stop{false};
  int sleeps = 0;
  PlayerClock c{[&] { return fc.now; },
                [&](std::int64_t until) {
                  EXPECT_LE(until - fc.now, 50'000'000) << "one wait of at most 50 ms";
                  fc.now = until;
                  if (++sleeps == 3) stop = true;
                }};
  LogPlayer player(t.path, LogPlayerOptions{}, c);
  EXPECT_EQ(player.run([](std::string_view, const void*, std::size_t, std::int64_t) {}, stop), 1u);
  EXPECT_EQ(sleeps, 3);
}

TEST(LogPlayer, LoopsUntilStopped) {
  TempLog t;
  write_log(t.path, {0, 1000, 2000});
  FakeClock fc;
  std::atomic<bool> stop{false};
  LogPlayer player(t.path, LogPlayerOptions{1.0, true}, fc.clock());
  std::uint64_t seen = 0;
  player.run(
      [&](std::string_view, const void*, std::size_t, std::int64_t) {
        if (++seen == 7) stop = true;
      },
      stop);
  EXPECT_EQ(seen, 7u);
  EXPECT_EQ(player.passes(), 3u);
}

TEST(LogPlayer, BadFilesAreOneLineErrors) {
  TempLog missing;
  try {
    LogPlayer p(missing.path, {});
    FAIL() << "no throw";
  } catch (const LogError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot open: No such file or directory"), std::string::npos) << e.what();
  }
  TempLog junk;
  std::ofstream(junk.path) << "this is not an LCM log\n";
  try {
    LogPlayer p(junk.path, {});
    FAIL() << "no throw";
  } catch (const LogError& e) {
    EXPECT_NE(std::string(e.what()).find("not an LCM log file"), std::string::npos) << e.what();
  }
  TempLog empty;
  std::ofstream(empty.path).flush();
  EXPECT_THROW(LogPlayer(empty.path, {}), LogError);
  TempLog ok;
  write_log(ok.path, {0});
  EXPECT_THROW(LogPlayer(ok.path, LogPlayerOptions{0.0, false}), std::invalid_argument);
  EXPECT_THROW(LogPlayer(std::filesystem::temp_directory_path(), {}), LogError);
}

}  // namespace
}  // namespace tensorhap::viz
