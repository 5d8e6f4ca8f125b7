// tensorhap-bench-tradeoff: the speed vs accuracy sweep on one scene (issue 6, "Speed vs accuracy"). The driver
// scripts/bench/tradeoff.py runs it on the bundled livers, on gmsh blocks and cantilevers at several resolutions,
// merges the rows, adds the cross-mesh errors and the analytic references, fits the scaling and plots.
//
// On one scene it builds the bank in-process (tensorhap::builder) once per bank threshold, writes it as float32 and
// float64 and maps it (bank size = the file's bytes), then, for each point of a one-at-a-time sweep around a default
// point (threshold x precision grid; contact law; contact-set cap; tool radius), drives a sphere probe along a
// fixed trajectory (a 100-tick press from 1 mm above the surface to --depth below it, then a 4 mm circle at 5 cm/s
// at that depth) and measures:
//   - per-tick time: ContactSolver::step + force sum + Safety::filter_force + J^T F + Safety::filter_torque, timed
//     with clock_gettime around them on a SCHED_FIFO thread pinned to CPU 1 when permitted, back to back after a
//     warm-up, as tensorhap-bench-tick does (p50, p99, p99.9, max);
//   - error against the most accurate configuration of the same physics (threshold 0, float64, cap 64, same law and
//     tool radius) on the same trajectory: the rendered force (max and RMS over ticks of |F - F*|, relative to the
//     reference's peak |F*|) and the displacement of every stored node at every 25th tick (max and RMS over the
//     nodes the reference moves by >= 1 % of the push, in units of the push = --depth).
// Optional analytic checks on every bank: --punch-radius a: a rigid flat circular punch pressed by --punch-depth d
// on the stored top-surface nodes within a of the top centre (frictionless: only u_z imposed; bonded: u = (0,0,-d)),
// the summed force from the bank's dense C_SS solve; --tip-tag NAME: the cantilever tip deflection (mean -u_z of the
// tip-face nodes under a consistent uniform shear load --tip-load-N along -z, u = C f through the bank).
// Writes one CSV row per point (--csv), the force trace of every point (--trace-dir) and a JSON of the run (--json),
// each to a temporary file renamed into place. Timings are printed, never asserted; the exit status is non-zero
// only on errors.
#include <sched.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <chrono>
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
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "bench_contact.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/rt/contact.h"
#include "tensorhap/rt/device.h"
#include "tensorhap/rt/rt_env.h"
#include "tensorhap/rt/safety.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"

namespace fs = std::filesystem;
using namespace tensorhap;
using namespace tensorhap::bench;

namespace {

constexpr std::size_t kRampTicks = 100;
constexpr double kRampStart_m = 0.001;  // the press starts this far above the surface
constexpr std::size_t kDispEvery = 25;  // displacement samples every this many ticks of the error run
constexpr int kRefCap = rt::kMaxPoints;
constexpr double kMovingFraction = 0.01;  // displacement RMS over nodes the reference moves by >= this x push

double since_s(std::int64_t t0) { return 1e-9 * static_cast<double>(now_ns() - t0); }

// Writes `text` to `path` through a temporary file in the same directory and a rename.
void write_atomic(const fs::path& path, const std::string& text) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  const fs::path tmp = path.parent_path() / ("." + path.filename().string() + ".tmp." + std::to_string(getpid()));
  {
    std::ofstream o(tmp, std::ios::binary);
    o << text;
    o.flush();
    if (!o) throw std::runtime_error("cannot write " + tmp.string());
  }
  fs::rename(tmp, path);
}

// The flattest upward-facing touchable spot (the path's centre), as tensorhap-bench-tick chooses it.
Path choose_path(const rt::ContactModel& m, const Surface& s) {
  V3 c = V3::Zero();
  if (!flattest_spot(
          m, s, [](const V3&) { return true; }, &c))
    throw std::runtime_error("no flat upward-facing touchable spot for the probe's path");
  return make_path(s, c.x(), c.y());
}

// The probe's tip (sphere centre) at tick k of the trajectory.
V3 probe_at(const Path& p, double radius_m, double depth_m, std::size_t k) {
  if (k < kRampTicks) {
    const V3& s = p.surf[0];
    const double f = static_cast<double>(k + 1) / static_cast<double>(kRampTicks);
    return V3(s.x(), s.y(), s.z() + radius_m + kRampStart_m - f * (kRampStart_m + depth_m));
  }
  const V3& s = p.surf[(k - kRampTicks) % p.surf.size()];
  return V3(s.x(), s.y(), s.z() + radius_m - depth_m);
}

// ---- banks ----------------------------------------------------------------------------------------------------------
const char* prec_name(bank::Precision p) { return p == bank::Precision::kFloat32 ? "float32" : "float64"; }

bank::Precision parse_prec(const std::string& s) {
  if (s == "float32") return bank::Precision::kFloat32;
  if (s == "float64") return bank::Precision::kFloat64;
  throw std::invalid_argument("precision must be float32 or float64, got '" + s + "'");
}

rt::ContactLaw parse_law(const std::string& s) {
  if (s == "sticky") return rt::ContactLaw::kSticky;
  if (s == "frictionless") return rt::ContactLaw::kFrictionless;
  if (s == "coulomb") return rt::ContactLaw::kCoulomb;
  throw std::invalid_argument("law must be sticky, frictionless or coulomb, got '" + s + "'");
}

struct Built {
  double build_s = 0;  // build_bank wall time
  std::uint64_t blocks = 0, blocks_unpruned = 0, factor_nnz = 0;
  bank::BankData data;
};

struct Mapped {
  std::uint64_t bytes = 0;  // file size
  std::unique_ptr<bank::Bank> bank;
  std::unique_ptr<rt::ContactModel> model;
};

// ---- one point
// -------------------------------------------------------------------------------------------------------
struct Point {
  std::string axis;  // threshold_precision, law, cap, radius, reference
  double threshold = 0;
  bank::Precision precision = bank::Precision::kFloat64;
  rt::ContactLaw law = rt::ContactLaw::kFrictionless;
  int cap = 32;
  double radius_m = 0.004;
  auto key() const {
    return std::make_tuple(threshold, static_cast<int>(precision), static_cast<int>(law), cap, radius_m);
  }
};

// The point's contact law and cap, and its sphere probe.
rt::ContactConfig contact_config(const Point& pt) {
  rt::ContactConfig cfg;
  cfg.law = pt.law;
  cfg.max_points = pt.cap;
  return cfg;
}

rt::ToolSpec probe_tool(const Point& pt) {
  rt::ToolSpec tool;
  tool.radius_m = pt.radius_m;
  return tool;
}

// The error run's record: force per tick, displacements of every stored node at every kDispEvery-th tick.
struct Trace {
  std::vector<V3> force;
  std::vector<int> points;
  std::vector<std::vector<V3>> disp;
  std::uint64_t cap_ticks = 0, not_converged_ticks = 0, ill_ticks = 0, failed_ticks = 0;
};

Trace error_run(const rt::ContactModel& m, const Path& path, const Point& pt, double depth_m, std::size_t loops) {
  const rt::ToolSpec tool = probe_tool(pt);
  const rt::ContactSolver solver(m, contact_config(pt), std::span<const rt::ToolSpec>(&tool, 1));
  auto st = std::make_unique<rt::ContactState>(m);
  Trace tr;
  const std::size_t n = kRampTicks + loops * path.surf.size();
  for (std::size_t k = 0; k < n; ++k) {
    rt::ToolPose pose;
    pose.tip_m = probe_at(path, pt.radius_m, depth_m, k);
    pose.active = true;
    solver.step(std::span<const rt::ToolPose>(&pose, 1), st.get());
    tr.force.push_back(st->tools[0].force_N);
    tr.points.push_back(st->num_points);
    tr.cap_ticks += (st->status & rt::kCapReached) != 0;
    tr.not_converged_ticks += (st->status & rt::kNotConverged) != 0;
    tr.ill_ticks += (st->status & rt::kIllConditioned) != 0;
    tr.failed_ticks += (st->status & rt::kSolveFailed) != 0;
    if (k >= kRampTicks && (k - kRampTicks) % kDispEvery == 0) {
      std::vector<V3> u(m.num_stored());
      for (std::uint32_t j = 0; j < m.num_stored(); ++j) u[j] = solver.displacement(*st, j);
      tr.disp.push_back(std::move(u));
    }
  }
  return tr;
}

struct Errors {
  double force_max = NAN, force_rms = NAN, disp_max = NAN, disp_rms = NAN;
  double peak_force_N = 0;
};

Errors compare(const Trace& got, const Trace& ref, double push_m) {
  Errors e;
  double peak = 0, sum2 = 0, emax = 0;
  for (std::size_t k = 0; k < ref.force.size(); ++k) {
    peak = std::max(peak, ref.force[k].norm());
    const double d = (got.force[k] - ref.force[k]).norm();
    emax = std::max(emax, d);
    sum2 += d * d;
  }
  e.peak_force_N = peak;
  if (peak > 0) {
    e.force_max = emax / peak;
    e.force_rms = std::sqrt(sum2 / static_cast<double>(ref.force.size())) / peak;
  }
  double dmax = 0, dsum2 = 0;
  std::size_t moving = 0;
  for (std::size_t s = 0; s < ref.disp.size(); ++s)
    for (std::size_t j = 0; j < ref.disp[s].size(); ++j) {
      const double d = (got.disp[s][j] - ref.disp[s][j]).norm();
      dmax = std::max(dmax, d);
      if (ref.disp[s][j].norm() >= kMovingFraction * push_m) dsum2 += d * d, ++moving;
    }
  e.disp_max = dmax / push_m;
  if (moving) e.disp_rms = std::sqrt(dsum2 / static_cast<double>(moving)) / push_m;
  return e;
}

struct Timed {
  Summary t;
  double points_mean = 0, near_mean = 0, iterations_mean = 0;
  int points_max = 0;
  bool fifo = false, pinned = false;
};

// The timed run: as tensorhap-bench-tick's Part 1 (one tool here), on the same trajectory, repeated.
Timed timed_run(const rt::ContactModel& m, const Path& path, const Point& pt, double depth_m, std::size_t warmup,
                std::size_t ticks, const Rig& rig, int cpu) {
  const rt::ToolSpec tool = probe_tool(pt);
  const rt::ContactSolver solver(m, contact_config(pt), std::span<const rt::ToolSpec>(&tool, 1));
  auto st = std::make_unique<rt::ContactState>(m);
  rt::SafetyConfig scfg;
  scfg.workspace_min_m = V3::Constant(-1.0);
  scfg.workspace_max_m = V3::Constant(1.0);
  rt::Safety safety(scfg);
  const V3 home(path.cx, path.cy, path.hc + 0.015);
  const std::size_t n = kRampTicks + path.surf.size();
  std::vector<rt::ToolPose> poses(n);
  std::vector<V3> x_dev(n), v_dev(n);
  for (std::size_t k = 0; k < n; ++k) {
    poses[k].tip_m = probe_at(path, pt.radius_m, depth_m, k);
    poses[k].active = true;
    x_dev[k] = rig.R.transpose() * (poses[k].tip_m - home);
  }
  for (std::size_t k = 0; k + 1 < n; ++k) v_dev[k] = (x_dev[k + 1] - x_dev[k]) / kTick_s;
  // After the ramp the loop repeats: tick k >= n maps to kRampTicks + (k - kRampTicks) % loop.
  auto index = [&](std::size_t k) { return k < n ? k : kRampTicks + (k - kRampTicks) % path.surf.size(); };
  std::vector<std::int64_t> samples;
  samples.reserve(ticks);
  double points = 0, near = 0, iters = 0, sink = 0;
  int pmax = 0;
  const RtThreadInfo info = run_rt(cpu, 80, [&] {
    safety.filter_force(0, kTick_s, V3::Zero(), x_dev[0], V3::Zero(), false);
    Breather breather;
    for (std::size_t k = 0; k < warmup + ticks; ++k) {
      breather.maybe_rest();
      const std::size_t i = index(k);
      const std::uint64_t tick = k + 1;
      const std::int64_t t0 = now_ns();
      solver.step(std::span<const rt::ToolPose>(&poses[i], 1), st.get());
      const V3 f_model = rig.R.transpose() * st->tools[0].force_N;
      const V3 f_out = safety.filter_force(tick, kTick_s, f_model, x_dev[i], v_dev[i], true);
      const V3 tau = safety.filter_torque(tick, kTick_s, rig.device->motor_torque(rig.J.transpose() * f_out), true);
      const std::int64_t t1 = now_ns();
      sink += tau.x();
      if (k >= warmup) {
        samples.push_back(t1 - t0);
        points += st->num_points;
        near += st->num_near;
        iters += st->iterations;
        pmax = std::max(pmax, st->num_points);
      }
    }
  });
  Timed r;
  const double dn = static_cast<double>(std::max<std::size_t>(1, ticks));
  r.t = summarize(std::move(samples));
  r.points_mean = points / dn;
  r.near_mean = near / dn;
  r.iterations_mean = iters / dn;
  r.points_max = pmax;
  r.fifo = info.fifo;
  r.pinned = info.pinned;
  if (!std::isfinite(sink)) throw std::runtime_error("non-finite motor torque in the timed run");
  return r;
}

// ---- analytic checks through the bank ----------------------------------------------------------------------------
struct Punch {
  int nodes = 0;
  double frictionless_N = NAN, bonded_N = NAN, top_z = NAN;
};

// A rigid flat punch of radius a pressed by d at the top centre (x, y) = (0, 0): the stored candidate nodes on the
// top plane within a, u_z = -d (frictionless: tangential forces zero) or u = (0, 0, -d) (bonded).
Punch punch(const rt::ContactModel& m, double a, double d) {
  Punch p;
  double top = -std::numeric_limits<double>::infinity();
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) top = std::max(top, m.rest(k).z());
  p.top_z = top;
  std::vector<std::uint32_t> ks;
  const double tol = 1e-9 * m.length_scale_m();
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
    const V3& x = m.rest(k);
    if (m.candidate(k) >= 0 && std::fabs(x.z() - top) <= tol && std::hypot(x.x(), x.y()) <= a * (1 + 1e-9))
      ks.push_back(k);
  }
  p.nodes = static_cast<int>(ks.size());
  if (ks.empty()) return p;
  const auto n = static_cast<Eigen::Index>(ks.size());
  Eigen::MatrixXd full(3 * n, 3 * n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) {
      Eigen::Matrix3d c;
      m.block(ks[static_cast<std::size_t>(i)], static_cast<std::uint32_t>(m.candidate(ks[static_cast<std::size_t>(j)])),
              &c);  // zero when pruned
      full.block<3, 3>(3 * i, 3 * j) = c;
    }
  full = 0.5 * (full + full.transpose());
  Eigen::MatrixXd czz(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) czz(i, j) = full(3 * i + 2, 3 * j + 2);
  const Eigen::VectorXd fz = czz.ldlt().solve(Eigen::VectorXd::Constant(n, -d));
  p.frictionless_N = -fz.sum();
  Eigen::VectorXd u = Eigen::VectorXd::Zero(3 * n);
  for (Eigen::Index i = 0; i < n; ++i) u[3 * i + 2] = -d;
  const Eigen::VectorXd f = full.ldlt().solve(u);
  double fz_sum = 0;
  for (Eigen::Index i = 0; i < n; ++i) fz_sum += f[3 * i + 2];
  p.bonded_N = -fz_sum;
  return p;
}

// Mean -u_z over the tip-face nodes under a uniform shear traction P/A along -z (consistent P1 nodal forces).
double tip_deflection(const scene::Model& model, const builder::BankRef& bank, const std::string& tag_name,
                      double load_N, int* tip_nodes) {
  std::int32_t tag = std::numeric_limits<std::int32_t>::min();
  for (const auto& [id, name] : model.mesh.tag_names)
    if (name == tag_name) tag = id;
  if (tag == std::numeric_limits<std::int32_t>::min())
    throw std::runtime_error(model.mesh.source + ": no tag named \"" + tag_name + "\"");
  std::map<std::uint32_t, V3> force;
  std::vector<std::pair<const mesh::TaggedTriangle*, double>> tris;
  double area = 0;
  for (const auto& t : model.mesh.triangles) {
    if (t.tag != tag) continue;
    const auto& x = model.mesh.nodes;
    const double a = 0.5 * (x[t.v[1]] - x[t.v[0]]).cross(x[t.v[2]] - x[t.v[0]]).norm();
    tris.emplace_back(&t, a);
    area += a;
  }
  if (tris.empty()) throw std::runtime_error(model.mesh.source + ": tag \"" + tag_name + "\" has no triangles");
  for (const auto& [t, a] : tris)
    for (auto v : t->v) force.try_emplace(v, V3::Zero()).first->second.z() -= a * load_N / area / 3.0;
  std::vector<std::pair<std::uint32_t, V3>> cand;  // candidate index, force
  for (const auto& [node, f] : force) {
    const std::int64_t c = bank.candidate_of_mesh_node(node);
    if (c < 0) throw std::runtime_error("tip node " + std::to_string(node) + " is not a contact candidate");
    cand.emplace_back(static_cast<std::uint32_t>(c), f);
  }
  double sum = 0;
  for (const auto& [kc, fk] : cand) {
    const std::uint32_t k = bank.candidates[kc].stored_index;
    V3 u = V3::Zero();
    for (const auto& [jc, fj] : cand) u += bank.c_kn(jc, k) * fj;
    sum += -u.z();
  }
  *tip_nodes = static_cast<int>(cand.size());
  return sum / static_cast<double>(cand.size());
}

// ---- arguments ------------------------------------------------------------------------------------------------------
std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string x; std::getline(ss, x, ',');)
    if (!x.empty()) out.push_back(x);
  return out;
}

std::vector<double> split_d(const std::string& s) {
  std::vector<double> out;
  for (const auto& x : split(s)) out.push_back(std::stod(x));
  return out;
}

[[noreturn]] void usage(const char* argv0, int rc) {
  std::fprintf(
      rc ? stderr : stdout,
      "usage: %s --scene SCENE.toml [--label NAME] [--thresholds 0,1e-3,1e-2,1e-1] [--precisions float32,float64]\n"
      "          [--laws sticky,frictionless,coulomb] [--caps 8,16,32,64] [--radii-mm 2,4,8]\n"
      "          [--default-threshold 1e-2] [--default-precision float32] [--default-law frictionless]\n"
      "          [--default-cap 32] [--default-radius-mm 4] [--depth-mm 1] [--path-center X,Y] [--loops 1]\n"
      "          [--ticks 5000] [--warmup 500] [--no-ticks] [--no-probe] [--punch-radius-mm A --punch-depth-mm D]\n"
      "          [--tip-tag NAME --tip-load-N P] [--threads 2] [--csv out.csv] [--json out.json] [--trace-dir DIR]\n"
      "One-at-a-time speed/accuracy sweep on one scene around the default point, plus threshold x precision;\n"
      "errors against threshold 0, float64, cap 64 with the same law and tool radius. Empty lists skip an axis.\n",
      argv0);
  std::exit(rc);
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_arg, label, csv, json, trace_dir;
  std::vector<double> thresholds = {0, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1};
  std::vector<std::string> precisions = {"float32", "float64"};
  std::vector<std::string> laws = {"sticky", "frictionless", "coulomb"};
  std::vector<double> caps = {4, 8, 16, 32, 64};
  std::vector<double> radii_mm = {2, 3, 4, 6, 8};
  double def_threshold = 1e-2, def_radius_mm = 4, depth_mm = 1;
  std::string def_precision = "float32", def_law = "frictionless";
  int def_cap = 32, threads = 2;
  std::size_t ticks = 5000, warmup = 500, loops = 1;
  bool no_ticks = false, no_probe = false, have_center = false;
  double cx = 0, cy = 0, punch_a_mm = 0, punch_d_mm = 0.1, tip_load = 1.0;
  std::string tip_tag;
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
      if (a == "--scene")
        scene_arg = value();
      else if (a == "--label")
        label = value();
      else if (a == "--thresholds")
        thresholds = split_d(value());
      else if (a == "--precisions")
        precisions = split(value());
      else if (a == "--laws")
        laws = split(value());
      else if (a == "--caps")
        caps = split_d(value());
      else if (a == "--radii-mm")
        radii_mm = split_d(value());
      else if (a == "--default-threshold")
        def_threshold = std::stod(value());
      else if (a == "--default-precision")
        def_precision = value();
      else if (a == "--default-law")
        def_law = value();
      else if (a == "--default-cap")
        def_cap = std::stoi(value());
      else if (a == "--default-radius-mm")
        def_radius_mm = std::stod(value());
      else if (a == "--depth-mm")
        depth_mm = std::stod(value());
      else if (a == "--path-center") {
        const auto v = split_d(value());
        if (v.size() != 2) usage(argv[0], 2);
        cx = v[0], cy = v[1], have_center = true;
      } else if (a == "--loops")
        loops = std::stoul(value());
      else if (a == "--ticks")
        ticks = std::stoul(value());
      else if (a == "--warmup")
        warmup = std::stoul(value());
      else if (a == "--no-ticks")
        no_ticks = true;
      else if (a == "--no-probe")
        no_probe = true, no_ticks = true;
      else if (a == "--punch-radius-mm")
        punch_a_mm = std::stod(value());
      else if (a == "--punch-depth-mm")
        punch_d_mm = std::stod(value());
      else if (a == "--tip-tag")
        tip_tag = value();
      else if (a == "--tip-load-N")
        tip_load = std::stod(value());
      else if (a == "--threads")
        threads = std::stoi(value());
      else if (a == "--csv")
        csv = value();
      else if (a == "--json")
        json = value();
      else if (a == "--trace-dir")
        trace_dir = value();
      else if (a == "-h" || a == "--help")
        usage(argv[0], 0);
      else {
        std::fprintf(stderr, "%s: unknown argument '%s'\n", argv[0], a.c_str());
        usage(argv[0], 2);
      }
    } catch (const std::logic_error&) {
      std::fprintf(stderr, "%s: %s: not a number\n", argv[0], a.c_str());
      usage(argv[0], 2);
    }
  }
  if (scene_arg.empty()) usage(argv[0], 2);
  if (ticks < 1 || loops < 1 || !(depth_mm > 0) || threads < 1) usage(argv[0], 2);
  fs::path scene_path = scene_arg;
#ifdef TENSORHAP_SOURCE_DIR
  if (scene_path.is_relative() && !fs::exists(scene_path) && fs::exists(fs::path(TENSORHAP_SOURCE_DIR) / scene_path))
    scene_path = fs::path(TENSORHAP_SOURCE_DIR) / scene_path;
#endif
  const fs::path dir = fs::temp_directory_path() / ("tensorhap-bench-tradeoff-" + std::to_string(getpid()));
  try {
    const Machine mach = machine();
    const int cpu = mach.nproc >= 2 ? 1 : -1;
    const std::string load_start = loadavg();
    const double depth_m = 1e-3 * depth_mm;

    // The points: threshold x precision around the default law/cap/radius, then one axis at a time.
    const Point def{"default",          def_threshold, parse_prec(def_precision),
                    parse_law(def_law), def_cap,       1e-3 * def_radius_mm};
    std::vector<Point> points;
    std::set<decltype(def.key())> seen;
    auto add = [&](Point p) {
      if (seen.insert(p.key()).second) points.push_back(p);
    };
    add(def);
    for (double t : thresholds)
      for (const auto& p : precisions) {
        Point q = def;
        q.axis = "threshold_precision", q.threshold = t, q.precision = parse_prec(p);
        add(q);
      }
    for (const auto& l : laws) {
      Point q = def;
      q.axis = "law", q.law = parse_law(l);
      add(q);
    }
    for (double c : caps) {
      Point q = def;
      q.axis = "cap", q.cap = static_cast<int>(c);
      add(q);
    }
    for (double r : radii_mm) {
      Point q = def;
      q.axis = "radius", q.radius_m = 1e-3 * r;
      add(q);
    }
    // The reference of each (law, radius) in use, and of the default.
    std::vector<Point> refs;
    for (const Point& p : points) {
      Point r = p;
      r.axis = "reference", r.threshold = 0, r.precision = bank::Precision::kFloat64, r.cap = kRefCap;
      if (std::none_of(refs.begin(), refs.end(), [&](const Point& x) { return x.key() == r.key(); })) refs.push_back(r);
    }
    for (const Point& r : refs) add(r);

    std::printf("tensorhap speed/accuracy sweep: %s\n", scene_path.string().c_str());
    std::printf("  machine  %ld CPUs, %s; %s; host %s; load average %s\n", mach.nproc, mach.cpu.c_str(),
                mach.kernel.c_str(), mach.host.c_str(), load_start.c_str());
    std::int64_t t0 = now_ns();
    const scene::Scene sc = scene::load_scene(scene_path);
    scene::Model model = scene::build_model(sc);
    model.scene.check_samples = 0;  // the builder's own sampled error report is not what this sweep measures
    const double model_s = since_s(t0);
    if (label.empty()) label = sc.name;
    std::printf("  model    %s: %zu nodes, %zu tets, %d free DOFs, %zu candidates, %zu stored; %.2f s\n",
                sc.name.c_str(), model.mesh.num_nodes(), model.mesh.num_tets(), model.num_dofs, model.candidates.size(),
                model.stored.size(), model_s);
    std::fflush(stdout);

    // Banks: one build per threshold, written and mapped per precision.
    std::map<double, Built> built;
    std::map<std::pair<double, int>, Mapped> mapped;
    fs::create_directories(dir);
    builder::BuildOptions bopt;
    bopt.threads = threads;
    auto get = [&](double thr, bank::Precision prec) -> Mapped& {
      auto it = built.find(thr);
      if (it == built.end()) {
        model.scene.threshold = thr;
        const std::int64_t tb = now_ns();
        builder::BuildResult res = builder::build_bank(model, bopt);
        Built b;
        b.build_s = since_s(tb);
        b.blocks = res.data.block_node.size();
        b.blocks_unpruned = res.data.num_blocks_unpruned;
        b.factor_nnz = res.factor_nnz;
        b.data = std::move(res.data);
        std::printf("  build    threshold %-7g %.3f s, %llu of %llu blocks\n", thr, b.build_s,
                    static_cast<unsigned long long>(b.blocks), static_cast<unsigned long long>(b.blocks_unpruned));
        std::fflush(stdout);
        it = built.emplace(thr, std::move(b)).first;
      }
      const auto key = std::make_pair(thr, static_cast<int>(prec));
      auto mt = mapped.find(key);
      if (mt == mapped.end()) {
        it->second.data.precision = prec;
        char name[64];
        std::snprintf(name, sizeof name, "t%.6g_%s.bank", thr, prec_name(prec));
        const fs::path f = dir / name;
        bank::write_bank(f, it->second.data);
        Mapped m;
        m.bytes = fs::file_size(f);
        m.bank = std::make_unique<bank::Bank>(bank::Bank::open(f));
        m.model = std::make_unique<rt::ContactModel>(*m.bank);
        mt = mapped.emplace(key, std::move(m)).first;
      }
      return mt->second;
    };

    // The trajectory, on the reference bank's surface (the same rest geometry in every bank of this scene).
    Mapped& ref_bank = get(0.0, bank::Precision::kFloat64);
    const Surface surf(*ref_bank.model);
    Path path;
    if (!no_probe) {
      path = have_center ? make_path(surf, cx, cy) : choose_path(*ref_bank.model, surf);
      std::printf("  path     circle r %.0f mm around (%.4f, %.4f) m, surface z %.4f m; press %.2f mm; %zu ticks\n",
                  1e3 * kPathRadius_m, path.cx, path.cy, path.hc, depth_mm, kRampTicks + loops * path.surf.size());
    }

    std::map<decltype(def.key()), Trace> traces;
    auto trace_of = [&](const Point& p) -> const Trace& {
      auto it = traces.find(p.key());
      if (it == traces.end()) {
        Mapped& m = get(p.threshold, p.precision);
        it = traces.emplace(p.key(), error_run(*m.model, path, p, depth_m, loops)).first;
      }
      return it->second;
    };

    const rt::RtStatus lock = rt::lock_memory();
    const Rig rig = make_rig();
    struct Row {
      Point p;
      Mapped* m = nullptr;
      Built* b = nullptr;
      Errors e;
      Timed t;
      double points_mean = 0;
      int points_max = 0;
      std::uint64_t cap_ticks = 0, not_converged = 0, ill = 0, failed = 0;
      Punch punch;
      double tip = NAN;
      int tip_nodes = 0;
    };
    std::vector<Row> rows;
    std::printf("  %-19s %-9s %-8s %-12s %4s %6s | %10s %8s | %8s %8s %8s %8s | %7s %7s %8s\n", "axis", "threshold",
                "prec", "law", "cap", "r mm", "bank bytes", "build s", "F max", "F rms", "u max", "u rms", "pts",
                "p50 us", "p99.9 us");
    for (const Point& p : points) {
      Row r;
      r.p = p;
      r.m = &get(p.threshold, p.precision);
      r.b = &built.at(p.threshold);
      Point rp = p;
      rp.threshold = 0, rp.precision = bank::Precision::kFloat64, rp.cap = kRefCap;
      if (!no_probe) {
        const Trace& ref = trace_of(rp);
        const Trace& got = trace_of(p);
        r.e = compare(got, ref, depth_m);
        double sp = 0;
        for (int n : got.points) sp += n, r.points_max = std::max(r.points_max, n);
        r.points_mean = sp / static_cast<double>(std::max<std::size_t>(1, got.points.size()));
        r.cap_ticks = got.cap_ticks, r.not_converged = got.not_converged_ticks, r.ill = got.ill_ticks,
        r.failed = got.failed_ticks;
      }
      if (!no_ticks) r.t = timed_run(*r.m->model, path, p, depth_m, warmup, ticks, rig, cpu);
      if (punch_a_mm > 0) r.punch = punch(*r.m->model, 1e-3 * punch_a_mm, 1e-3 * punch_d_mm);
      if (!tip_tag.empty())
        r.tip = tip_deflection(model, builder::BankRef::of(*r.m->bank), tip_tag, tip_load, &r.tip_nodes);
      std::printf(
          "  %-19s %-9g %-8s %-12s %4d %6.1f | %10llu %8.3f | %7.3f%% %7.3f%% %7.3f%% %7.3f%% | %7.1f %7s %8s\n",
          p.axis.c_str(), p.threshold, prec_name(p.precision), law_name(p.law), p.cap, 1e3 * p.radius_m,
          static_cast<unsigned long long>(r.m->bytes), r.b->build_s, 100 * r.e.force_max, 100 * r.e.force_rms,
          100 * r.e.disp_max, 100 * r.e.disp_rms, r.points_mean, no_ticks ? "-" : num(1e-3 * r.t.t.p50).c_str(),
          no_ticks ? "-" : num(1e-3 * r.t.t.p999).c_str());
      std::fflush(stdout);
      rows.push_back(std::move(r));
    }
    const std::string load_end = loadavg();
    std::printf("  thread   %s, %s; memory %s; load average %s at end\n",
                rows.empty() || !rows[0].t.fifo ? "SCHED_OTHER" : "SCHED_FIFO 80",
                rows.empty() || !rows[0].t.pinned ? "not pinned" : ("CPU " + std::to_string(cpu)).c_str(),
                lock.ok ? "locked" : "not locked", load_end.c_str());

    // ---- outputs
    const std::size_t nsurf = model.stored.size();
    if (!csv.empty()) {
      std::ostringstream o;
      o << "scene,label,axis,threshold,precision,law,cap,radius_mm,depth_mm,nodes,tets,dofs,candidates,stored,"
           "bank_bytes,blocks,blocks_unpruned,factor_nnz,build_s,model_s,force_err_max,force_err_rms,disp_err_max,"
           "disp_err_rms,peak_force_N,points_mean,points_max,cap_ticks,not_converged_ticks,ill_ticks,failed_ticks,"
           "tick_n,tick_min_ns,tick_p50_ns,tick_p99_ns,tick_p999_ns,tick_max_ns,tick_mean_ns,timed_points_mean,"
           "near_nodes_mean,iterations_mean,sched_fifo,punch_radius_mm,punch_depth_mm,punch_nodes,"
           "punch_frictionless_N,punch_bonded_N,tip_load_N,tip_nodes,tip_deflection_m,youngs_pa,poisson\n";
      for (const Row& r : rows) {
        o << sc.name << "," << label << "," << r.p.axis << "," << num(r.p.threshold) << "," << prec_name(r.p.precision)
          << "," << law_name(r.p.law) << "," << r.p.cap << "," << num(1e3 * r.p.radius_m) << "," << num(depth_mm) << ","
          << model.mesh.num_nodes() << "," << model.mesh.num_tets() << "," << model.num_dofs << ","
          << model.candidates.size() << "," << nsurf << "," << r.m->bytes << "," << r.b->blocks << ","
          << r.b->blocks_unpruned << "," << r.b->factor_nnz << "," << num(r.b->build_s) << "," << num(model_s) << ","
          << num(r.e.force_max) << "," << num(r.e.force_rms) << "," << num(r.e.disp_max) << "," << num(r.e.disp_rms)
          << "," << num(r.e.peak_force_N) << "," << num(r.points_mean) << "," << r.points_max << "," << r.cap_ticks
          << "," << r.not_converged << "," << r.ill << "," << r.failed << ",";
        if (no_ticks)
          o << ",,,,,,,,,,,";
        else
          o << r.t.t.n << "," << num(r.t.t.min) << "," << num(r.t.t.p50) << "," << num(r.t.t.p99) << ","
            << num(r.t.t.p999) << "," << num(r.t.t.max) << "," << num(r.t.t.mean) << "," << num(r.t.points_mean) << ","
            << num(r.t.near_mean) << "," << num(r.t.iterations_mean) << "," << (r.t.fifo ? 1 : 0) << ",";
        if (punch_a_mm > 0)
          o << num(punch_a_mm) << "," << num(punch_d_mm) << "," << r.punch.nodes << "," << num(r.punch.frictionless_N)
            << "," << num(r.punch.bonded_N) << ",";
        else
          o << ",,,,,";
        if (!tip_tag.empty())
          o << num(tip_load) << "," << r.tip_nodes << "," << num(r.tip) << ",";
        else
          o << ",,,";
        o << num(model.youngs_ref_pa) << "," << num(sc.material.poisson) << "\n";
      }
      write_atomic(csv, o.str());
      std::printf("wrote %s\n", csv.c_str());
    }
    if (!trace_dir.empty() && !no_probe) {
      for (const Row& r : rows) {
        const Trace& tr = traces.at(r.p.key());
        std::ostringstream o;
        o << "tick,fx_N,fy_N,fz_N,points\n";
        for (std::size_t k = 0; k < tr.force.size(); ++k)
          o << k << "," << num(tr.force[k].x()) << "," << num(tr.force[k].y()) << "," << num(tr.force[k].z()) << ","
            << tr.points[k] << "\n";
        char name[160];
        std::snprintf(name, sizeof name, "%s_t%g_%s_%s_c%d_r%g.csv", label.c_str(), r.p.threshold,
                      prec_name(r.p.precision), law_name(r.p.law), r.p.cap, 1e3 * r.p.radius_m);
        write_atomic(fs::path(trace_dir) / name, o.str());
      }
    }
    if (!json.empty()) {
      const std::time_t now = std::time(nullptr);
      char when[32];
      std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
      std::ostringstream o;
      o << "{\n  \"benchmark\": \"tradeoff\",\n  \"when_utc\": \"" << when << "\",\n";
      o << "  \"machine\": {\"nproc\": " << mach.nproc << ", \"cpu\": " << json_str(mach.cpu)
        << ", \"kernel\": " << json_str(mach.kernel) << ", \"host\": " << json_str(mach.host)
        << ", \"loadavg_start\": " << json_str(load_start) << ", \"loadavg_end\": " << json_str(load_end)
        << ", \"sched_fifo\": " << (!rows.empty() && rows[0].t.fifo ? "true" : "false")
        << ", \"memory_locked\": " << (lock.ok ? "true" : "false") << "},\n";
      o << "  \"scene\": {\"name\": " << json_str(sc.name) << ", \"label\": " << json_str(label)
        << ", \"path\": " << json_str(scene_path.string()) << ", \"nodes\": " << model.mesh.num_nodes()
        << ", \"tets\": " << model.mesh.num_tets() << ", \"candidates\": " << model.candidates.size()
        << ", \"stored\": " << model.stored.size() << "},\n";
      o << "  \"trajectory\": {\"center_m\": [" << num(path.cx) << ", " << num(path.cy) << ", " << num(path.hc)
        << "], \"circle_radius_m\": " << num(kPathRadius_m) << ", \"speed_m_s\": " << num(kSpeed_m_s)
        << ", \"ramp_ticks\": " << kRampTicks << ", \"depth_m\": " << num(depth_m)
        << ", \"ticks\": " << (kRampTicks + loops * path.surf.size()) << "},\n";
      o << "  \"timed\": {\"ticks\": " << (no_ticks ? 0 : ticks) << ", \"warmup\": " << warmup << "},\n  \"points\": [";
      for (std::size_t i = 0; i < rows.size(); ++i) {
        const Row& r = rows[i];
        o << (i ? ",\n    " : "\n    ") << "{\"axis\": " << json_str(r.p.axis)
          << ", \"threshold\": " << json_num(r.p.threshold) << ", \"precision\": \"" << prec_name(r.p.precision)
          << "\", \"law\": \"" << law_name(r.p.law) << "\", \"cap\": " << r.p.cap
          << ", \"radius_mm\": " << json_num(1e3 * r.p.radius_m) << ", \"bank_bytes\": " << r.m->bytes
          << ", \"blocks\": " << r.b->blocks << ", \"build_s\": " << json_num(r.b->build_s)
          << ", \"force_err_max\": " << json_num(r.e.force_max) << ", \"force_err_rms\": " << json_num(r.e.force_rms)
          << ", \"disp_err_max\": " << json_num(r.e.disp_max) << ", \"disp_err_rms\": " << json_num(r.e.disp_rms)
          << ", \"points_mean\": " << json_num(r.points_mean)
          << ", \"tick_p50_ns\": " << (no_ticks ? "null" : json_num(r.t.t.p50))
          << ", \"tick_p999_ns\": " << (no_ticks ? "null" : json_num(r.t.t.p999)) << "}";
      }
      o << "\n  ]\n}\n";
      write_atomic(json, o.str());
      std::printf("wrote %s\n", json.c_str());
    }
    fs::remove_all(dir);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-bench-tradeoff: %s\n", e.what());
    std::error_code ec;
    fs::remove_all(dir, ec);
    return 1;
  }
}
