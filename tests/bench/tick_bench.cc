// tensorhap-bench-tick: the per-tick benchmark the issue asks for, in two parts, in one run.
//
// Part 1, compute per tick (next to the machine floor: fixed 2, 5 and 15 us tasks timed the same way). The scene's bank
// (default liver_fine: 5569 nodes, 1584 candidates) is built in-process and written as float32 (the scene's precision)
// and float64 (the same blocks). A sphere probe slides along a 4 mm-radius circle at 5 cm/s (50 um per 1 kHz tick: the
// contact set really changes) at a constant press depth below the rest surface; a fixed capsule (the scene's retractor)
// rests on the surface elsewhere with a couple of points in every case ("2 tools"). Probe radius and press depth are
// searched programmatically for steady contact sets of about 1, 4, 16 and 64 probe points. Each measured tick times,
// with clock_gettime(CLOCK_MONOTONIC) around them, ContactSolver::step + the force sum (scene -> device frame) +
// Safety::filter_force + J^T F + motor torques + Safety::filter_torque, for the frictionless, coulomb and sticky laws,
// after a warm-up, back to back on a SCHED_FIFO thread pinned to CPU 1 when permitted (hot caches: Part 2 gives the
// paced figures). Baselines in the same run: each case against the 1-point case of its law, float64 against float32,
// and the cost of the clock pair itself. Then the whole Controller::step on a SimRig (Phantom, scripted hand) for the
// 1-point case, with its stage histograms.
//
// Part 2, wake-up jitter. rt::PeriodicLoop at 1 kHz and 4 kHz (SCHED_FIFO 80, CPU 1, memory locked) runs the real
// controller task (liver_fine bank, SimRig, scripted press-slide-release) for N seconds; right after each, cyclictest
// (rt-tests) with the same priority, interval and CPU and as many loops. Both are printed side by side with the
// ratio. --load runs a CPU + cache load on the other core during both.
//
// Timings and issue 14's goal verdicts (ratios within the run: ~16 points' p50 <= 3 x the frictionless ~1-point p50,
// ~64 points' <= 6 x; every p99.9 <= 2 x the fixed 15 us task's; no capped or unconverged tick) are printed, never
// asserted; the exit status is non-zero only on errors. Every case also reports its contact work (the budget's
// units) and what 1000 units cost here.
//
//   tensorhap-bench-tick [--scene config/scenes/liver_fine.toml] [--ticks 20000] [--warmup 2000]
//                        [--search-ticks 250] [--jitter-seconds 10] [--rates 1000,4000] [--no-cyclictest]
//                        [--no-float64] [--load] [--laws frictionless,coulomb,sticky] [--cases 1,4,16,64]
//                        [--csv out.csv] [--json out.json]
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/utsname.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench_contact.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/drivers/sim_rig.h"
#include "tensorhap/rt/contact.h"
#include "tensorhap/rt/controller.h"
#include "tensorhap/rt/device.h"
#include "tensorhap/rt/periodic.h"
#include "tensorhap/rt/rt_env.h"
#include "tensorhap/rt/safety.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"

namespace fs = std::filesystem;
using namespace tensorhap;
using namespace tensorhap::bench;

namespace {

// Issue 14's goals, as ratios within one run (this machine's absolute times are noise): every law's ~16-point
// p50 <= 3 x the frictionless ~1-point p50 and ~64 points <= 6 x; every case's p99.9 <= 2 x the fixed 15 us task's
// p99.9 (the machine floor); no capped and no unconverged tick.
constexpr double kGoalRatio16 = 3.0, kGoalRatio64 = 6.0, kGoalFloorRatio = 2.0;

double goal_p50_ratio(int target) { return target >= 64 ? kGoalRatio64 : target >= 16 ? kGoalRatio16 : 0.0; }

std::string us(double ns) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", ns / 1000.0);
  return b;
}

std::string json_summary(const Summary& s) {
  return "{\"n\": " + std::to_string(s.n) + ", \"min_ns\": " + json_num(s.min) + ", \"p50_ns\": " + json_num(s.p50) +
         ", \"p99_ns\": " + json_num(s.p99) + ", \"p999_ns\": " + json_num(s.p999) +
         ", \"max_ns\": " + json_num(s.max) + ", \"mean_ns\": " + json_num(s.mean) + "}";
}

// The flattest upward-facing spot at least `sep` (xy) from `avoid`: the probe's path centre. `sep` shrinks by 5 mm
// until a spot qualifies (down to 4 mm); *sep_used says how far it went.
Path choose_path(const rt::ContactModel& m, const Surface& s, const V3& avoid, double sep, double* sep_used) {
  for (double want = sep; want > 0.004; want -= 0.005) {
    V3 c = V3::Zero();
    const auto far_enough = [&](const V3& p) { return std::hypot(p.x() - avoid.x(), p.y() - avoid.y()) >= want; };
    if (flattest_spot(m, s, far_enough, &c)) {
      *sep_used = want;
      return make_path(s, c.x(), c.y());
    }
  }
  throw std::runtime_error("no flat upward-facing spot for the probe's path");
}

// ---- one contact configuration ------------------------------------------------------------------------------------
struct Scenario {
  const rt::ContactModel* model = nullptr;
  const Path* path = nullptr;
  rt::ToolSpec tools[2];  // probe sphere, fixed retractor capsule
  V3 retractor_tip = V3::Zero();
  double depth_m = 0;  // probe press depth below the rest surface
};

std::array<rt::ToolPose, 2> poses_at(const Scenario& sc, std::size_t tick, bool probe_active = true) {
  std::array<rt::ToolPose, 2> p;
  const V3 s = sc.path->at(tick);
  p[0].tip_m = V3(s.x(), s.y(), s.z() + sc.tools[0].radius_m - sc.depth_m);
  p[0].active = probe_active;
  p[1].tip_m = sc.retractor_tip;
  p[1].active = true;
  return p;
}

struct Counts {
  double probe_mean = 0, other_mean = 0, probe_sd = 0;
  double near_mean = 0, slots_mean = 0, iterations_mean = 0;  // near nodes, slots in use, active-set passes
  int probe_min = 0, probe_max = 0;
  std::uint64_t not_converged = 0, cap = 0, ill = 0, truncated = 0, failed = 0, over_budget = 0, slip_limited = 0;
  double work_mean = 0, work_max = 0;  // ContactState::work (units, rt::kWorkPerUs per us on the reference machine)
};

struct PointTally {
  double sum = 0, sum2 = 0, other = 0, near = 0, slots = 0, iterations = 0, work = 0, work_max = 0;
  int mn = std::numeric_limits<int>::max(), mx = 0;
  std::uint64_t n = 0, not_converged = 0, cap = 0, ill = 0, truncated = 0, failed = 0, over_budget = 0,
                slip_limited = 0;
  void add(const rt::ContactState& s) {
    const int k = s.tools[0].num_points;
    sum += k, sum2 += static_cast<double>(k) * k, other += s.tools[1].num_points;
    mn = std::min(mn, k), mx = std::max(mx, k), ++n;
    near += s.num_near, iterations += s.iterations;
    slots += s.num_slots;
    not_converged += (s.status & rt::kNotConverged) != 0;
    cap += (s.status & rt::kCapReached) != 0;
    ill += (s.status & rt::kIllConditioned) != 0;
    truncated += (s.status & rt::kNearTruncated) != 0;
    failed += (s.status & rt::kSolveFailed) != 0;
    over_budget += (s.status & rt::kOverBudget) != 0;
    slip_limited += (s.status & rt::kSlipLimited) != 0;
    work += s.work, work_max = std::max(work_max, s.work);
  }
  Counts counts() const {
    Counts c;
    if (!n) return c;
    const double dn = static_cast<double>(n);
    c.probe_mean = sum / dn, c.other_mean = other / dn;
    c.near_mean = near / dn, c.slots_mean = slots / dn, c.iterations_mean = iterations / dn;
    c.probe_sd = std::sqrt(std::max(0.0, sum2 / dn - c.probe_mean * c.probe_mean));
    c.probe_min = mn, c.probe_max = mx;
    c.not_converged = not_converged, c.cap = cap, c.ill = ill, c.truncated = truncated, c.failed = failed;
    c.over_budget = over_budget, c.slip_limited = slip_limited;
    c.work_mean = work / dn, c.work_max = work_max;
    return c;
  }
};

// A short untimed run: the point counts a configuration gives.
Counts pilot(const Scenario& sc, rt::ContactLaw law, std::size_t ticks, std::size_t settle, bool probe_active = true) {
  rt::ContactConfig cfg;
  cfg.law = law;
  const rt::ContactSolver solver(*sc.model, cfg, std::span<const rt::ToolSpec>(sc.tools, 2));
  auto st = std::make_unique<rt::ContactState>(*sc.model);
  PointTally tally;
  for (std::size_t k = 0; k < settle + ticks; ++k) {
    const auto p = poses_at(sc, k, probe_active);
    solver.step(p, st.get());
    if (k >= settle) tally.add(*st);
    if (st->tools[0].num_points >= 96) break;  // 1.5 x the largest target: more than any case needs
  }
  return tally.counts();
}

// ---- Part 1: the timed contact + force + safety tick -------------------------------------------------------------
struct CaseResult {
  std::string name;  // "1 point", ...
  int target = 0;
  rt::ContactLaw law = rt::ContactLaw::kFrictionless;
  std::string precision;
  double radius_m = 0, depth_m = 0;
  Summary t;
  Counts counts;
  std::uint64_t force_clamped = 0;
  std::uint32_t faults = 0;
  double ratio_p50 = 0, ratio_p999 = 0;  // against the baseline named below
  std::string baseline;
  double ratio_p50_f1 = 0;                            // p50 over the frictionless ~1-point p50 (float32), same run
  double ratio_p999_floor = 0;                        // p99.9 over the fixed 15 us task's p99.9, same run
  double us_per_kwork_p50 = 0, us_per_kwork_p99 = 0;  // measured time per 1000 work units, ticks with >= 5000 units
  bool goal_ratio = true, goal_floor = true, goal_clean = true;
  std::array<double, 4> by_it_share{}, by_it_p50{};  // share of ticks and median time with 0, 1, 2, >= 3 iterations
};

CaseResult run_case(const Scenario& sc, rt::ContactLaw law, std::size_t warmup, std::size_t ticks, const Rig& rig,
                    int cpu, RtThreadInfo* rt_info) {
  rt::ContactConfig cfg;
  cfg.law = law;
  const rt::ContactSolver solver(*sc.model, cfg, std::span<const rt::ToolSpec>(sc.tools, 2));
  auto st = std::make_unique<rt::ContactState>(*sc.model);
  rt::SafetyConfig scfg;
  scfg.workspace_min_m = V3::Constant(-1.0);
  scfg.workspace_max_m = V3::Constant(1.0);
  rt::Safety safety(scfg);
  const V3 home(sc.path->cx, sc.path->cy, sc.path->hc + 0.015);  // the device origin, scene frame
  // Poses precomputed for one loop of the path (the path is periodic).
  std::vector<std::array<rt::ToolPose, 2>> poses;
  std::vector<V3> x_dev, v_dev;
  const std::size_t n = sc.path->surf.size();
  for (std::size_t k = 0; k < n; ++k) {
    poses.push_back(poses_at(sc, k));
    x_dev.push_back(rig.R.transpose() * (poses.back()[0].tip_m - home));
  }
  for (std::size_t k = 0; k < n; ++k) v_dev.push_back((x_dev[(k + 1) % n] - x_dev[k]) / kTick_s);
  std::vector<std::int64_t> samples;
  samples.reserve(ticks);
  PointTally tally;
  std::array<std::vector<std::int64_t>, 4> by_it;  // per-tick times by active-set iterations 0, 1, 2, >= 3
  std::vector<std::int64_t> per_kwork;             // ns per 1000 work units, heavy ticks only (the budget's scale)
  per_kwork.reserve(ticks);
  for (auto& v : by_it) v.reserve(ticks);
  double sink = 0;
  *rt_info = run_rt(cpu, 80, [&] {
    safety.filter_force(0, kTick_s, V3::Zero(), x_dev[0], V3::Zero(), false);  // release, then hold: arms
    Breather breather;
    for (std::size_t k = 0; k < warmup + ticks; ++k) {
      breather.maybe_rest();
      const std::size_t i = k % n;
      const std::uint64_t tick = k + 1;
      const std::int64_t t0 = now_ns();
      solver.step(poses[i], st.get());
      const V3 f_model = rig.R.transpose() * st->tools[0].force_N;  // only the probe is on the device
      const V3 f_out = safety.filter_force(tick, kTick_s, f_model, x_dev[i], v_dev[i], true);
      const V3 tau = safety.filter_torque(tick, kTick_s, rig.device->motor_torque(rig.J.transpose() * f_out), true);
      const std::int64_t t1 = now_ns();
      sink += tau.x();
      if (k >= warmup) {
        samples.push_back(t1 - t0);
        by_it[static_cast<std::size_t>(std::min(st->iterations, 3))].push_back(t1 - t0);
        if (st->work >= 5000)
          per_kwork.push_back(static_cast<std::int64_t>(1e3 * static_cast<double>(t1 - t0) / st->work));
        tally.add(*st);
      }
    }
  });
  CaseResult r;
  for (std::size_t i = 0; i < by_it.size(); ++i) {
    r.by_it_share[i] = static_cast<double>(by_it[i].size()) / static_cast<double>(std::max<std::size_t>(1, ticks));
    r.by_it_p50[i] = by_it[i].empty() ? 0 : summarize(std::move(by_it[i])).p50;
  }
  if (!per_kwork.empty()) {
    const Summary w = summarize(std::move(per_kwork));
    r.us_per_kwork_p50 = 1e-3 * w.p50, r.us_per_kwork_p99 = 1e-3 * w.p99;
  }
  r.law = law;
  r.radius_m = sc.tools[0].radius_m;
  r.depth_m = sc.depth_m;
  r.t = summarize(std::move(samples));
  r.counts = tally.counts();
  r.force_clamped = safety.stats().force_clamped_ticks;
  r.faults = safety.faults() | (std::isfinite(sink) ? 0u : 0x80000000u);
  return r;
}

// The machine's own tail for a task of a given length: a fixed chain of dependent arithmetic calibrated to take
// about `target_ns`, timed exactly like a tick (same thread, CPU, priority, breather). Whatever p99.9 it shows is
// interrupts, the hypervisor and the timer, not our code: the floor under every compute figure of that length.
Summary machine_floor(double target_ns, std::size_t ticks, int cpu, std::uint64_t* iters_out) {
  auto chain = [](std::uint64_t n) noexcept {
    double x = 1.0;
    for (std::uint64_t i = 0; i < n; ++i) x = x * 0.999999 + 1e-7;
    return x;
  };
  volatile double sink = 0;
  std::uint64_t n = 1000;
  std::vector<std::int64_t> v;
  v.reserve(ticks);
  run_rt(cpu, 80, [&] {
    for (int round = 0; round < 20; ++round) {  // calibrate: median of 200 runs per guess
      std::vector<std::int64_t> c;
      for (int k = 0; k < 200; ++k) {
        const std::int64_t t0 = now_ns();
        sink = sink + chain(n);
        c.push_back(now_ns() - t0);
      }
      std::nth_element(c.begin(), c.begin() + 100, c.end());
      const double med = static_cast<double>(std::max<std::int64_t>(1, c[100]));
      if (std::fabs(med - target_ns) < 0.02 * target_ns) break;
      n = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(static_cast<double>(n) * target_ns / med));
    }
    Breather breather;
    for (std::size_t k = 0; k < ticks; ++k) {
      breather.maybe_rest();
      const std::int64_t t0 = now_ns();
      sink = sink + chain(n);
      v.push_back(now_ns() - t0);
    }
  });
  *iters_out = n;
  return summarize(std::move(v));
}

// The cost of the timing itself: an empty region between the two clock reads.
Summary clock_overhead(std::size_t ticks, int cpu) {
  std::vector<std::int64_t> v;
  v.reserve(ticks);
  run_rt(cpu, 80, [&] {
    for (std::size_t k = 0; k < ticks; ++k) {
      const std::int64_t t0 = now_ns();
      const std::int64_t t1 = now_ns();
      v.push_back(t1 - t0);
    }
  });
  return summarize(std::move(v));
}

// ---- the controller on the simulated rig -------------------------------------------------------------------------
// The hand's script, device frame: press the probe `depth` below the surface at the start of the path and slide it
// along the path, either continuously (cycles = false) or in press-slide-release cycles of 2 s.
std::vector<drivers::HandWaypoint> hand_script(const Scenario& sc, const Rig& rig, const V3& home, double duration_s,
                                               bool cycles) {
  std::vector<drivers::HandWaypoint> w;
  auto dev = [&](const V3& scene) { return V3(rig.R.transpose() * (scene - home)); };
  const double r = sc.tools[0].radius_m;
  auto press_point = [&](double th) {
    const std::size_t n = sc.path->surf.size();
    const auto k = static_cast<std::size_t>(std::lround(th / (2 * M_PI) * static_cast<double>(n))) % n;
    const V3 s = sc.path->surf[k];
    return V3(s.x(), s.y(), s.z() + r - sc.depth_m);
  };
  const V3 above = press_point(0) + V3(0, 0, 0.006);
  w.push_back({0.0, V3::Zero()});
  constexpr int kPerLoop = 8;
  const double seg_s = 2 * M_PI * kPathRadius_m / kSpeed_m_s / kPerLoop;  // 5 cm/s on average
  if (!cycles) {
    w.push_back({0.2, dev(above)});
    w.push_back({0.5, dev(press_point(0))});
    double t = 0.5;
    for (int i = 1; t < duration_s; ++i) {
      t += seg_s;
      w.push_back({t, dev(press_point(2 * M_PI * (i % kPerLoop) / kPerLoop))});
    }
    return w;
  }
  for (double t0 = 0.2; t0 < duration_s; t0 += 2.0) {
    w.push_back({t0, dev(above)});
    w.push_back({t0 + 0.3, dev(press_point(0))});
    double t = t0 + 0.3;
    for (int i = 1; i <= 2 * kPerLoop; ++i) {
      t += seg_s;
      w.push_back({t, dev(press_point(2 * M_PI * (i % kPerLoop) / kPerLoop))});
    }
    w.push_back({t + 0.3, dev(above)});
  }
  return w;
}

// Everything one controller needs, preallocated.
struct ControllerRig {
  Rig rig;
  std::unique_ptr<rt::ContactSolver> solver;
  std::unique_ptr<drivers::SimRig> sim;
  std::unique_ptr<rt::Controller> controller;
  std::unique_ptr<rt::ControllerState> state;
};

std::int64_t stage_clock() noexcept { return now_ns(); }

ControllerRig make_controller(const Scenario& sc, double duration_s, bool cycles) {
  ControllerRig c;
  c.rig = make_rig();
  rt::ContactConfig cfg;  // frictionless, the default
  c.solver = std::make_unique<rt::ContactSolver>(*sc.model, cfg, std::span<const rt::ToolSpec>(sc.tools, 2));
  const V3 home(sc.path->cx, sc.path->cy, sc.path->hc + 0.015);
  drivers::SimRigConfig sim = drivers::default_sim_config(rt::DeviceKind::kPhantom);
  sim.hand_waypoints = hand_script(sc, c.rig, home, duration_s, cycles);
  // A firm grip: with the default 300 N/m the joints' breakaway friction (~0.06 N at the handle) alone would leave
  // the hand 0.2 mm short of a 0.25 mm press.
  sim.hand_stiffness_N_m = 2000.0;
  sim.hand_damping_Ns_m = 8.0;
  sim.enable_held = {{0.1, std::numeric_limits<double>::infinity()}};
  c.sim = std::make_unique<drivers::SimRig>(*c.rig.device, sim);
  rt::ControllerConfig cc;
  cc.R_scene_device = c.rig.R;
  cc.t_scene_device_m = home;
  cc.mounts[1].kind = rt::ToolMount::Kind::kFixed;
  cc.mounts[1].tip_scene_m = sc.retractor_tip;
  c.controller = std::make_unique<rt::Controller>(*c.rig.device, *c.sim, *c.solver, cc, &stage_clock);
  rt::SafetyConfig safety;
  const rt::WorkspaceBox box = rt::default_workspace_box(rt::DeviceKind::kPhantom);
  safety.workspace_min_m = box.min_m;
  safety.workspace_max_m = box.max_m;
  c.state = std::make_unique<rt::ControllerState>(*sc.model, safety);
  return c;
}

struct ControllerResult {
  std::array<Summary, rt::kNumStages> stage;
  Counts counts;
  std::uint32_t faults = 0;
  double peak_force_N = 0;
};

ControllerResult run_controller(const Scenario& sc, std::size_t warmup, std::size_t ticks, int cpu,
                                RtThreadInfo* info) {
  const double duration = static_cast<double>(warmup + ticks) * kTick_s + 1.0;
  ControllerRig c = make_controller(sc, duration, false);
  PointTally tally;
  c.sim->start(0);
  *info = run_rt(cpu, 80, [&] {
    std::int64_t t = 0;
    Breather breather;
    for (std::size_t k = 0; k < warmup + ticks; ++k) {
      breather.maybe_rest();
      if (k == warmup)
        for (auto& h : c.state->stage_hist) h.reset();
      t += 1'000'000;
      c.controller->step(t, false, c.state.get());
      if (k >= warmup) tally.add(c.state->contact);
    }
  });
  ControllerResult r;
  for (int i = 0; i < rt::kNumStages; ++i) r.stage[static_cast<std::size_t>(i)] = summarize(c.state->stage_hist[i]);
  r.counts = tally.counts();
  r.faults = c.state->safety.faults();
  r.peak_force_N = c.state->peak_force_N;
  return r;
}

// ---- Part 2: wake-up jitter -----------------------------------------------------------------------------------------
class ControllerTask final : public rt::Task {
 public:
  explicit ControllerTask(ControllerRig* c, std::int64_t period_ns) : c_(c), period_ns_(period_ns) {}
  void on_start(std::int64_t first_deadline_ns) noexcept override {
    try {
      c_->sim->start(first_deadline_ns - period_ns_);
    } catch (...) {
      failed_ = true;
    }
  }
  void tick(const rt::TickInfo& info) noexcept override {
    c_->controller->step(info.deadline_ns, info.overrun_fault, c_->state.get());
    const int n = c_->state->contact.num_points;
    contact_ticks_ += n > 0;
    peak_points_ = std::max(peak_points_, n);
  }
  std::uint64_t contact_ticks_ = 0;
  int peak_points_ = 0;
  bool failed_ = false;

 private:
  ControllerRig* c_;
  std::int64_t period_ns_;
};

struct JitterResult {
  double rate_hz = 0;
  Summary ours, compute;
  std::uint64_t ticks = 0, overruns = 0, skipped = 0;
  std::string rt_summary;
  std::vector<std::string> warnings;
  std::uint64_t contact_ticks = 0;
  int peak_points = 0;
  std::uint32_t faults = 0;
  bool cyclictest_ran = false;
  std::string cyclictest_cmd, cyclictest_note;
  Summary cyc;  // ns, from its 1-us histogram (percentiles: bucket upper bounds, capped at the max)
  std::uint64_t cyc_overflows = 0;
};

void run_ours(const Scenario& sc, double rate, double seconds, int cpu, JitterResult* r) {
  ControllerRig c = make_controller(sc, seconds + 1.0, true);
  rt::RtConfig rc;
  rc.policy = rt::RealtimePolicy::kIgnore;
  rc.priority = 80;
  rc.cpu = cpu;
  rc.rate_hz = rate;
  rt::PeriodicLoop loop(rc);
  ControllerTask task(&c, rc.period_ns());
  rt::LoopLimits lim;
  lim.max_duration_ns = static_cast<std::int64_t>(seconds * 1e9);
  loop.start(task, lim);
  loop.join();
  const rt::LoopStats& s = loop.stats();
  r->rate_hz = rate;
  r->ours = summarize(s.wake_jitter_ns);
  r->compute = summarize(s.compute_ns);
  r->ticks = s.counters.ticks;
  r->overruns = s.counters.overruns;
  r->skipped = s.counters.skipped_deadlines;
  r->rt_summary = loop.report().summary();
  r->warnings = loop.report().warnings;
  r->contact_ticks = task.contact_ticks_;
  r->peak_points = task.peak_points_;
  r->faults = c.state->safety.faults();
}

bool have_program(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::stringstream ss(path ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(ss, dir, ':');)
    if (!dir.empty() && access((fs::path(dir) / name).c_str(), X_OK) == 0) return true;
  return false;
}

void run_cyclictest(double rate, double seconds, int cpu, JitterResult* r) {
  if (!have_program("cyclictest")) {
    r->cyclictest_note = "cyclictest not found (rt-tests; scripts/setup installs it)";
    return;
  }
  const long interval_us = std::lround(1e6 / rate);
  const long loops = std::lround(seconds * rate);
  std::string cmd = "cyclictest -m" + std::string(geteuid() == 0 ? " -p80" : "") + " -i" + std::to_string(interval_us) +
                    " -l" + std::to_string(loops) + (cpu >= 0 ? " -a" + std::to_string(cpu) : std::string()) +
                    " -q -h400";
  if (geteuid() != 0) r->cyclictest_note = "not root: cyclictest without -p80 (SCHED_OTHER)";
  r->cyclictest_cmd = cmd;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) {
    r->cyclictest_note = "popen failed";
    return;
  }
  std::vector<std::uint64_t> hist(400, 0);
  double mn = -1, mx = -1, avg = -1;
  std::string all;
  char line[512];
  while (std::fgets(line, sizeof line, p)) {
    all += line;
    unsigned long long a = 0, b = 0;
    if (line[0] != '#' && std::sscanf(line, "%llu %llu", &a, &b) == 2) {
      if (a < hist.size()) hist[a] += b;
    } else if (std::sscanf(line, "# Min Latencies: %llu", &a) == 1) {
      mn = static_cast<double>(a);
    } else if (std::sscanf(line, "# Avg Latencies: %llu", &a) == 1) {
      avg = static_cast<double>(a);
    } else if (std::sscanf(line, "# Max Latencies: %llu", &a) == 1) {
      mx = static_cast<double>(a);
    } else if (std::sscanf(line, "# Histogram Overflows: %llu", &a) == 1) {
      r->cyc_overflows = a;
    }
  }
  const int rc = pclose(p);
  std::uint64_t total = r->cyc_overflows;
  for (auto h : hist) total += h;
  if (rc != 0 || mx < 0 || total == 0) {
    r->cyclictest_note = "cyclictest failed (status " + std::to_string(rc) + "): " + all.substr(0, 300);
    return;
  }
  auto pct = [&](double q) {
    const auto rank = static_cast<std::uint64_t>(std::ceil(q / 100.0 * static_cast<double>(total)));
    std::uint64_t acc = 0;
    for (std::size_t i = 0; i < hist.size(); ++i) {
      acc += hist[i];
      if (acc >= std::max<std::uint64_t>(rank, 1)) return std::min(static_cast<double>(i + 1), mx);
    }
    return mx;  // in the overflow bucket: the max is the only bound
  };
  r->cyclictest_ran = true;
  r->cyc.n = total;
  r->cyc.min = 1000 * mn;
  r->cyc.p50 = 1000 * pct(50);
  r->cyc.p99 = 1000 * pct(99);
  r->cyc.p999 = 1000 * pct(99.9);
  r->cyc.max = 1000 * mx;
  r->cyc.mean = 1000 * avg;
}

// A CPU + cache load on `cpu`: a child process sweeping 8 MiB, killed by pid at the end.
class Load {
 public:
  explicit Load(int cpu) {
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        sched_setaffinity(0, sizeof set, &set);
      }
      std::vector<std::uint64_t> buf(1 << 20, 1);
      for (std::uint64_t i = 0;; ++i)
        for (std::size_t j = 0; j < buf.size(); j += 8) buf[j] = buf[j] * 3 + i;
    }
  }
  ~Load() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  bool ok() const { return pid_ > 0; }
  Load(const Load&) = delete;
  Load& operator=(const Load&) = delete;

 private:
  pid_t pid_ = -1;
};

void make_parent(const std::string& path) {
  const fs::path p = fs::path(path).parent_path();
  if (!p.empty()) fs::create_directories(p);
}

[[noreturn]] void usage(const char* argv0, int rc) {
  std::fprintf(
      rc ? stderr : stdout,
      "usage: %s [--scene config/scenes/liver_fine.toml] [--ticks 20000] [--warmup 2000]\n"
      "          [--search-ticks 250] [--jitter-seconds 10] [--rates 1000,4000] [--no-cyclictest]\n"
      "          [--no-float64] [--load] [--laws frictionless,coulomb,sticky] [--cases 1,4,16,64] [--csv out.csv]\n"
      "          [--json out.json]\n"
      "Part 1: per-tick contact + force + safety compute on the scene's bank with a sliding probe (about\n"
      "1, 4, 16 and 64 points) and a fixed retractor, for the frictionless, coulomb and sticky laws, and the\n"
      "whole Controller::step on a SimRig. Part 2: PeriodicLoop wake-up jitter running the controller\n"
      "next to cyclictest (same priority 80, interval and CPU), optionally under --load on the other core.\n",
      argv0);
  std::exit(rc);
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_arg = "config/scenes/liver_fine.toml", csv, json;
  std::size_t ticks = 20000, warmup = 2000, search_ticks = 250;
  double jitter_s = 10;
  std::vector<double> rates = {1000, 4000};
  bool cyclictest = true, float64 = true, load = false;
  std::string laws = "frictionless,coulomb,sticky";
  std::string cases_sel = ",1,4,16,64,";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s: %s needs a value\n", argv[0], a.c_str());
        usage(argv[0], 2);
      }
      return argv[++i];
    };
    try {
      if (a == "--scene") {
        scene_arg = value();
      } else if (a == "--ticks") {
        ticks = std::stoul(value());
      } else if (a == "--warmup") {
        warmup = std::stoul(value());
      } else if (a == "--search-ticks") {
        search_ticks = std::stoul(value());
      } else if (a == "--jitter-seconds") {
        jitter_s = std::stod(value());
      } else if (a == "--rates") {
        rates.clear();
        std::stringstream ss(value());
        for (std::string r; std::getline(ss, r, ',');) rates.push_back(std::stod(r));
      } else if (a == "--no-cyclictest") {
        cyclictest = false;
      } else if (a == "--no-float64") {
        float64 = false;
      } else if (a == "--load") {
        load = true;
      } else if (a == "--laws") {
        laws = value();
      } else if (a == "--cases") {
        cases_sel = "," + value() + ",";
      } else if (a == "--csv") {
        csv = value();
      } else if (a == "--json") {
        json = value();
      } else if (a == "-h" || a == "--help") {
        usage(argv[0], 0);
      } else {
        std::fprintf(stderr, "%s: unknown argument '%s'\n", argv[0], a.c_str());
        usage(argv[0], 2);
      }
    } catch (const std::logic_error&) {
      std::fprintf(stderr, "%s: %s: not a number\n", argv[0], a.c_str());
      usage(argv[0], 2);
    }
  }
  if (ticks < 1 || search_ticks < 1 || !(jitter_s >= 0)) usage(argv[0], 2);
  for (double r : rates)
    if (!(r >= 1 && r <= 100000)) usage(argv[0], 2);
  fs::path scene_path = scene_arg;
#ifdef TENSORHAP_SOURCE_DIR
  if (scene_path.is_relative() && !fs::exists(scene_path) && fs::exists(fs::path(TENSORHAP_SOURCE_DIR) / scene_path))
    scene_path = fs::path(TENSORHAP_SOURCE_DIR) / scene_path;
#endif

  const fs::path dir = fs::temp_directory_path() / ("tensorhap-bench-tick-" + std::to_string(getpid()));
  try {
    const Machine mach = machine();
    const int cpu = mach.nproc >= 2 ? 1 : -1;
    const int other_cpu = mach.nproc >= 2 ? 0 : -1;
    const std::string load_start = loadavg();
    std::printf("tensorhap per-tick benchmark\n");
    std::printf("  machine      %ld CPUs, %s; %s; host %s; euid %d\n", mach.nproc, mach.cpu.c_str(),
                mach.kernel.c_str(), mach.host.c_str(), static_cast<int>(geteuid()));
    std::printf("  load average %s at start%s\n", load_start.c_str(),
                load ? "; --load: a busy child on the other CPU during Part 2" : "");

    // The bank, built in-process, as float32 (the scene's precision) and float64 (same blocks).
    const std::int64_t tb = now_ns();
    const scene::Scene scn = scene::load_scene(scene_path);
    const scene::Model model = scene::build_model(scn);
    builder::BuildOptions bopt;
    builder::BuildResult built = builder::build_bank(model, bopt);
    fs::create_directories(dir);
    built.data.precision = bank::Precision::kFloat32;
    bank::write_bank(dir / "f32.bank", built.data);
    if (float64) {
      built.data.precision = bank::Precision::kFloat64;
      bank::write_bank(dir / "f64.bank", built.data);
    }
    const bank::Bank bank32 = bank::Bank::open(dir / "f32.bank");
    std::unique_ptr<bank::Bank> bank64;
    if (float64) bank64 = std::make_unique<bank::Bank>(bank::Bank::open(dir / "f64.bank"));
    const rt::ContactModel cm32(bank32);
    std::unique_ptr<rt::ContactModel> cm64;
    if (float64) cm64 = std::make_unique<rt::ContactModel>(*bank64);
    std::printf(
        "  scene        %s (%s): %zu nodes, %zu candidates, %zu stored nodes, %zu surface triangles, %zu blocks "
        "(threshold %g); bank built in %.1f s\n",
        scn.name.c_str(), scene_path.string().c_str(), model.mesh.num_nodes(), model.candidates.size(),
        cm32.num_stored(), cm32.num_triangles(), built.data.block_node.size(), scn.threshold,
        1e-9 * static_cast<double>(now_ns() - tb));

    // Geometry: the retractor (the scene's [[tool]] "retractor" spot, lowered onto the surface until it has a
    // couple of points) and the probe's path, the flattest spot >= 2.5 cm away.
    const Surface surf(cm32);
    Scenario sc;
    sc.model = &cm32;
    sc.tools[0].radius_m = 0.002;
    sc.tools[1].shape = rt::ToolShape::kCapsule;
    sc.tools[1].radius_m = 0.003;
    sc.tools[1].length_m = 0.04;
    sc.tools[1].axis = V3(0, 0.5, 1).normalized();
    const V3 r_xy(-0.00507, 0.03063, 0);  // liver_fine's retractor (config/scenes/liver_fine.toml)
    double sep_used = 0;
    const Path path = choose_path(cm32, surf, r_xy, 0.025, &sep_used);
    sc.path = &path;
    double hr = 0;
    if (!surf.height(r_xy.x(), r_xy.y(), &hr)) throw std::runtime_error("no surface under the retractor");
    double r_depth = 0;
    Counts rc{};
    for (double d = 0.0005; d <= 0.004 + 1e-12; d += 0.00025) {
      sc.retractor_tip = V3(r_xy.x(), r_xy.y(), hr + sc.tools[1].radius_m - d);
      rc = pilot(sc, rt::ContactLaw::kFrictionless, 50, 20, false);
      r_depth = d;
      if (rc.other_mean >= 2) break;
    }
    std::printf(
        "  retractor    capsule r 3 mm, 4 cm, axis (0, 0.5, 1)/|.|, tip at (%.4f, %.4f, %.4f) m: %.1f mm into the "
        "surface, %.1f points alone\n",
        sc.retractor_tip.x(), sc.retractor_tip.y(), sc.retractor_tip.z(), 1e3 * r_depth, rc.other_mean);
    std::printf(
        "  probe path   circle r %.0f mm around (%.4f, %.4f) m (surface z %.4f m, %.1f cm from the retractor), "
        "%zu ticks per loop at %.0f cm/s\n",
        1e3 * kPathRadius_m, path.cx, path.cy, path.hc, 1e2 * std::hypot(path.cx - r_xy.x(), path.cy - r_xy.y()),
        path.surf.size(), 1e2 * kSpeed_m_s);
    std::fflush(stdout);

    // The search: probe radius x press depth, frictionless, for steady sets of about 1, 4, 16 and 64 points.
    struct Combo {
      double r = 0, d = 0;
      Counts c;
    };
    std::vector<Combo> combos;
    const std::int64_t ts = now_ns();
    for (double r_mm : {0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0})
      for (double d_mm : {0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0}) {
        if (d_mm > r_mm) continue;
        Scenario s = sc;
        s.tools[0].radius_m = 1e-3 * r_mm;
        s.depth_m = 1e-3 * d_mm;
        combos.push_back(
            {s.tools[0].radius_m, s.depth_m,
             pilot(s, rt::ContactLaw::kFrictionless, search_ticks, std::min<std::size_t>(50, search_ticks))});
        if (combos.back().c.probe_max >= 96) break;  // deeper presses only add points: 1.5 x the largest target
      }
    constexpr int kTargets = 4;
    const int targets[kTargets] = {1, 4, 16, 64};
    Combo chosen[kTargets];
    for (int t = 0; t < kTargets; ++t) {
      double best = std::numeric_limits<double>::infinity();
      for (const Combo& c : combos) {
        // Close to the target on average, steady (small spread), and never empty.
        const double score = std::fabs(c.c.probe_mean - targets[t]) / targets[t] + 0.5 * c.c.probe_sd / targets[t] +
                             (c.c.probe_min == 0 ? 1.0 : 0.0) + (c.c.not_converged ? 0.2 : 0.0);
        if (score < best) best = score, chosen[t] = c;
      }
    }
    std::printf("  search       %zu radius x depth combinations x %zu ticks in %.1f s:\n", combos.size(), search_ticks,
                1e-9 * static_cast<double>(now_ns() - ts));
    for (int t = 0; t < kTargets; ++t)
      std::printf("    ~%-2d points: probe r %.1f mm, press %.2f mm -> %.2f +- %.2f points (%d..%d), retractor %.1f\n",
                  targets[t], 1e3 * chosen[t].r, 1e3 * chosen[t].d, chosen[t].c.probe_mean, chosen[t].c.probe_sd,
                  chosen[t].c.probe_min, chosen[t].c.probe_max, chosen[t].c.other_mean);
    std::fflush(stdout);

    // ---- Part 1
    const rt::RtStatus lock = rt::lock_memory();
    const Rig rig = make_rig();
    RtThreadInfo rt_info;
    const Summary overhead = clock_overhead(ticks, cpu);
    struct Floor {
      double target_ns;
      std::uint64_t iters = 0;
      Summary s;
    };
    std::vector<Floor> floors;
    for (double t_ns : {2000.0, 5000.0, 15000.0}) {
      Floor f{t_ns, 0, {}};
      f.s = machine_floor(t_ns, ticks, cpu, &f.iters);
      floors.push_back(f);
    }
    std::vector<CaseResult> cases;
    for (rt::ContactLaw law : {rt::ContactLaw::kFrictionless, rt::ContactLaw::kCoulomb, rt::ContactLaw::kSticky})
      for (int t = 0; t < kTargets; ++t) {
        const char* law_name = law == rt::ContactLaw::kFrictionless ? "frictionless"
                               : law == rt::ContactLaw::kCoulomb    ? "coulomb"
                                                                    : "sticky";
        if (laws.find(law_name) == std::string::npos) continue;
        if (cases_sel.find("," + std::to_string(targets[t]) + ",") == std::string::npos) continue;
        Scenario s = sc;
        s.tools[0].radius_m = chosen[t].r;
        s.depth_m = chosen[t].d;
        CaseResult r = run_case(s, law, warmup, ticks, rig, cpu, &rt_info);
        r.target = targets[t];
        r.name = "~" + std::to_string(targets[t]) + " pt";
        r.precision = "float32";
        cases.push_back(r);
        if (float64 && law == rt::ContactLaw::kFrictionless) {
          s.model = cm64.get();
          CaseResult r64 = run_case(s, law, warmup, ticks, rig, cpu, &rt_info);
          r64.target = targets[t];
          r64.name = r.name;
          r64.precision = "float64";
          r64.ratio_p50 = r64.t.p50 / r.t.p50;
          r64.ratio_p999 = r64.t.p999 / r.t.p999;
          r64.baseline = "float32, same case";
          cases.push_back(r64);
        }
      }
    for (CaseResult& c : cases) {
      if (c.precision != "float32") continue;
      for (const CaseResult& b : cases)
        if (b.precision == "float32" && b.law == c.law && b.target == 1) {
          c.ratio_p50 = c.t.p50 / b.t.p50;
          c.ratio_p999 = c.t.p999 / b.t.p999;
          c.baseline = std::string("~1 pt, ") + law_name(c.law);
        }
    }
    // Issue 14's ratios: against the frictionless ~1-point p50 and the fixed 15 us task's p99.9, both of this run.
    double f1_p50 = 0;
    for (const CaseResult& b : cases)
      if (b.precision == "float32" && b.law == rt::ContactLaw::kFrictionless && b.target == 1) f1_p50 = b.t.p50;
    const double floor15_p999 = floors.back().s.p999;
    for (CaseResult& c : cases) {
      c.ratio_p50_f1 = f1_p50 > 0 ? c.t.p50 / f1_p50 : 0.0;
      c.ratio_p999_floor = c.t.p999 / floor15_p999;
      c.goal_ratio = goal_p50_ratio(c.target) == 0 || (f1_p50 > 0 && c.ratio_p50_f1 <= goal_p50_ratio(c.target));
      c.goal_floor = c.ratio_p999_floor <= kGoalFloorRatio;
      c.goal_clean = c.counts.cap == 0 && c.counts.not_converged == 0;
    }
    auto goal_met = [](const CaseResult& c) { return c.goal_ratio && c.goal_floor && c.goal_clean; };
    RtThreadInfo ctl_info;
    Scenario s1 = sc;
    s1.tools[0].radius_m = chosen[0].r;
    s1.depth_m = chosen[0].d;
    const ControllerResult ctl = run_controller(s1, warmup, ticks, cpu, &ctl_info);

    std::printf(
        "\nPart 1: per-tick compute (contact + force + safety), %zu ticks per case after %zu warm-up, back to "
        "back\n",
        ticks, warmup);
    std::printf("  thread: %s, %s; memory %s%s%s\n", rt_info.fifo ? "SCHED_FIFO 80" : "SCHED_OTHER",
                rt_info.pinned ? ("CPU " + std::to_string(cpu)).c_str() : "not pinned",
                lock.ok ? "locked" : "not locked", rt_info.note.empty() ? "" : "; ", rt_info.note.c_str());
    if (!lock.ok) std::printf("  (mlockall: %s)\n", lock.message.c_str());
    std::printf("  clock pair (empty region): min %.0f ns, median %.0f ns, p99.9 %.0f ns\n", overhead.min, overhead.p50,
                overhead.p999);
    for (const Floor& f : floors)
      std::printf(
          "  machine floor (fixed %2.0f us of dependent arithmetic, %llu steps, timed like a tick): min %6.2f  p50 "
          "%6.2f  p99 %6.2f  p99.9 %6.2f  max %7.2f us\n",
          1e-3 * f.target_ns, static_cast<unsigned long long>(f.iters), 1e-3 * f.s.min, 1e-3 * f.s.p50, 1e-3 * f.s.p99,
          1e-3 * f.s.p999, 1e-3 * f.s.max);
    std::printf("  %-13s %-7s %-8s %5s %5s %15s %4s %5s %5s %4s | %7s %7s %7s %8s %8s | %6s %7s %7s %8s  %s\n", "law",
                "case", "bank", "r mm", "d mm", "probe pts", "retr", "near", "slots", "iter", "min us", "p50 us",
                "p99 us", "p99.9 us", "max us", "x p50", "x p99.9", "x f1p50", "x fl15", "goal");
    for (const CaseResult& c : cases) {
      char pts[40];
      std::snprintf(pts, sizeof pts, "%.1f (%d..%d)", c.counts.probe_mean, c.counts.probe_min, c.counts.probe_max);
      std::printf(
          "  %-13s %-7s %-8s %5.1f %5.2f %15s %4.1f %5.0f %5.1f %4.1f | %7s %7s %7s %8s %8s | %6.2f %7.2f %7.2f %8.2f  "
          "%s\n",
          law_name(c.law), c.name.c_str(), c.precision.c_str(), 1e3 * c.radius_m, 1e3 * c.depth_m, pts,
          c.counts.other_mean, c.counts.near_mean, c.counts.slots_mean, c.counts.iterations_mean, us(c.t.min).c_str(),
          us(c.t.p50).c_str(), us(c.t.p99).c_str(), us(c.t.p999).c_str(), us(c.t.max).c_str(), c.ratio_p50,
          c.ratio_p999, c.ratio_p50_f1, c.ratio_p999_floor, goal_met(c) ? "MET" : "NOT MET");
    }
    std::printf(
        "  (near: near nodes evaluated per pass; slots: distinct constrained nodes; iter: ContactState::iterations, 0 "
        "= one solve)\n");
    std::printf("  (x p50, x p99.9: ratio to the ~1 pt case of the same law; float64 rows: to the float32 row)\n");
    std::printf(
        "  (x f1p50: p50 over the frictionless ~1 pt p50, goal <= %.0f at ~16 pt, <= %.0f at ~64; x fl15: p99.9 over "
        "the fixed 15 us task's p99.9, goal <= %.0f; and no capped or unconverged tick)\n",
        kGoalRatio16, kGoalRatio64, kGoalFloorRatio);
    std::printf("  contact work (units; budget %.0f us = %.0f units) and its measured cost, ticks of >= 5000 units:\n",
                rt::ContactConfig{}.budget_us, rt::ContactConfig{}.budget_us * rt::kWorkPerUs);
    for (const CaseResult& c : cases)
      std::printf(
          "    %-13s %-7s %-8s mean %8.0f  max %8.0f  over budget %llu, slip limited %llu ticks; %s\n", law_name(c.law),
          c.name.c_str(), c.precision.c_str(), c.counts.work_mean, c.counts.work_max,
          static_cast<unsigned long long>(c.counts.over_budget), static_cast<unsigned long long>(c.counts.slip_limited),
          c.us_per_kwork_p50 > 0 ? ("us per 1000 units: p50 " + us(1e3 * c.us_per_kwork_p50) + ", p99 " +
                                    us(1e3 * c.us_per_kwork_p99) + " (reference " + us(1e6 / rt::kWorkPerUs) + ")")
                                       .c_str()
                                 : "no heavy ticks");
    std::printf(
        "  by active-set iterations (share of ticks, median us) for 0 | 1 | 2 | >= 3 flips after the first solve:\n");
    for (const CaseResult& c : cases)
      std::printf("    %-13s %-7s %-8s %5.1f%% %6.2f | %5.1f%% %6.2f | %5.1f%% %6.2f | %5.1f%% %6.2f\n",
                  law_name(c.law), c.name.c_str(), c.precision.c_str(), 100 * c.by_it_share[0], 1e-3 * c.by_it_p50[0],
                  100 * c.by_it_share[1], 1e-3 * c.by_it_p50[1], 100 * c.by_it_share[2], 1e-3 * c.by_it_p50[2],
                  100 * c.by_it_share[3], 1e-3 * c.by_it_p50[3]);
    for (const CaseResult& c : cases)
      if (c.counts.not_converged || c.counts.cap || c.counts.ill || c.counts.truncated || c.counts.failed || c.faults)
        std::printf(
            "  note: %s %s %s: not converged %llu, cap %llu, ill-conditioned %llu, truncated %llu, failed "
            "%llu ticks; faults 0x%x\n",
            law_name(c.law), c.name.c_str(), c.precision.c_str(),
            static_cast<unsigned long long>(c.counts.not_converged), static_cast<unsigned long long>(c.counts.cap),
            static_cast<unsigned long long>(c.counts.ill), static_cast<unsigned long long>(c.counts.truncated),
            static_cast<unsigned long long>(c.counts.failed), c.faults);
    std::printf(
        "  Controller::step on a SimRig (Phantom, hand pressing the r %.1f mm probe %.2f mm and sliding, "
        "frictionless; %s): %.1f probe points (%d..%d), retractor %.1f, peak force %.2f N, faults 0x%x\n",
        1e3 * s1.tools[0].radius_m, 1e3 * s1.depth_m, ctl_info.fifo ? "SCHED_FIFO 80" : "SCHED_OTHER",
        ctl.counts.probe_mean, ctl.counts.probe_min, ctl.counts.probe_max, ctl.counts.other_mean, ctl.peak_force_N,
        ctl.faults);
    for (int i = 0; i < rt::kNumStages; ++i) {
      const Summary& s = ctl.stage[static_cast<std::size_t>(i)];
      std::printf("    %-11s min %7s  p50 %7s  p99 %7s  p99.9 %7s  max %8s us%s\n", rt::stage_name(i),
                  us(s.min).c_str(), us(s.p50).c_str(), us(s.p99).c_str(), us(s.p999).c_str(), us(s.max).c_str(),
                  i == rt::kStageTotal
                      ? (s.p999 <= kGoalFloorRatio * floor15_p999 ? "  p99.9 goal MET" : "  p99.9 goal NOT MET")
                      : "");
    }
    std::fflush(stdout);

    // ---- Part 2
    std::vector<JitterResult> jit;
    if (jitter_s > 0) {
      std::unique_ptr<Load> ld;
      if (load && other_cpu >= 0) ld = std::make_unique<Load>(other_cpu);
      for (double rate : rates) {
        JitterResult r;
        run_ours(s1, rate, jitter_s, cpu, &r);
        if (cyclictest) run_cyclictest(rate, jitter_s, cpu, &r);
        jit.push_back(r);
      }
      std::printf("\nPart 2: wake-up jitter (wake - deadline), %.1f s per measurement, CPU %d, priority 80%s\n",
                  jitter_s, cpu, load ? (ld && ld->ok() ? ", under --load" : ", --load FAILED to start") : "");
      for (const JitterResult& r : jit) {
        std::printf(
            "  %.0f Hz: PeriodicLoop running the controller (%s), %llu ticks, %llu overruns, %llu skipped "
            "deadlines, %llu ticks in contact (up to %d points), faults 0x%x\n",
            r.rate_hz, r.rt_summary.c_str(), static_cast<unsigned long long>(r.ticks),
            static_cast<unsigned long long>(r.overruns), static_cast<unsigned long long>(r.skipped),
            static_cast<unsigned long long>(r.contact_ticks), r.peak_points, r.faults);
        for (const auto& w : r.warnings) std::printf("    warning: %s\n", w.c_str());
        auto row = [](const char* name, const Summary& s, const std::string& extra) {
          std::printf("    %-26s min %7s  p50 %7s  p99 %7s  p99.9 %7s  max %8s us  %s\n", name, us(s.min).c_str(),
                      us(s.p50).c_str(), us(s.p99).c_str(), us(s.p999).c_str(), us(s.max).c_str(), extra.c_str());
        };
        row("ours: wake-up jitter", r.ours, "");
        if (r.cyclictest_ran) {
          row("cyclictest", r.cyc,
              "(" + r.cyclictest_cmd + "; 1 us buckets, " + std::to_string(r.cyc_overflows) + " overflows > 400 us)");
          std::printf("    %-26s min %7.2f  p50 %7.2f  p99 %7.2f  p99.9 %7.2f  max %8.2f\n", "ratio ours / cyclictest",
                      r.ours.min / std::max(1.0, r.cyc.min), r.ours.p50 / std::max(1.0, r.cyc.p50),
                      r.ours.p99 / std::max(1.0, r.cyc.p99), r.ours.p999 / std::max(1.0, r.cyc.p999),
                      r.ours.max / std::max(1.0, r.cyc.max));
        } else {
          std::printf("    cyclictest: %s\n", cyclictest ? r.cyclictest_note.c_str() : "skipped (--no-cyclictest)");
        }
        row("ours: compute per tick", r.compute, "(paced controller tick, wake to end of tick)");
      }
    }
    const std::string load_end = loadavg();
    std::printf("\nmachine: %ld CPUs, %s, kernel %s; load average %s at start, %s at end\n", mach.nproc,
                mach.cpu.c_str(), mach.kernel.c_str(), load_start.c_str(), load_end.c_str());
    std::fflush(stdout);

    // ---- outputs
    if (!csv.empty()) {
      make_parent(csv);
      std::ofstream o(csv);
      o << "section,name,law,precision,probe_radius_mm,press_depth_mm,probe_points_mean,probe_points_min,"
           "probe_points_max,retractor_points_mean,samples,min_ns,p50_ns,p99_ns,p999_ns,max_ns,mean_ns,ratio_p50,"
           "ratio_p999,baseline,goal_met\n";
      auto srow = [&](const Summary& s) {
        o << s.n << "," << num(s.min) << "," << num(s.p50) << "," << num(s.p99) << "," << num(s.p999) << ","
          << num(s.max) << "," << num(s.mean) << ",";
      };
      o << "clock_overhead,clock pair,,,,,,,,,";
      srow(overhead);
      o << ",,,\n";
      for (const Floor& f : floors) {
        o << "machine_floor,fixed " << num(1e-3 * f.target_ns) << " us,,,,,,,,,";
        srow(f.s);
        o << ",,,\n";
      }
      for (const CaseResult& c : cases) {
        o << "compute," << c.name << "," << law_name(c.law) << "," << c.precision << "," << num(1e3 * c.radius_m) << ","
          << num(1e3 * c.depth_m) << "," << num(c.counts.probe_mean) << "," << c.counts.probe_min << ","
          << c.counts.probe_max << "," << num(c.counts.other_mean) << ",";
        srow(c.t);
        o << num(c.ratio_p50) << "," << num(c.ratio_p999) << "," << c.baseline << ","
          << (goal_met(c) ? "true" : "false") << "\n";
      }
      for (int i = 0; i < rt::kNumStages; ++i) {
        o << "controller_stage," << rt::stage_name(i) << ",frictionless,float32," << num(1e3 * s1.tools[0].radius_m)
          << "," << num(1e3 * s1.depth_m) << "," << num(ctl.counts.probe_mean) << "," << ctl.counts.probe_min << ","
          << ctl.counts.probe_max << "," << num(ctl.counts.other_mean) << ",";
        srow(ctl.stage[static_cast<std::size_t>(i)]);
        o << ",,,"
          << (i == rt::kStageTotal
                  ? (ctl.stage[static_cast<std::size_t>(i)].p999 <= kGoalFloorRatio * floor15_p999 ? "true" : "false")
                  : "")
          << "\n";
      }
      for (const JitterResult& r : jit) {
        const std::string hz = num(r.rate_hz) + " Hz";
        o << "jitter_ours," << hz << ",,,,,,,,,";
        srow(r.ours);
        o << ",,,\n";
        if (r.cyclictest_ran) {
          o << "jitter_cyclictest," << hz << ",,,,,,,,,";
          srow(r.cyc);
          o << ",,,\n";
          o << "jitter_ratio," << hz << ",,,,,,,,,,,,,,,," << num(r.ours.p50 / std::max(1.0, r.cyc.p50)) << ","
            << num(r.ours.p999 / std::max(1.0, r.cyc.p999)) << ",cyclictest,\n";
        }
        o << "loop_compute," << hz << ",,,,,,,,,";
        srow(r.compute);
        o << ",,,\n";
      }
      if (!o) throw std::runtime_error("cannot write " + csv);
      std::printf("wrote %s\n", csv.c_str());
    }
    if (!json.empty()) {
      make_parent(json);
      std::ofstream o(json);
      const std::time_t now = std::time(nullptr);
      char when[32];
      std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
      o << "{\n  \"benchmark\": \"tick\",\n  \"when_utc\": \"" << when << "\",\n";
      o << "  \"machine\": {\"nproc\": " << mach.nproc << ", \"cpu\": " << json_str(mach.cpu)
        << ", \"kernel\": " << json_str(mach.kernel) << ", \"host\": " << json_str(mach.host)
        << ", \"loadavg_start\": " << json_str(load_start) << ", \"loadavg_end\": " << json_str(load_end)
        << ", \"load_option\": " << (load ? "true" : "false") << "},\n";
      o << "  \"scene\": {\"name\": " << json_str(scn.name) << ", \"nodes\": " << model.mesh.num_nodes()
        << ", \"candidates\": " << model.candidates.size() << ", \"blocks\": " << built.data.block_node.size()
        << "},\n";
      o << "  \"goal\": {\"p50_over_frictionless_1pt_16pt\": " << kGoalRatio16
        << ", \"p50_over_frictionless_1pt_64pt\": " << kGoalRatio64
        << ", \"p999_over_fixed_15us_p999\": " << kGoalFloorRatio
        << ", \"cap_ticks\": 0, \"not_converged_ticks\": 0},\n";
      o << "  \"part1_thread\": {\"fifo\": " << (rt_info.fifo ? "true" : "false") << ", \"cpu\": " << cpu
        << ", \"memory_locked\": " << (lock.ok ? "true" : "false") << "},\n";
      o << "  \"clock_overhead\": " << json_summary(overhead) << ",\n  \"machine_floor\": [";
      for (std::size_t i = 0; i < floors.size(); ++i)
        o << (i ? ", " : "") << "{\"target_us\": " << num(1e-3 * floors[i].target_ns)
          << ", \"t\": " << json_summary(floors[i].s) << "}";
      o << "],\n  \"compute\": [";
      for (std::size_t i = 0; i < cases.size(); ++i) {
        const CaseResult& c = cases[i];
        o << (i ? ",\n    " : "\n    ") << "{\"case\": " << json_str(c.name) << ", \"target_points\": " << c.target
          << ", \"law\": \"" << law_name(c.law) << "\", \"precision\": \"" << c.precision
          << "\", \"probe_radius_mm\": " << num(1e3 * c.radius_m) << ", \"press_depth_mm\": " << num(1e3 * c.depth_m)
          << ", \"probe_points\": {\"mean\": " << num(c.counts.probe_mean) << ", \"min\": " << c.counts.probe_min
          << ", \"max\": " << c.counts.probe_max << "}, \"retractor_points_mean\": " << num(c.counts.other_mean)
          << ", \"time\": " << json_summary(c.t) << ", \"ratio_p50\": " << num(c.ratio_p50)
          << ", \"ratio_p999\": " << num(c.ratio_p999) << ", \"baseline\": " << json_str(c.baseline)
          << ", \"ratio_p50_frictionless_1pt\": " << num(c.ratio_p50_f1)
          << ", \"ratio_p999_fixed_15us\": " << num(c.ratio_p999_floor) << ", \"cap_ticks\": " << c.counts.cap
          << ", \"not_converged_ticks\": " << c.counts.not_converged << ", \"ill_conditioned_ticks\": " << c.counts.ill
          << ", \"truncated_ticks\": " << c.counts.truncated << ", \"over_budget_ticks\": " << c.counts.over_budget
          << ", \"slip_limited_ticks\": " << c.counts.slip_limited << ", \"work_mean\": " << num(c.counts.work_mean)
          << ", \"work_max\": " << num(c.counts.work_max) << ", \"us_per_1000_work_p50\": " << num(c.us_per_kwork_p50)
          << ", \"us_per_1000_work_p99\": " << num(c.us_per_kwork_p99)
          << ", \"goal_met\": " << (goal_met(c) ? "true" : "false") << "}";
      }
      o << "\n  ],\n  \"controller\": {\"probe_points_mean\": " << num(ctl.counts.probe_mean) << ", \"stages\": {";
      for (int i = 0; i < rt::kNumStages; ++i)
        o << (i ? ", " : "") << "\"" << rt::stage_name(i)
          << "\": " << json_summary(ctl.stage[static_cast<std::size_t>(i)]);
      o << "}, \"goal_met\": " << (ctl.stage[rt::kStageTotal].p999 <= kGoalFloorRatio * floor15_p999 ? "true" : "false")
        << "},\n  \"jitter\": [";
      for (std::size_t i = 0; i < jit.size(); ++i) {
        const JitterResult& r = jit[i];
        o << (i ? ",\n    " : "\n    ") << "{\"rate_hz\": " << num(r.rate_hz) << ", \"rt\": " << json_str(r.rt_summary)
          << ", \"ticks\": " << r.ticks << ", \"overruns\": " << r.overruns << ", \"skipped\": " << r.skipped
          << ", \"ours\": " << json_summary(r.ours) << ", \"compute\": " << json_summary(r.compute)
          << ", \"cyclictest\": " << (r.cyclictest_ran ? json_summary(r.cyc) : "null")
          << ", \"cyclictest_cmd\": " << json_str(r.cyclictest_cmd) << ", \"cyclictest_overflows\": " << r.cyc_overflows
          << "}";
      }
      o << "\n  ]\n}\n";
      if (!o) throw std::runtime_error("cannot write " + json);
      std::printf("wrote %s\n", json.c_str());
    }
    fs::remove_all(dir);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-bench-tick: %s\n", e.what());
    std::error_code ec;
    fs::remove_all(dir, ec);
    return 1;
  }
}
