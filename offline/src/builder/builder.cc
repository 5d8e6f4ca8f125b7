#include "tensorhap/builder/builder.h"

#include <unistd.h>
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>
#include <random>
#include <sstream>
#include <thread>

#include "cholmod_factor.h"
#include "tensorhap/util/error.h"

namespace tensorhap::builder {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double spectral_norm(const Eigen::Matrix3d& c) {
  double v[9];
  for (int i = 0; i < 9; ++i) v[i] = c(i / 3, i % 3);
  return spectral_norm3(v);
}

struct CandidateResult {
  std::vector<std::uint32_t> nodes;  // stored-node indices of kept blocks, ascending
  std::vector<double> blocks;        // 9 per kept block
  Eigen::Matrix3d c_nn = Eigen::Matrix3d::Zero();
  std::vector<double> full;  // 9 per stored node, only for sampled candidates
};

class Progress {
 public:
  Progress(bool on, std::size_t total) : on_(on && isatty(2)), total_(total) {}
  void update(std::size_t done) {
    if (!on_) return;
    const int width = 40;
    const int fill = static_cast<int>(width * done / std::max<std::size_t>(total_, 1));
    std::fprintf(stderr, "\r  solving [%.*s%*s] %zu/%zu candidates", fill, "########################################",
                 width - fill, "", done, total_);
    if (done == total_) std::fprintf(stderr, "\n");
  }

 private:
  bool on_;
  std::size_t total_;
};

std::string json_escape(const std::string& s) {
  std::string o;
  for (char ch : s) {
    switch (ch) {
      case '"':
        o += "\\\"";
        break;
      case '\\':
        o += "\\\\";
        break;
      case '\n':
        o += "\\n";
        break;
      case '\t':
        o += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(ch) < 0x20) {
          char b[8];
          std::snprintf(b, sizeof b, "\\u%04x", ch);
          o += b;
        } else {
          o += ch;
        }
    }
  }
  return o;
}

}  // namespace

std::string human_bytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int u = 0;
  while (bytes >= 1024 && u < 4) {
    bytes /= 1024;
    ++u;
  }
  char b[32];
  std::snprintf(b, sizeof b, u == 0 ? "%.0f %s" : "%.1f %s", bytes, units[u]);
  return b;
}

std::vector<ContactSet> sample_contacts(const scene::Model& model, int count, std::uint64_t seed,
                                        const std::vector<int>& sizes) {
  std::vector<ContactSet> out;
  if (count <= 0 || model.candidates.empty()) return out;
  std::mt19937_64 rng(seed);
  for (int s = 0; s < count; ++s) {
    const std::size_t want = std::min<std::size_t>(
        static_cast<std::size_t>(sizes[static_cast<std::size_t>(s) % sizes.size()]), model.candidates.size());
    const std::uint32_t seed_node = model.candidates[rng() % model.candidates.size()];
    // The seed and its nearest candidates: a tool presses on a patch, not on scattered nodes.
    std::vector<std::pair<double, std::uint32_t>> by_dist;
    by_dist.reserve(model.candidates.size());
    for (auto c : model.candidates)
      by_dist.emplace_back((model.mesh.nodes[c] - model.mesh.nodes[seed_node]).squaredNorm(), c);
    std::partial_sort(by_dist.begin(), by_dist.begin() + static_cast<std::ptrdiff_t>(want), by_dist.end());
    // A rigid tool pushes the whole patch the same way: mostly along the seed's inward normal, with a random
    // tangential part. (Independent random directions per node would model no tool and mostly measure the
    // cancellation of huge opposing forces.)
    std::normal_distribution<double> g(0.0, 1.0);
    const Eigen::Vector3d n(model.surface.normals[static_cast<std::size_t>(model.surface.node_of[seed_node])]);
    const Eigen::Vector3d d = (-n + 0.5 * Eigen::Vector3d(g(rng), g(rng), g(rng))).normalized();
    ContactSet cs;
    for (std::size_t i = 0; i < want; ++i) {
      cs.nodes.push_back(by_dist[i].second);
      cs.disp_m.push_back(d);
    }
    out.push_back(std::move(cs));
  }
  return out;
}

BuildResult build_bank(const scene::Model& model, const BuildOptions& opt) {
  auto say = [&](const std::string& t) {
    if (opt.log) opt.log(t);
  };
  BuildResult res;
  const scene::Scene& sc = model.scene;
  const std::size_t num_stored = model.stored.size();
  const std::size_t num_cand = model.candidates.size();

  // Stored-node bookkeeping.
  std::vector<std::int32_t> stored_of(model.mesh.num_nodes(), -1);
  for (std::size_t k = 0; k < num_stored; ++k) stored_of[model.stored[k]] = static_cast<std::int32_t>(k);
  std::vector<std::int32_t> cand_of(model.mesh.num_nodes(), -1);
  for (std::size_t c = 0; c < num_cand; ++c) cand_of[model.candidates[c]] = static_cast<std::int32_t>(c);
  std::size_t num_free_stored = 0;
  for (auto k : model.stored) num_free_stored += model.dof_of[k] >= 0;

  // 1. Assemble.
  auto t0 = Clock::now();
  const Eigen::SparseMatrix<double> k_upper =
      fem::assemble_stiffness(model.mesh, model.lame, model.springs, model.dof_of, model.num_dofs, true);
  res.timing.assembly_s = seconds_since(t0);
  say("assembled K: " + std::to_string(model.num_dofs) + " DOFs, " + std::to_string(k_upper.nonZeros()) +
      " non-zeros (upper)");

  // 2. Factor. BLAS is single-threaded here and in the solves (parallelism comes from our own solver threads):
  //    OpenBLAS's threaded kernels round differently with the thread count, which is process-global state, so
  //    anything else makes the bank depend on --threads and on whatever ran earlier in the process.
  t0 = Clock::now();
  set_blas_threads(1);
  CholmodFactor factor(k_upper);
  if (!factor.ok()) {
    const std::int64_t col = factor.not_pd_column();
    std::string who = "DOF " + std::to_string(col);
    for (std::size_t i = 0; i < model.mesh.num_nodes(); ++i)
      if (model.dof_of[i] >= 0 && col >= model.dof_of[i] && col < model.dof_of[i] + 3)
        who = model.mesh.node_name(i) + " axis " + std::to_string(col - model.dof_of[i]);
    throw InputError(sc.path.string() + ": the stiffness matrix is not positive definite (CHOLMOD failed at " + who +
                     "): a part of the body is not held, or the material is degenerate");
  }
  res.timing.factor_s = seconds_since(t0);
  res.factor_nnz = factor.factor_nnz();
  res.rcond = factor.rcond();
  char rc[32];  // %g: std::to_string's fixed notation shows every rcond below 1e-6 as 0.000000
  std::snprintf(rc, sizeof rc, "%.3g", res.rcond);
  say("factored K (supernodal LL^T): " + std::to_string(res.factor_nnz) + " non-zeros in L, rcond estimate " + rc);

  // 3. Sampled contacts for the error report: their candidates keep their full columns.
  res.samples = sample_contacts(model, sc.check_samples, sc.check_seed);
  std::vector<std::uint8_t> keep_full(num_cand, 0);
  for (const auto& s : res.samples)
    for (auto n : s.nodes) keep_full[static_cast<std::size_t>(cand_of[n])] = 1;

  // 4. Solve in blocks of candidates, several threads each with its own CHOLMOD workspace.
  t0 = Clock::now();
  std::vector<CandidateResult> cr(num_cand);
  const int threads = std::max(1, std::min<int>(opt.threads, static_cast<int>((num_cand + 7) / 8)));
  const std::size_t per = static_cast<std::size_t>(std::max(1, opt.candidates_per_solve));
  std::atomic<std::size_t> next{0}, done{0};
  std::atomic<std::int64_t> solve_ns{0}, prune_ns{0};
  const double threshold = sc.threshold;
  // Where the solver keeps each stored node's three rows (-1: fixed, never moves).
  std::vector<int> stored_row(3 * num_stored, -1);
  for (std::size_t k = 0; k < num_stored; ++k)
    if (const std::int32_t dof = model.dof_of[model.stored[k]]; dof >= 0)
      for (int i = 0; i < 3; ++i) stored_row[3 * k + static_cast<std::size_t>(i)] = factor.unit_row(dof + i);
  auto worker = [&]() {
    CholmodFactor::Solver solver(factor);
    std::vector<std::int32_t> units;
    for (;;) {
      const std::size_t c0 = next.fetch_add(per);
      if (c0 >= num_cand) break;
      const std::size_t c1 = std::min(num_cand, c0 + per);
      const int ncol = static_cast<int>(3 * (c1 - c0));
      units.clear();  // the unit right-hand sides e_(dof+a) of the candidates c0..c1
      for (std::size_t c = c0; c < c1; ++c)
        for (std::int32_t a = 0; a < 3; ++a) units.push_back(model.dof_of[model.candidates[c]] + a);
      auto ts = Clock::now();
      solver.solve_unit(units.data(), ncol);
      auto tp = Clock::now();
      solve_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(tp - ts).count();
      for (std::size_t c = c0; c < c1; ++c) {
        CandidateResult& r = cr[c];
        const int q = static_cast<int>(3 * (c - c0));
        const double* col[3] = {solver.column(q), solver.column(q + 1), solver.column(q + 2)};
        auto blk = [&](int dof) {
          Eigen::Matrix3d m;
          for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) m(i, j) = col[j][factor.unit_row(dof + i)];
          return m;
        };
        const Eigen::Matrix3d cnn = blk(model.dof_of[model.candidates[c]]);
        r.c_nn = 0.5 * (cnn + cnn.transpose());
        const double limit = threshold * spectral_norm(r.c_nn);
        const std::uint32_t own_stored = static_cast<std::uint32_t>(stored_of[model.candidates[c]]);
        if (keep_full[c]) r.full.assign(9 * num_stored, 0.0);
        for (std::size_t k = 0; k < num_stored; ++k) {
          const int* row = &stored_row[3 * k];
          if (row[0] < 0) continue;  // fixed: never moves
          double m[9];               // row-major C_kn
          for (std::size_t i = 0; i < 3; ++i)
            for (std::size_t j = 0; j < 3; ++j) m[3 * i + j] = col[j][row[i]];
          if (keep_full[c]) std::copy(m, m + 9, r.full.begin() + static_cast<std::ptrdiff_t>(9 * k));
          if (k == own_stored || keep_block(m, limit)) {
            r.nodes.push_back(static_cast<std::uint32_t>(k));
            r.blocks.insert(r.blocks.end(), m, m + 9);
          }
        }
      }
      prune_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - tp).count();
      done += c1 - c0;
    }
  };
  {
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
    Progress bar(opt.progress, num_cand);
    std::thread watcher;
    std::atomic<bool> stop{false};
    if (opt.progress)
      watcher = std::thread([&] {
        while (!stop) {
          bar.update(done);
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
      });
    worker();
    for (auto& t : pool) t.join();
    stop = true;
    if (watcher.joinable()) watcher.join();
    bar.update(done);
  }
  res.timing.solve_s = seconds_since(t0);
  res.timing.solve_cpu_s = static_cast<double>(solve_ns.load()) * 1e-9;
  res.timing.prune_cpu_s = static_cast<double>(prune_ns.load()) * 1e-9;

  // 5. Assemble the bank data.
  bank::BankData& d = res.data;
  d.precision = sc.precision;
  d.threshold = threshold;
  d.length_scale_m = model.length_scale_m;
  d.num_mesh_nodes = model.mesh.num_nodes();
  d.num_mesh_tets = model.mesh.num_tets();
  d.num_blocks_unpruned = static_cast<std::uint64_t>(num_cand) * num_free_stored;
  d.nodes.resize(num_stored);
  for (std::size_t k = 0; k < num_stored; ++k) {
    const std::uint32_t mi = model.stored[k];
    bank::StoredNode& sn = d.nodes[k];
    sn.mesh_index = mi;
    sn.file_id = model.mesh.node_ids[mi];
    for (int a = 0; a < 3; ++a) sn.position[a] = model.mesh.nodes[mi][a];
    const std::int32_t si = model.surface.node_of[mi];
    sn.flags = 0;
    for (int a = 0; a < 3; ++a) sn.normal[a] = si >= 0 ? model.surface.normals[static_cast<std::size_t>(si)][a] : 0.0;
    if (si >= 0) sn.flags |= bank::kNodeSurface;
    if (model.fixed[mi]) sn.flags |= bank::kNodeFixed;
    sn.candidate = cand_of[mi];
    if (cand_of[mi] >= 0) sn.flags |= bank::kNodeCandidate;
  }
  for (const auto& s : model.springs) {
    const std::int32_t k = stored_of[s.node];
    if (k >= 0) d.nodes[static_cast<std::size_t>(k)].flags |= bank::kNodeSpring;
  }
  // The surface, in stored indices (a triangle is kept when all three corners are stored, i.e. always by default).
  for (std::size_t t = 0; t < model.surface.triangles.size(); ++t) {
    const auto& tri = model.surface.triangles[t];
    bank::Triangle bt{};
    bool all = true;
    for (int a = 0; a < 3; ++a) {
      const std::int32_t k = stored_of[tri[static_cast<std::size_t>(a)]];
      all = all && k >= 0;
      bt.v[a] = static_cast<std::uint32_t>(std::max(k, 0));
    }
    bt.tag = model.surface.triangle_tags.empty() ? 0 : model.surface.triangle_tags[t];
    if (all) d.triangles.push_back(bt);
  }
  std::uint64_t nb = 0;
  for (const auto& r : cr) nb += r.nodes.size();
  d.block_node.reserve(nb);
  d.blocks.reserve(9 * nb);
  d.candidates.resize(num_cand);
  for (std::size_t c = 0; c < num_cand; ++c) {
    CandidateResult& r = cr[c];
    bank::Candidate& bc = d.candidates[c];
    bc = bank::Candidate{};
    bc.stored_index = static_cast<std::uint32_t>(stored_of[model.candidates[c]]);
    bc.first_block = d.block_node.size();
    bc.num_blocks = static_cast<std::uint32_t>(r.nodes.size());
    const Eigen::Matrix3d f = r.c_nn.inverse();
    for (int i = 0; i < 9; ++i) {
      bc.c_nn[i] = r.c_nn(i / 3, i % 3);
      bc.f_n[i] = f(i / 3, i % 3);
    }
    bc.c_nn_norm = spectral_norm(r.c_nn);
    d.block_node.insert(d.block_node.end(), r.nodes.begin(), r.nodes.end());
    d.blocks.insert(d.blocks.end(), r.blocks.begin(), r.blocks.end());
    std::vector<std::uint32_t>().swap(r.nodes);
    std::vector<double>().swap(r.blocks);
  }
  res.blocks_restored = close_symmetric(d);
  const std::size_t scalar = sc.precision == bank::Precision::kFloat32 ? 4 : 8;
  res.bytes_unpruned = d.num_blocks_unpruned * (9 * scalar + 4);
  res.bytes_pruned = d.block_node.size() * (9 * scalar + 4);

  // 6. What pruning and precision cost, on the sampled contacts: bank as written vs the unpruned float64 blocks.
  t0 = Clock::now();
  if (!res.samples.empty()) {
    bank::BankData full;  // the sampled candidates' full columns, as a tiny bank of their own
    full.nodes = d.nodes;
    std::map<std::uint32_t, std::uint32_t> remap;
    for (std::size_t c = 0; c < num_cand; ++c) {
      if (!keep_full[c]) continue;
      bank::Candidate bc = d.candidates[c];
      bc.first_block = full.block_node.size();
      bc.num_blocks = 0;
      for (std::size_t k = 0; k < num_stored; ++k) {
        if (model.dof_of[model.stored[k]] < 0) continue;
        full.block_node.push_back(static_cast<std::uint32_t>(k));
        full.blocks.insert(full.blocks.end(), cr[c].full.begin() + static_cast<std::ptrdiff_t>(9 * k),
                           cr[c].full.begin() + static_cast<std::ptrdiff_t>(9 * k + 9));
        ++bc.num_blocks;
      }
      remap[static_cast<std::uint32_t>(c)] = static_cast<std::uint32_t>(full.candidates.size());
      full.candidates.push_back(bc);
    }
    for (auto& sn : full.nodes)
      sn.candidate = sn.candidate >= 0 && remap.count(static_cast<std::uint32_t>(sn.candidate))
                         ? static_cast<std::int32_t>(remap[static_cast<std::uint32_t>(sn.candidate)])
                         : -1;
    // The bank as the loop will see it: pruned, and rounded to the stored precision.
    std::vector<float> f32;
    BankRef written = BankRef::of(d);
    if (sc.precision == bank::Precision::kFloat32) {
      f32.assign(d.blocks.begin(), d.blocks.end());
      written.blocks_f64 = {};
      written.blocks_f32 = f32;
    }
    res.error = pruning_error(BankRef::of(full), written, res.samples);
  }
  res.timing.evaluate_s = seconds_since(t0);
  return res;
}

std::string provenance_json(const scene::Model& model, const BuildResult& r) {
  const scene::Scene& s = model.scene;
  std::ostringstream o;
  o.precision(17);
  const std::time_t now = std::time(nullptr);
  char when[32];
  std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  char host[256] = "unknown";
  gethostname(host, sizeof host - 1);
  o << "{\n";
  o << "  \"tool\": \"tensorhap-build\",\n  \"version\": \"" << TENSORHAP_VERSION << "\",\n";
  o << "  \"built_utc\": \"" << when << "\",\n  \"host\": \"" << json_escape(host) << "\",\n";
  o << "  \"scene\": {\"name\": \"" << json_escape(s.name) << "\", \"path\": \"" << json_escape(s.path.string())
    << "\", \"sha256\": \"" << model.scene_sha256 << "\"},\n";
  o << "  \"mesh\": {\"path\": \"" << json_escape(s.mesh_file.string()) << "\", \"sha256\": \"" << model.mesh_sha256
    << "\", \"format\": \"" << model.mesh.format << "\", \"unit_to_m\": " << s.mesh_to_m
    << ", \"nodes\": " << model.mesh.num_nodes() << ", \"tets\": " << model.mesh.num_tets()
    << ", \"flipped\": " << model.flipped << "},\n";
  o << "  \"material\": {\"youngs_pa\": " << s.material.youngs_pa << ", \"poisson\": " << s.material.poisson
    << ", \"image\": " << (s.material.image ? "\"" + json_escape(s.material.image->string()) + "\"" : "null")
    << ", \"per_tag\": " << s.material.per_tag.size() << ", \"youngs_ref_pa\": " << model.youngs_ref_pa << "},\n";
  o << "  \"supports\": {\"fixed_nodes\": " << std::count(model.fixed.begin(), model.fixed.end(), 1)
    << ", \"springs\": " << model.springs.size() << "},\n";
  o << "  \"storage\": {\"threshold\": " << s.threshold << ", \"precision\": \""
    << (s.precision == bank::Precision::kFloat32 ? "float32" : "float64") << "\", \"nodes\": \""
    << (s.store_all_nodes ? "all" : "surface") << "\"},\n";
  o << "  \"counts\": {\"dofs\": " << model.num_dofs << ", \"candidates\": " << model.candidates.size()
    << ", \"stored\": " << model.stored.size() << ", \"blocks\": " << r.data.block_node.size()
    << ", \"blocks_unpruned\": " << r.data.num_blocks_unpruned << ", \"factor_nnz\": " << r.factor_nnz
    << ", \"factor_rcond\": " << r.rcond << "},\n";
  o << "  \"pruning_error\": {\"samples\": " << r.error.samples << ", \"disp_max\": " << r.error.disp_max
    << ", \"disp_rms\": " << r.error.disp_rms << ", \"disp_rms_worst\": " << r.error.disp_rms_worst
    << ", \"disp_l2\": " << r.error.disp_l2 << ", \"force_max\": " << r.error.force_max
    << ", \"force_rms\": " << r.error.force_rms << "},\n";
  o << "  \"timing_s\": {\"model\": " << r.timing.model_s << ", \"assembly\": " << r.timing.assembly_s
    << ", \"factor\": " << r.timing.factor_s << ", \"solve\": " << r.timing.solve_s
    << ", \"evaluate\": " << r.timing.evaluate_s << "}\n";
  o << "}\n";
  return o.str();
}

}  // namespace tensorhap::builder
