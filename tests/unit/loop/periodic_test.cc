// PeriodicLoop: real runs (ignore policy, counts and periodicity only, never absolute times), overrun and skip rules
// (exactly, on synthetic time; loosely, for real), stop, limits, the kEnforce failure paths, and no allocation.
#include "tensorhap/rt/periodic.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <string>
#include <thread>

#include "malloc_guard.h"

namespace tensorhap::rt {
namespace {

RtConfig test_config(double rate_hz) {
  RtConfig c;
  c.policy = RealtimePolicy::kIgnore;
  c.rate_hz = rate_hz;
  c.lock_memory = false;  // process-wide and permanent: not something a unit test should do to its runner
  return c;
}

void sleep_ns(std::int64_t ns) {
  timespec ts{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
  nanosleep(&ts, nullptr);
}

// Records every TickInfo into a preallocated array; optionally sleeps on chosen ticks.
struct Recorder : Task {
  static constexpr std::size_t kMax = 4096;
  std::array<TickInfo, kMax> infos{};
  std::size_t n = 0;
  int starts = 0, stops = 0;
  bool on_loop_thread = false;
  pthread_t creator = pthread_self();
  std::array<std::int64_t, kMax> sleep_for_ns{};  // per tick

  void on_start(std::int64_t) noexcept override {
    ++starts;
    on_loop_thread = !pthread_equal(pthread_self(), creator);
  }
  void tick(const TickInfo& info) noexcept override {
    if (n < kMax) infos[n++] = info;
    if (info.tick < kMax && sleep_for_ns[info.tick] > 0) sleep_ns(sleep_for_ns[info.tick]);
  }
  void on_stop() noexcept override { ++stops; }
};

// Deadlines are first + k * period; a gap of m periods means m - 1 skipped deadlines. The first tick may itself come
// late by whole periods (a loaded machine): those deadlines were skipped too.
void expect_periodic(const Recorder& r, std::int64_t first_deadline, std::int64_t period, std::uint64_t skipped) {
  ASSERT_GT(r.n, 0u);
  const std::int64_t lead = r.infos[0].deadline_ns - first_deadline;
  ASSERT_GE(lead, 0);
  ASSERT_EQ(lead % period, 0);
  std::uint64_t gaps = static_cast<std::uint64_t>(lead / period);
  for (std::size_t k = 0; k < r.n; ++k) {
    const TickInfo& t = r.infos[k];
    ASSERT_EQ(t.tick, k);
    ASSERT_EQ(t.period_ns, period);
    ASSERT_GE(t.wake_ns, t.deadline_ns) << k;
    ASSERT_LT(t.wake_ns - t.deadline_ns, period) << k;  // after skipping, never a whole period late
    if (k == 0) continue;
    const std::int64_t d = t.deadline_ns - r.infos[k - 1].deadline_ns;
    ASSERT_GT(d, 0) << k;
    ASSERT_EQ(d % period, 0) << k;
    gaps += static_cast<std::uint64_t>(d / period - 1);
  }
  EXPECT_EQ(gaps, skipped);
}

class AtRate : public ::testing::TestWithParam<double> {};

TEST_P(AtRate, RunsExactlyNTicksOnAStrictlyPeriodicGrid) {
  const RtConfig cfg = test_config(GetParam());
  const std::uint64_t n = static_cast<std::uint64_t>(GetParam() / 2);  // half a second
  auto task = std::make_unique<Recorder>();
  auto loop = std::make_unique<PeriodicLoop>(cfg);
  loop->start(*task, {.max_ticks = n});
  loop->join();
  const LoopStats& s = loop->stats();
  EXPECT_EQ(s.counters.ticks, n);
  EXPECT_EQ(task->n, n);
  EXPECT_EQ(task->starts, 1);
  EXPECT_EQ(task->stops, 1);
  EXPECT_TRUE(task->on_loop_thread);
  EXPECT_EQ(s.wake_jitter_ns.count(), n);
  EXPECT_EQ(s.compute_ns.count(), n);
  expect_periodic(*task, s.counters.first_deadline_ns, cfg.period_ns(), s.counters.skipped_deadlines);
  // Figures for the log, not assertions (the machine is shared).
  std::printf(
      "[ figures  ] %.0f Hz, %s: wake jitter p50 %lld p99 %lld p99.9 %lld max %lld ns; overruns %llu, "
      "skipped %llu\n",
      GetParam(), loop->report().summary().c_str(), static_cast<long long>(s.wake_jitter_ns.percentile(50)),
      static_cast<long long>(s.wake_jitter_ns.percentile(99)),
      static_cast<long long>(s.wake_jitter_ns.percentile(99.9)), static_cast<long long>(s.wake_jitter_ns.max()),
      static_cast<unsigned long long>(s.counters.overruns),
      static_cast<unsigned long long>(s.counters.skipped_deadlines));
}

INSTANTIATE_TEST_SUITE_P(Rates, AtRate, ::testing::Values(1000.0, 4000.0));

// Synthetic time: how long each tick's work takes.
struct Costs : SimTiming {
  std::array<std::int64_t, 64> compute{};
  std::array<std::int64_t, 64> delay{};
  std::int64_t compute_ns(std::uint64_t t) noexcept override { return t < 64 ? compute[t] : 0; }
  std::int64_t wake_delay_ns(std::uint64_t t) noexcept override { return t < 64 ? delay[t] : 0; }
};

TEST(Simulated, OnTimeTicksAreExactlyPeriodic) {
  Recorder r;
  LoopStats s;
  PeriodicLoop::run_simulated(r, 100, 250'000, &s, {.start_ns = 1000});
  ASSERT_EQ(r.n, 100u);
  for (std::size_t k = 0; k < r.n; ++k) {
    EXPECT_EQ(r.infos[k].deadline_ns, 1000 + static_cast<std::int64_t>(k + 1) * 250'000);
    EXPECT_EQ(r.infos[k].wake_ns, r.infos[k].deadline_ns);
  }
  EXPECT_EQ(r.starts, 1);
  EXPECT_EQ(r.stops, 1);
  EXPECT_EQ(s.counters.overruns, 0u);
  EXPECT_EQ(s.wake_jitter_ns.max(), 0);
}

TEST(Simulated, OverrunFaultRaisedExactlyWhenTheStreakIsReached) {
  const std::int64_t p = 1'000'000;
  Costs costs;
  for (int t : {5, 6, 10, 11, 12}) costs.compute[static_cast<std::size_t>(t)] = p * 3 / 2;  // 1.5 periods of work
  Recorder r;
  LoopStats s;
  PeriodicLoop::run_simulated(r, 20, p, &s, {.overrun_fault_streak = 3, .timing = &costs});
  ASSERT_EQ(r.n, 20u);
  const std::array<std::uint32_t, 20> streak = {0, 0, 0, 0, 0, 0, 1, 2, 0, 0, 0, 1, 2, 3, 0, 0, 0, 0, 0, 0};
  for (std::size_t k = 0; k < 20; ++k) {
    EXPECT_EQ(r.infos[k].overrun_streak, streak[k]) << k;
    EXPECT_EQ(r.infos[k].overrun_fault, k == 13) << k;
  }
  EXPECT_EQ(s.counters.overruns, 5u);
  EXPECT_EQ(s.counters.longest_overrun_streak, 3u);
  EXPECT_EQ(s.counters.overrun_faults, 1u);
  // Two 1.5-period ticks in a row end 3 periods after the first one's deadline: one deadline is dropped each time.
  EXPECT_EQ(s.counters.skipped_deadlines, 2u);
  expect_periodic(r, s.counters.first_deadline_ns, p, 2);
}

TEST(Simulated, LateWakeSkipsMissedDeadlinesInsteadOfBursting) {
  const std::int64_t p = 1'000'000;
  Costs costs;
  costs.delay[4] = p * 7 / 2;  // woken 3.5 periods late
  Recorder r;
  LoopStats s;
  PeriodicLoop::run_simulated(r, 10, p, &s, {.timing = &costs});
  EXPECT_EQ(s.counters.skipped_deadlines, 3u);
  EXPECT_EQ(r.infos[4].deadline_ns, r.infos[3].deadline_ns + 4 * p);  // deadlines 4, 5, 6 of the grid dropped
  EXPECT_EQ(r.infos[4].wake_ns - r.infos[4].deadline_ns, p / 2);
  EXPECT_EQ(r.infos[5].deadline_ns, r.infos[4].deadline_ns + p);  // then back on the grid, one tick per period
  EXPECT_EQ(r.infos[5].wake_ns, r.infos[5].deadline_ns);
  EXPECT_EQ(s.wake_jitter_ns.max(), p * 7 / 2);  // jitter is measured before skipping
  EXPECT_EQ(s.counters.overruns, 0u);            // the work itself was on time
  expect_periodic(r, s.counters.first_deadline_ns, p, 3);
}

TEST(Simulated, ALateFirstWakeSkipsFromTheFirstDeadline) {
  const std::int64_t p = 250'000;
  Costs costs;
  costs.delay[0] = p * 10 + p / 4;  // the very first wake-up comes 10.25 periods late (seen in CI under ASan)
  Recorder r;
  LoopStats s;
  PeriodicLoop::run_simulated(r, 10, p, &s, {.start_ns = 1000, .timing = &costs});
  EXPECT_EQ(s.counters.first_deadline_ns, 1000 + p);
  EXPECT_EQ(s.counters.skipped_deadlines, 10u);
  EXPECT_EQ(r.infos[0].deadline_ns, s.counters.first_deadline_ns + 10 * p);
  EXPECT_EQ(r.infos[0].wake_ns - r.infos[0].deadline_ns, p / 4);
  expect_periodic(r, s.counters.first_deadline_ns, p, 10);
}

TEST(PeriodicLoop, DeliberateOverrunsRaiseTheFaultAtTheConfiguredStreak) {
  RtConfig cfg = test_config(1000);
  cfg.overrun_fault_streak = 3;
  auto task = std::make_unique<Recorder>();
  for (int t : {10, 11, 12}) task->sleep_for_ns[static_cast<std::size_t>(t)] = cfg.period_ns() * 3 / 2;
  PeriodicLoop loop(cfg);
  loop.start(*task, {.max_ticks = 30});
  loop.join();
  const LoopStats& s = loop.stats();
  ASSERT_EQ(task->n, 30u);
  // Ticks 10..12 overran by construction; an accidental overrun on this shared machine can only lengthen streaks,
  // so check the rule itself on every tick, and the fault where it must be.
  for (std::size_t k = 0; k < task->n; ++k)
    EXPECT_EQ(task->infos[k].overrun_fault, task->infos[k].overrun_streak >= 3) << k;
  EXPECT_GE(task->infos[13].overrun_streak, 3u);
  EXPECT_TRUE(task->infos[13].overrun_fault);
  EXPECT_GE(s.counters.overruns, 3u);
  EXPECT_GE(s.counters.longest_overrun_streak, 3u);
  EXPECT_GE(s.counters.overrun_faults, 1u);
  expect_periodic(*task, s.counters.first_deadline_ns, cfg.period_ns(), s.counters.skipped_deadlines);
}

TEST(PeriodicLoop, LongStallSkipsDeadlines) {
  const RtConfig cfg = test_config(1000);
  auto task = std::make_unique<Recorder>();
  task->sleep_for_ns[5] = cfg.period_ns() * 7 / 2;  // ends ~3.5 periods after its deadline
  PeriodicLoop loop(cfg);
  loop.start(*task, {.max_ticks = 20});
  loop.join();
  EXPECT_EQ(task->n, 20u);
  EXPECT_GE(loop.stats().counters.skipped_deadlines, 2u);
  EXPECT_GE(task->infos[6].deadline_ns - task->infos[5].deadline_ns, 3 * cfg.period_ns());
  expect_periodic(*task, loop.stats().counters.first_deadline_ns, cfg.period_ns(),
                  loop.stats().counters.skipped_deadlines);
}

TEST(PeriodicLoop, StopFlagEndsTheLoopAndCountersAreReadableWhileRunning) {
  auto task = std::make_unique<Recorder>();
  PeriodicLoop loop(test_config(1000));
  loop.start(*task);
  EXPECT_TRUE(loop.running());
  std::uint64_t last = 0;
  for (int i = 0; i < 20; ++i) {
    sleep_ns(2'000'000);
    LoopCounters c;
    ASSERT_TRUE(loop.counters(&c));
    EXPECT_GE(c.ticks, last);
    last = c.ticks;
  }
  loop.request_stop();
  loop.join();
  EXPECT_FALSE(loop.running());
  EXPECT_GT(loop.stats().counters.ticks, 0u);
  EXPECT_GE(loop.stats().counters.ticks, last);
  EXPECT_EQ(task->stops, 1);
}

TEST(PeriodicLoop, DurationLimitCoversTheDeadlinesInTheWindow) {
  auto task = std::make_unique<Recorder>();
  PeriodicLoop loop(test_config(1000));
  loop.start(*task, {.max_duration_ns = 20'000'000});
  loop.join();
  const LoopCounters& c = loop.stats().counters;
  // Deadlines first + k ms, k = 0..19, each run or skipped; a skip never carries a tick past the window.
  EXPECT_LE(c.ticks + c.skipped_deadlines, 20u);  // == 20 unless the last wake-up was a whole period late
  EXPECT_GT(c.ticks, 0u);
  EXPECT_LT(c.last_deadline_ns - c.first_deadline_ns, 20'000'000);
}

TEST(PeriodicLoop, EnforceThrowsWithTheReasonAndNeverTicks) {
  RtConfig cfg = test_config(1000);
  cfg.policy = RealtimePolicy::kEnforce;
  cfg.cpu = 1000;  // valid index, but no such CPU here: a refusal on any machine
  cfg.dma_latency = false;
  auto task = std::make_unique<Recorder>();
  PeriodicLoop loop(cfg);
  try {
    loop.start(*task, {.max_ticks = 5});
    FAIL() << "start() should have thrown";
  } catch (const RtSetupError& e) {
    EXPECT_NE(std::string(e.what()).find("affinity to CPU 1000 refused: Invalid argument"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(loop.running());
  EXPECT_EQ(task->n, 0u);
  EXPECT_EQ(task->starts, 0);
  // The thread was joined: the loop can start again.
  EXPECT_THROW(loop.start(*task, {.max_ticks = 5}), RtSetupError);
}

TEST(PeriodicLoop, IgnoreRecordsTheWarningAndRuns) {
  RtConfig cfg = test_config(1000);
  cfg.cpu = 1000;
  auto task = std::make_unique<Recorder>();
  PeriodicLoop loop(cfg);
  loop.start(*task, {.max_ticks = 5});
  loop.join();
  EXPECT_EQ(task->n, 5u);
  EXPECT_EQ(loop.report().cpu, -1);
  ASSERT_FALSE(loop.report().warnings.empty());
  EXPECT_NE(loop.report().warnings[0].find("affinity to CPU 1000 refused"), std::string::npos);
}

// Unprivileged (no CAP_SYS_NICE, RLIMIT_RTPRIO 0), SCHED_FIFO is refused: run in a death-test child that drops
// its rights first, so the message is checked deterministically whether the runner is root or not.
[[noreturn]] void start_enforced_without_rt_rights() {
  rlimit none{};
  setrlimit(RLIMIT_RTPRIO, &none);
  if (geteuid() == 0 && (setgid(65534) != 0 || setuid(65534) != 0)) _exit(3);
  RtConfig cfg;
  cfg.policy = RealtimePolicy::kEnforce;
  cfg.lock_memory = false;
  cfg.dma_latency = false;
  Recorder task;
  PeriodicLoop loop(cfg);
  try {
    loop.start(task, {.max_ticks = 1});
  } catch (const RtSetupError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    _exit(task.n == 0 ? 0 : 2);
  }
  _exit(1);
}

TEST(PeriodicLoopDeathTest, EnforceWithoutRtRightsNamesTheMissingRight) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(start_enforced_without_rt_rights(), ::testing::ExitedWithCode(0),
              "SCHED_FIFO priority 80 refused: Operation not permitted \\(needs CAP_SYS_NICE or a LimitRTPRIO\\)");
}

// The whole loop body (sleep, clock, bookkeeping, histograms, seqlock) runs under the malloc guard, armed on the
// loop thread from on_start() to on_stop().
struct Guarded : Task {
  std::uint64_t ticks = 0;
  bool armed_in_tick = true;
  void on_start(std::int64_t) noexcept override { test::arm_no_alloc(); }
  void tick(const TickInfo&) noexcept override {
    armed_in_tick = armed_in_tick && test::no_alloc_armed();
    ++ticks;
  }
  void on_stop() noexcept override { test::disarm_no_alloc(); }
};

TEST(PeriodicLoop, LoopBodyDoesNotAllocate) {
  Guarded task;
  PeriodicLoop loop(test_config(4000));
  loop.start(task, {.max_ticks = 400});
  loop.join();
  EXPECT_EQ(task.ticks, 400u);
  EXPECT_TRUE(task.armed_in_tick);
}

TEST(PeriodicLoop, ConstructorValidates) {
  RtConfig cfg;
  cfg.priority = 0;
  EXPECT_THROW(PeriodicLoop{cfg}, std::invalid_argument);
}

}  // namespace
}  // namespace tensorhap::rt
