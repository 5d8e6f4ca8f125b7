// tensorhap-bench-build: the build benchmark the spec asks for. Builds the tensor bank of a scene with the real
// builder (CHOLMOD supernodal factor, several threads, 3 x candidates_per_solve unit right-hand sides per solve) and
// with a baseline that solves one right-hand side at a time with Eigen's SimplicialLDLT, in the same run, and prints
// both and the ratio. The baseline does the same work as the builder's solve phase: the same K, every candidate's three
// unit columns, the same stored-node 3x3 blocks and the same pruning test; its blocks are cross-checked against the
// builder's (1e-8 relative) so that the comparison is honest. Timings and the goal verdict are printed, never
// asserted; only a failed cross-check (wrong answers) makes the exit status non-zero.
//
//   tensorhap-bench-build [--scene config/scenes/liver_fine.toml] [--repeat 3] [--threads 2]
//                         [--baseline-fraction F] [--csv out.csv] [--json out.json]
#include <sys/resource.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "bench_common.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/fem/elasticity.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"

namespace fs = std::filesystem;
using namespace tensorhap;

using tensorhap::bench::json_str;
using tensorhap::bench::machine;
using tensorhap::bench::Machine;
using tensorhap::bench::num;

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

double process_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Minor page faults so far: first touches of fresh memory, which are expensive on some VMs.
long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

constexpr double kCrossCheckTol = 1e-8;
constexpr double kGoalSeconds = 30.0;
constexpr double kGoalRatio = 5.0;

// The 1-minute load average: how noisy the machine was around a measurement.
double load1() {
  std::ifstream in("/proc/loadavg");
  double l = -1;
  in >> l;
  return l;
}

// ---- the pruning test: the builder's own rule (builder::keep_block), on Eigen blocks ------------------------------
void row_major(const Eigen::Matrix3d& c, double out[9]) {
  for (int e = 0; e < 9; ++e) out[e] = c(e / 3, e % 3);
}

double spectral_norm(const Eigen::Matrix3d& c) {
  double v[9];
  row_major(c, v);
  return builder::spectral_norm3(v);
}

// ---- statistics -------------------------------------------------------------------------------------------------
struct Stats {
  double min = 0, median = 0, max = 0;
};

Stats stats(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.min = v.front();
  s.max = v.back();
  const std::size_t h = v.size() / 2;
  s.median = v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
  return s;
}

// ---- ours ---------------------------------------------------------------------------------------------------------
struct OursRun {
  int threads = 0;
  double wall_s = 0, cpu_s = 0;
  long faults = 0;
  double load_before = 0;
  builder::Timing t;
  std::size_t blocks = 0;
  std::uint64_t blocks_unpruned = 0, bytes_pruned = 0, bytes_unpruned = 0, restored = 0, factor_nnz = 0;
  double other_s() const { return wall_s - t.assembly_s - t.factor_s - t.solve_s - t.evaluate_s; }
};

OursRun run_ours(const scene::Model& model, int threads, builder::BuildResult* keep) {
  builder::BuildOptions opt;
  opt.threads = threads;
  OursRun r;
  r.threads = threads;
  r.load_before = load1();
  const double c0 = process_cpu_s();
  const long f0 = minor_faults();
  const auto t0 = Clock::now();
  builder::BuildResult res = builder::build_bank(model, opt);
  r.wall_s = since(t0);
  r.cpu_s = process_cpu_s() - c0;
  r.faults = minor_faults() - f0;
  r.t = res.timing;
  r.blocks = res.data.block_node.size();
  r.blocks_unpruned = res.data.num_blocks_unpruned;
  r.bytes_pruned = res.bytes_pruned;
  r.bytes_unpruned = res.bytes_unpruned;
  r.restored = res.blocks_restored;
  r.factor_nnz = res.factor_nnz;
  if (keep) *keep = std::move(res);
  return r;
}

// ---- baseline: Eigen SimplicialLDLT, one right-hand side at a time -------------------------------------------------
struct Baseline {
  std::size_t measured = 0, total = 0;  // candidates solved, candidates in the model
  double assembly_s = 0, factor_s = 0;
  double solve_s = 0, prune_s = 0;  // measured, on `measured` candidates
  double cpu_s = 0, load_before = 0;
  std::uint64_t factor_nnz = 0;
  std::size_t blocks = 0;  // kept blocks on the measured candidates (before the builder's symmetric closure)
  double scale() const { return measured ? static_cast<double>(total) / static_cast<double>(measured) : 0.0; }
  double solve_scaled_s() const { return solve_s * scale(); }
  double prune_scaled_s() const { return prune_s * scale(); }
  double total_s() const { return assembly_s + factor_s + solve_scaled_s() + prune_scaled_s(); }
  // Cross-check against the builder's bank.
  double max_rel_block = 0;    // max over the builder's blocks of ||B_ours - B_base||_F / ||B_base||_F
  double max_rel_column = 0;   // same difference relative to ||C_nn||_2 (the column's scale)
  double max_rel_cnn = 0;      // ||C_nn ours - C_nn base||_F / ||C_nn||_2
  std::size_t compared = 0;    // blocks compared
  std::size_t restored = 0;    // builder blocks the baseline's own test pruned at candidate nodes (symmetric closure)
  std::size_t borderline = 0;  // keep/prune decisions that differ within 1e-8 of the limit
  std::size_t mismatched = 0;  // keep/prune decisions that differ otherwise
  bool ok() const {
    return mismatched == 0 && max_rel_block <= kCrossCheckTol && max_rel_cnn <= kCrossCheckTol && compared > 0;
  }
};

Baseline run_baseline(const scene::Model& model, double fraction, const bank::BankData& ours) {
  Baseline b;
  const std::size_t num_cand = model.candidates.size();
  const std::size_t num_stored = model.stored.size();
  const double threshold = model.scene.threshold;
  b.total = num_cand;
  b.load_before = load1();
  const double cpu0 = process_cpu_s();

  std::vector<std::int32_t> stored_of(model.mesh.num_nodes(), -1);
  for (std::size_t k = 0; k < num_stored; ++k) stored_of[model.stored[k]] = static_cast<std::int32_t>(k);
  std::vector<std::int32_t> cand_of(model.mesh.num_nodes(), -1);
  for (std::size_t c = 0; c < num_cand; ++c) cand_of[model.candidates[c]] = static_cast<std::int32_t>(c);
  // Whether the builder's list of candidate `other` holds stored node `k` (the source of a restored block).
  auto ours_has = [&](std::int32_t other, std::uint32_t k) {
    const bank::Candidate& oc = ours.candidates[static_cast<std::size_t>(other)];
    const auto b0 = ours.block_node.begin() + static_cast<std::ptrdiff_t>(oc.first_block);
    return std::binary_search(b0, b0 + oc.num_blocks, k);
  };

  auto t0 = Clock::now();
  const Eigen::SparseMatrix<double> k_full =
      fem::assemble_stiffness(model.mesh, model.lame, model.springs, model.dof_of, model.num_dofs, false);
  b.assembly_s = since(t0);

  t0 = Clock::now();
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt;
  ldlt.compute(k_full);
  b.factor_s = since(t0);
  if (ldlt.info() != Eigen::Success) throw std::runtime_error("baseline: SimplicialLDLT failed to factor K");
  b.factor_nnz = static_cast<std::uint64_t>(ldlt.matrixL().nestedExpression().nonZeros()) +
                 static_cast<std::uint64_t>(model.num_dofs);

  // An evenly spaced subset: candidate floor((i + 1/2) M / N), i = 0..N-1.
  std::size_t n_meas = num_cand;
  if (fraction < 1.0)
    n_meas = std::clamp<std::size_t>(static_cast<std::size_t>(std::llround(fraction * static_cast<double>(num_cand))),
                                     std::min<std::size_t>(1, num_cand), num_cand);
  b.measured = n_meas;

  const auto n = static_cast<Eigen::Index>(model.num_dofs);
  std::vector<std::uint32_t> nodes;
  std::vector<double> blocks;
  for (std::size_t i = 0; i < n_meas; ++i) {
    const std::size_t c = (2 * i + 1) * num_cand / (2 * n_meas);
    const auto own = static_cast<Eigen::Index>(model.dof_of[model.candidates[c]]);

    // Three solves, one unit right-hand side each.
    auto ts = Clock::now();
    Eigen::VectorXd x[3];
    for (int a = 0; a < 3; ++a) {
      Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);
      rhs[own + a] = 1.0;
      x[a] = ldlt.solve(rhs);
    }
    auto tp = Clock::now();
    b.solve_s += std::chrono::duration<double>(tp - ts).count();

    // The stored-node blocks and the pruning test, as the builder does them.
    auto blk = [&](Eigen::Index dof) {
      Eigen::Matrix3d m;
      for (int r = 0; r < 3; ++r)
        for (int col = 0; col < 3; ++col) m(r, col) = x[col][dof + r];
      return m;
    };
    const Eigen::Matrix3d cnn_raw = blk(own);
    const Eigen::Matrix3d cnn = 0.5 * (cnn_raw + cnn_raw.transpose());
    const double cnn_norm = spectral_norm(cnn);
    const double limit = threshold * cnn_norm;
    const auto own_stored = static_cast<std::uint32_t>(stored_of[model.candidates[c]]);
    nodes.clear();
    blocks.clear();
    for (std::size_t k = 0; k < num_stored; ++k) {
      const std::int32_t dof = model.dof_of[model.stored[k]];
      if (dof < 0) continue;
      double m[9];  // row-major C_kn, as the bank stores it
      for (int r = 0; r < 3; ++r)
        for (int col = 0; col < 3; ++col) m[3 * r + col] = x[col][dof + r];
      if (k == own_stored || builder::keep_block(m, limit)) {
        nodes.push_back(static_cast<std::uint32_t>(k));
        blocks.insert(blocks.end(), m, m + 9);
      }
    }
    b.prune_s += since(tp);
    b.blocks += nodes.size();

    // Cross-check (not timed): every block the builder kept for this candidate, against this solve.
    const bank::Candidate& oc = ours.candidates[c];
    Eigen::Matrix3d ocnn;
    for (int e = 0; e < 9; ++e) ocnn(e / 3, e % 3) = oc.c_nn[e];
    b.max_rel_cnn = std::max(b.max_rel_cnn, (ocnn - cnn).norm() / cnn_norm);
    const auto first = static_cast<std::size_t>(oc.first_block);
    const std::size_t last = first + oc.num_blocks;
    std::size_t j = 0;  // walks the baseline's kept list alongside
    for (std::size_t q = first; q < last; ++q) {
      const std::uint32_t k = ours.block_node[q];
      Eigen::Matrix3d mo;
      for (int e = 0; e < 9; ++e) mo(e / 3, e % 3) = ours.blocks[9 * q + static_cast<std::size_t>(e)];
      const std::int32_t dof = model.dof_of[model.stored[k]];
      if (dof < 0) {
        ++b.mismatched;  // the builder never stores fixed nodes
        continue;
      }
      const Eigen::Matrix3d mb = blk(dof);
      const double diff = (mo - mb).norm();
      const double base = mb.norm();
      b.max_rel_block = std::max(b.max_rel_block, base > 0 ? diff / base : (diff > 0 ? 1.0 : 0.0));
      b.max_rel_column = std::max(b.max_rel_column, diff / cnn_norm);
      ++b.compared;
      // Decisions: in the baseline's list too, or restored by the closure (a candidate node), or borderline.
      while (j < nodes.size() && nodes[j] < k) {  // kept by the baseline, pruned by the builder
        const Eigen::Matrix3d mj = blk(model.dof_of[model.stored[nodes[j]]]);
        (std::abs(spectral_norm(mj) - limit) <= kCrossCheckTol * limit ? b.borderline : b.mismatched) += 1;
        ++j;
      }
      if (j < nodes.size() && nodes[j] == k) {
        ++j;
      } else if (cand_of[model.stored[k]] >= 0 && ours_has(cand_of[model.stored[k]], own_stored)) {
        ++b.restored;  // C_kn = C_nk^T from k's own column
      } else {
        (std::abs(spectral_norm(mb) - limit) <= kCrossCheckTol * limit ? b.borderline : b.mismatched) += 1;
      }
    }
    for (; j < nodes.size(); ++j) {
      const Eigen::Matrix3d mj = blk(model.dof_of[model.stored[nodes[j]]]);
      (std::abs(spectral_norm(mj) - limit) <= kCrossCheckTol * limit ? b.borderline : b.mismatched) += 1;
    }
  }
  b.cpu_s = process_cpu_s() - cpu0;
  return b;
}

// ---- output -------------------------------------------------------------------------------------------------------
void make_parent(const std::string& path) {
  const fs::path p = fs::path(path).parent_path();
  if (!p.empty()) fs::create_directories(p);
}

[[noreturn]] void usage(const char* argv0, int rc) {
  std::fprintf(rc ? stderr : stdout,
               "usage: %s [--scene config/scenes/liver_fine.toml] [--repeat 3] [--threads 2]\n"
               "          [--baseline-fraction F] [--csv out.csv] [--json out.json]\n"
               "Builds the scene's bank `repeat` times with --threads solver threads and once with 1 thread, and\n"
               "with a baseline (Eigen SimplicialLDLT, one right-hand side at a time) on a fraction F of the\n"
               "candidates (default 1 = all; evenly spaced, scaled linearly), and prints both and the ratio.\n",
               argv0);
  std::exit(rc);
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_arg = "config/scenes/liver_fine.toml", csv, json;
  int repeat = 3, threads = 2;
  double fraction = 1.0;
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
      } else if (a == "--repeat") {
        repeat = std::stoi(value());
      } else if (a == "--threads") {
        threads = std::stoi(value());
      } else if (a == "--baseline-fraction") {
        fraction = std::stod(value());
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
  if (repeat < 1 || threads < 1 || !(fraction > 0 && fraction <= 1)) {
    std::fprintf(stderr, "%s: need --repeat >= 1, --threads >= 1 and 0 < --baseline-fraction <= 1\n", argv[0]);
    return 2;
  }
  fs::path scene_path = scene_arg;
#ifdef TENSORHAP_SOURCE_DIR
  if (scene_path.is_relative() && !fs::exists(scene_path) && fs::exists(fs::path(TENSORHAP_SOURCE_DIR) / scene_path))
    scene_path = fs::path(TENSORHAP_SOURCE_DIR) / scene_path;
#endif

  try {
    const Machine mach = machine();
    std::printf("tensorhap build benchmark\n");
    std::printf("  machine      %ld CPUs, %s; %s; host %s; load average %.2f at start\n", mach.nproc, mach.cpu.c_str(),
                mach.kernel.c_str(), mach.host.c_str(), load1());

    // The model, once (shared by ours and the baseline).
    auto t0 = Clock::now();
    const scene::Scene sc = scene::load_scene(scene_path);
    const scene::Model model = scene::build_model(sc);
    const double model_s = since(t0);
    std::printf("  scene        %s (%s)\n", sc.name.c_str(), scene_path.string().c_str());
    std::printf(
        "  model        %zu nodes, %zu tets, %d free DOFs, %zu candidates, %zu stored nodes, threshold %g; "
        "build_model %.3f s\n",
        model.mesh.num_nodes(), model.mesh.num_tets(), model.num_dofs, model.candidates.size(), model.stored.size(),
        sc.threshold, model_s);
    std::fflush(stdout);

    // Ours: `repeat` runs with `threads`, then one with 1 thread. The last multi-thread bank is kept for the check.
    std::vector<OursRun> runs;
    builder::BuildResult kept;
    for (int r = 0; r < repeat; ++r) {
      runs.push_back(run_ours(model, threads, r + 1 == repeat ? &kept : nullptr));
      const OursRun& o = runs.back();
      std::printf(
          "  ours  %d/%d   %d threads: %.3f s wall, %.3f s CPU (assembly %.3f, factorization %.3f, solves %.3f "
          "[solver %.3f + blocks/pruning %.3f thread time], error report %.3f, closure/bank %.3f); %ld page faults; "
          "load %.2f\n",
          r + 1, repeat, o.threads, o.wall_s, o.cpu_s, o.t.assembly_s, o.t.factor_s, o.t.solve_s, o.t.solve_cpu_s,
          o.t.prune_cpu_s, o.t.evaluate_s, o.other_s(), o.faults, o.load_before);
      std::fflush(stdout);
    }
    const OursRun one = run_ours(model, 1, nullptr);
    std::printf(
        "  ours  1 thread : %.3f s wall, %.3f s CPU (assembly %.3f, factorization %.3f, solves %.3f "
        "[solver %.3f + blocks/pruning %.3f], error report %.3f, closure/bank %.3f); %ld page faults; load %.2f\n",
        one.wall_s, one.cpu_s, one.t.assembly_s, one.t.factor_s, one.t.solve_s, one.t.solve_cpu_s, one.t.prune_cpu_s,
        one.t.evaluate_s, one.other_s(), one.faults, one.load_before);
    std::fflush(stdout);

    std::vector<double> walls;
    for (const auto& o : runs) walls.push_back(o.wall_s);
    const Stats ws = stats(walls);
    auto median_of = [&](auto field) {
      std::vector<double> v;
      for (const auto& o : runs) v.push_back(field(o));
      return stats(v).median;
    };
    const double m_asm = median_of([](const OursRun& o) { return o.t.assembly_s; });
    const double m_fac = median_of([](const OursRun& o) { return o.t.factor_s; });
    const double m_sol = median_of([](const OursRun& o) { return o.t.solve_s; });
    const double m_scpu = median_of([](const OursRun& o) { return o.t.solve_cpu_s; });
    const double m_pcpu = median_of([](const OursRun& o) { return o.t.prune_cpu_s; });
    const double m_eval = median_of([](const OursRun& o) { return o.t.evaluate_s; });
    const double m_other = median_of([](const OursRun& o) { return o.other_s(); });
    const OursRun& last = runs.back();

    // Baseline.
    const Baseline b = run_baseline(model, fraction, kept.data);
    std::printf(
        "  baseline     Eigen SimplicialLDLT, 1 thread, one right-hand side per solve: assembly %.3f s, "
        "factorization %.3f s (%llu non-zeros in L), solves %.3f s, blocks/pruning %.3f s; %.3f s CPU; "
        "load %.2f\n",
        b.assembly_s, b.factor_s, static_cast<unsigned long long>(b.factor_nnz), b.solve_s, b.prune_s, b.cpu_s,
        b.load_before);
    if (b.measured < b.total)
      std::printf(
          "  baseline measured on %zu of %zu candidates, scaled x%.3f: solves %.3f s + blocks/pruning %.3f s "
          "-> total %.3f s\n",
          b.measured, b.total, b.scale(), b.solve_scaled_s(), b.prune_scaled_s(), b.total_s());
    else
      std::printf("  baseline measured on all %zu candidates (not scaled): total %.3f s\n", b.total, b.total_s());
    std::printf(
        "  cross-check  %s: %zu builder blocks on %zu candidates vs the baseline's solves: max relative "
        "difference %.2e per block, %.2e of ||C_nn||, C_nn %.2e (tolerance %.0e); decisions: %zu blocks "
        "restored by the symmetric closure, %zu borderline, %zu mismatched\n",
        b.ok() ? "OK" : "FAILED", b.compared, b.measured, b.max_rel_block, b.max_rel_column, b.max_rel_cnn,
        kCrossCheckTol, b.restored, b.borderline, b.mismatched);

    std::printf(
        "  ours         %d threads, %d runs: min %.3f s, median %.3f s, max %.3f s; median phases: assembly "
        "%.3f, factorization %.3f, solves %.3f (solver %.3f + blocks/pruning %.3f thread time), error report "
        "%.3f, closure/bank %.3f\n",
        threads, repeat, ws.min, ws.median, ws.max, m_asm, m_fac, m_sol, m_scpu, m_pcpu, m_eval, m_other);
    std::printf("  threading    1 thread %.3f s vs %d threads median %.3f s: %.2fx\n", one.wall_s, threads, ws.median,
                one.wall_s / ws.median);
    std::printf("  bank         %zu of %llu blocks kept (%zu restored by symmetry): %s of %s; factor %llu non-zeros\n",
                last.blocks, static_cast<unsigned long long>(last.blocks_unpruned),
                static_cast<std::size_t>(last.restored),
                builder::human_bytes(static_cast<double>(last.bytes_pruned)).c_str(),
                builder::human_bytes(static_cast<double>(last.bytes_unpruned)).c_str(),
                static_cast<unsigned long long>(last.factor_nnz));
    const double ratio = b.total_s() / ws.median;
    const double ratio1 = b.total_s() / one.wall_s;
    const double end_to_end = model_s + ws.median;
    const bool met = end_to_end <= kGoalSeconds && ratio >= kGoalRatio;
    std::printf(
        "  (ours = build_bank wall: assembly, factorization, solves, pruning, symmetric closure, bank data, "
        "error report; the baseline times only assembly, factorization, solves and pruning. 30 s goal on "
        "build_model + build_bank = %.3f s. 1-thread ratio %.2fx)\n",
        end_to_end, ratio1);
    std::printf("build %.3f s vs baseline %.3f s: %.2fx faster (goal: <= 30 s and >= 5x) — %s\n", ws.median,
                b.total_s(), ratio, met ? "MET" : "NOT MET");
    std::printf("machine: nproc %ld, CPU %s, kernel %s, load average %.2f at end\n", mach.nproc, mach.cpu.c_str(),
                mach.kernel.c_str(), load1());
    std::fflush(stdout);

    if (!csv.empty()) {
      make_parent(csv);
      std::ofstream o(csv);
      o << "kind,run,threads,candidates_measured,candidates_total,wall_s,cpu_s,assembly_s,factor_s,solve_s,solve_cpu_s,"
           "prune_s,evaluate_s,other_s,blocks,load1\n";
      auto row = [&](const std::string& kind, int r, const OursRun& x) {
        o << kind << "," << r << "," << x.threads << "," << b.total << "," << b.total << "," << num(x.wall_s) << ","
          << num(x.cpu_s) << "," << num(x.t.assembly_s) << "," << num(x.t.factor_s) << "," << num(x.t.solve_s) << ","
          << num(x.t.solve_cpu_s) << "," << num(x.t.prune_cpu_s) << "," << num(x.t.evaluate_s) << ","
          << num(x.other_s()) << "," << x.blocks << "," << num(x.load_before) << "\n";
      };
      for (std::size_t r = 0; r < runs.size(); ++r) row("ours", static_cast<int>(r + 1), runs[r]);
      row("ours_1thread", 1, one);
      o << "baseline_measured,1,1," << b.measured << "," << b.total << ","
        << num(b.assembly_s + b.factor_s + b.solve_s + b.prune_s) << "," << num(b.cpu_s) << "," << num(b.assembly_s)
        << "," << num(b.factor_s) << "," << num(b.solve_s) << "," << num(b.solve_s) << "," << num(b.prune_s) << ",0,0,"
        << b.blocks << "," << num(b.load_before) << "\n";
      o << "baseline_scaled,1,1," << b.measured << "," << b.total << "," << num(b.total_s()) << ",,"
        << num(b.assembly_s) << "," << num(b.factor_s) << "," << num(b.solve_scaled_s()) << ","
        << num(b.solve_scaled_s()) << "," << num(b.prune_scaled_s()) << ",0,0,," << num(b.load_before) << "\n";
      if (!o) throw std::runtime_error("cannot write " + csv);
      std::printf("wrote %s\n", csv.c_str());
    }
    if (!json.empty()) {
      make_parent(json);
      std::ofstream o(json);
      const std::time_t now = std::time(nullptr);
      char when[32];
      std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
      o << "{\n  \"benchmark\": \"build\",\n  \"when_utc\": \"" << when << "\",\n";
      o << "  \"machine\": {\"nproc\": " << mach.nproc << ", \"cpu\": " << json_str(mach.cpu)
        << ", \"kernel\": " << json_str(mach.kernel) << ", \"host\": " << json_str(mach.host)
        << ", \"load1_end\": " << num(load1()) << "},\n";
      o << "  \"scene\": {\"name\": " << json_str(sc.name) << ", \"path\": " << json_str(scene_path.string())
        << ", \"nodes\": " << model.mesh.num_nodes() << ", \"tets\": " << model.mesh.num_tets()
        << ", \"dofs\": " << model.num_dofs << ", \"candidates\": " << model.candidates.size()
        << ", \"stored\": " << model.stored.size() << ", \"threshold\": " << num(sc.threshold) << "},\n";
      o << "  \"model_s\": " << num(model_s) << ",\n";
      o << "  \"ours\": {\"threads\": " << threads << ", \"repeat\": " << repeat << ", \"wall_s\": [";
      for (std::size_t r = 0; r < runs.size(); ++r) o << (r ? ", " : "") << num(runs[r].wall_s);
      o << "], \"min_s\": " << num(ws.min) << ", \"median_s\": " << num(ws.median) << ", \"max_s\": " << num(ws.max)
        << ",\n    \"median_phases_s\": {\"assembly\": " << num(m_asm) << ", \"factorization\": " << num(m_fac)
        << ", \"solves\": " << num(m_sol) << ", \"solves_solver_thread\": " << num(m_scpu)
        << ", \"blocks_pruning_thread\": " << num(m_pcpu) << ", \"error_report\": " << num(m_eval)
        << ", \"closure_bank\": " << num(m_other) << "},\n    \"runs\": [";
      for (std::size_t r = 0; r < runs.size(); ++r) {
        const OursRun& x = runs[r];
        o << (r ? ", " : "") << "{\"wall_s\": " << num(x.wall_s) << ", \"cpu_s\": " << num(x.cpu_s)
          << ", \"assembly_s\": " << num(x.t.assembly_s) << ", \"factor_s\": " << num(x.t.factor_s)
          << ", \"solve_s\": " << num(x.t.solve_s) << ", \"page_faults\": " << x.faults
          << ", \"load1\": " << num(x.load_before) << "}";
      }
      o << "],\n    \"one_thread\": {\"wall_s\": " << num(one.wall_s) << ", \"cpu_s\": " << num(one.cpu_s)
        << ", \"solve_s\": " << num(one.t.solve_s) << "}, \"threading_speedup\": " << num(one.wall_s / ws.median)
        << ",\n    \"bank\": {\"blocks\": " << last.blocks << ", \"blocks_unpruned\": " << last.blocks_unpruned
        << ", \"restored\": " << last.restored << ", \"bytes\": " << last.bytes_pruned
        << ", \"bytes_unpruned\": " << last.bytes_unpruned << ", \"factor_nnz\": " << last.factor_nnz << "}},\n";
      o << "  \"baseline\": {\"solver\": \"Eigen SimplicialLDLT, one right-hand side per solve\", \"measured\": "
        << b.measured << ", \"total\": " << b.total << ", \"scale\": " << num(b.scale())
        << ", \"assembly_s\": " << num(b.assembly_s) << ", \"factor_s\": " << num(b.factor_s)
        << ", \"solve_s\": " << num(b.solve_s) << ", \"prune_s\": " << num(b.prune_s)
        << ", \"total_scaled_s\": " << num(b.total_s()) << ", \"cpu_s\": " << num(b.cpu_s)
        << ", \"factor_nnz\": " << b.factor_nnz << ", \"load1\": " << num(b.load_before) << "},\n";
      o << "  \"cross_check\": {\"ok\": " << (b.ok() ? "true" : "false") << ", \"blocks\": " << b.compared
        << ", \"max_rel_block\": " << num(b.max_rel_block) << ", \"max_rel_column\": " << num(b.max_rel_column)
        << ", \"max_rel_cnn\": " << num(b.max_rel_cnn) << ", \"restored\": " << b.restored
        << ", \"borderline\": " << b.borderline << ", \"mismatched\": " << b.mismatched << "},\n";
      o << "  \"ratio\": " << num(ratio) << ",\n  \"ratio_one_thread\": " << num(ratio1)
        << ",\n  \"end_to_end_s\": " << num(end_to_end) << ",\n  \"goal\": {\"max_s\": " << kGoalSeconds
        << ", \"min_ratio\": " << kGoalRatio << ", \"met\": " << (met ? "true" : "false") << "}\n}\n";
      if (!o) throw std::runtime_error("cannot write " + json);
      std::printf("wrote %s\n", json.c_str());
    }
    if (!b.ok()) {
      std::fprintf(stderr, "cross-check FAILED: the baseline's blocks differ from the builder's\n");
      return 1;
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-bench-build: %s\n", e.what());
    return 1;
  }
}
