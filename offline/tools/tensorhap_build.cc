// tensorhap-build: scene -> tensor bank, and tools to inspect, verify and query banks.
#include <CLI/CLI.hpp>
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/builder/evaluate.h"
#include "tensorhap/mesh/check.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/scene/model.h"
#include "tensorhap/util/error.h"

namespace fs = std::filesystem;
using namespace tensorhap;

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string precision_name(bank::Precision p) { return p == bank::Precision::kFloat32 ? "float32" : "float64"; }

std::string json_str(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    o += c;
  }
  return o + "\"";
}

std::string num(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

Eigen::Vector3d parse_vec3(const std::string& s, const std::string& what) {
  Eigen::Vector3d v;
  std::stringstream ss(s);
  std::string part;
  int i = 0;
  while (std::getline(ss, part, ',')) {
    if (i >= 3) throw InputError(what + " '" + s + "': expected dx,dy,dz");
    try {
      std::size_t used = 0;
      v[i] = std::stod(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw InputError(what + " '" + s + "': '" + part + "' is not a number");
    }
    if (!std::isfinite(v[i])) throw InputError(what + " '" + s + "': not finite");
    ++i;
  }
  if (i != 3) throw InputError(what + " '" + s + "': expected dx,dy,dz (m)");
  return v;
}

// The scene path recorded in a bank's provenance.
std::string provenance_field(std::string_view json, const std::string& object, const std::string& key) {
  const auto o = json.find("\"" + object + "\"");
  if (o == std::string_view::npos) return {};
  const auto k = json.find("\"" + key + "\": \"", o);
  if (k == std::string_view::npos) return {};
  const auto b = k + key.size() + 5;
  const auto e = json.find('"', b);
  return std::string(json.substr(b, e - b));
}

// ---- build ------------------------------------------------------------------------------------------------------
int cmd_build(const std::string& scene_path, std::string out, const std::vector<double>& threshold,
              const std::string& precision, int threads, bool fix_orientation, bool quiet) {
  auto log = [&](const std::string& s) {
    if (!quiet) std::cerr << s << "\n";
  };
  const auto t_all = Clock::now();
  scene::Scene sc = scene::load_scene(scene_path);
  if (!threshold.empty()) sc.threshold = threshold.front();
  if (precision == "float32") sc.precision = bank::Precision::kFloat32;
  if (precision == "float64") sc.precision = bank::Precision::kFloat64;
  if (fix_orientation) sc.fix_orientation = true;
  if (out.empty()) out = (fs::path(scene_path).parent_path() / (sc.name + ".bank")).string();

  auto t0 = Clock::now();
  const scene::Model model = scene::build_model(sc, log);
  const double model_s = since(t0);
  for (const auto& w : model.warnings) std::cerr << "warning: " << w << "\n";

  builder::BuildOptions opt;
  opt.threads = threads;
  opt.progress = !quiet;
  opt.log = log;
  builder::BuildResult r = builder::build_bank(model, opt);
  r.timing.model_s = model_s;
  r.data.provenance = builder::provenance_json(model, r);
  t0 = Clock::now();
  bank::write_bank(out, r.data);
  r.timing.write_s = since(t0);
  const auto file_bytes = fs::file_size(out);

  const auto& t = r.timing;
  const double saved = r.bytes_unpruned ? 100.0 * (1.0 - double(r.bytes_pruned) / double(r.bytes_unpruned)) : 0.0;
  std::printf("bank %s\n", out.c_str());
  std::printf("  scene        %s (%s)\n", sc.name.c_str(), scene_path.c_str());
  std::printf("  mesh         %zu nodes, %zu tets; %d free DOFs; %zu fixed nodes, %zu springs\n",
              model.mesh.num_nodes(), model.mesh.num_tets(), model.num_dofs,
              static_cast<std::size_t>(std::count(model.fixed.begin(), model.fixed.end(), 1)), model.springs.size());
  std::printf("  quality      min dihedral %.1f deg, max aspect %.2f, %zu slivers\n",
              model.check.quality.min_dihedral_deg, model.check.quality.max_aspect_ratio, model.check.quality.slivers);
  std::printf("  candidates   %zu (touchable free surface nodes); stored nodes %zu\n", model.candidates.size(),
              model.stored.size());
  std::printf("  storage      %s, threshold %g x ||C_nn||\n", precision_name(sc.precision).c_str(), sc.threshold);
  std::printf("  blocks       %zu of %llu kept (%.1f%% saved): %s -> %s; file %s\n", r.data.block_node.size(),
              static_cast<unsigned long long>(r.data.num_blocks_unpruned), saved,
              builder::human_bytes(double(r.bytes_unpruned)).c_str(),
              builder::human_bytes(double(r.bytes_pruned)).c_str(), builder::human_bytes(double(file_bytes)).c_str());
  std::printf(
      "  error        on %d sampled contacts (vs unpruned float64, %% of the largest displacement): "
      "displacement max %.3g%%, RMS %.3g%% (worst sample %.3g%%, relative L2 %.3g%%); force max %.3g%%, "
      "RMS %.3g%% (per-node max %.3g%%)\n",
      r.error.samples, 100 * r.error.disp_max, 100 * r.error.disp_rms, 100 * r.error.disp_rms_worst,
      100 * r.error.disp_l2, 100 * r.error.force_max, 100 * r.error.force_rms, 100 * r.error.force_nodes_max);
  if (r.blocks_restored)
    std::printf("  symmetry     %llu candidate-pair blocks kept from their transposes (C_kn = C_nk^T)\n",
                static_cast<unsigned long long>(r.blocks_restored));
  std::printf("  factor       %llu non-zeros in L, rcond estimate %.3g (CHOLMOD; docs/extremes.md)\n",
              static_cast<unsigned long long>(r.factor_nnz), r.rcond);
  std::printf(
      "  time         model %.3f s, assembly %.3f s, factorization %.3f s, solves %.3f s "
      "(CHOLMOD %.2f s + blocks/pruning %.2f s thread time, %d threads), error report %.3f s, write %.3f s; "
      "total %.3f s\n",
      t.model_s, t.assembly_s, t.factor_s, t.solve_s, t.solve_cpu_s, t.prune_cpu_s, threads, t.evaluate_s, t.write_s,
      since(t_all));
  return 0;
}

// ---- sweep ------------------------------------------------------------------------------------------------------
// One threshold-0 build, then every threshold and precision pruned from it: memory vs error without re-solving.
int cmd_sweep(const std::string& scene_path, const std::vector<double>& thresholds, int samples, int threads,
              const std::string& csv_path) {
  scene::Scene sc = scene::load_scene(scene_path);
  sc.threshold = 0;
  sc.precision = bank::Precision::kFloat64;
  if (samples > 0) sc.check_samples = samples;
  const scene::Model model = scene::build_model(sc);
  builder::BuildOptions opt;
  opt.threads = threads;
  const auto t0 = Clock::now();
  const builder::BuildResult full = builder::build_bank(model, opt);
  const double build_s = since(t0);
  const builder::BankRef ref = builder::BankRef::of(full.data);
  const double unpruned64 = double(full.data.num_blocks_unpruned) * (9 * 8 + 4);
  std::printf(
      "sweep %s: %zu candidates x %zu stored nodes, %d sampled contacts (sizes 1/2/5/20), threshold-0 "
      "build %.2f s\n",
      scene_path.c_str(), model.candidates.size(), model.stored.size(), int(full.samples.size()), build_s);
  std::printf("%-10s %-8s %12s %10s %8s %10s %10s %10s %10s %10s %10s\n", "threshold", "precision", "blocks", "memory",
              "saved", "disp_max", "disp_rms", "rms_worst", "disp_l2", "force", "f_nodes");
  std::string csv =
      "threshold,precision,blocks,blocks_unpruned,bytes,saved_vs_float64,disp_max,disp_rms,"
      "disp_rms_worst,disp_l2,force_max,force_rms,force_nodes_max\n";
  for (double t : thresholds) {
    const bank::BankData pruned = builder::prune_bank(full.data, t);
    for (auto prec : {bank::Precision::kFloat64, bank::Precision::kFloat32}) {
      builder::BankRef b = builder::BankRef::of(pruned);
      std::vector<float> f32;
      if (prec == bank::Precision::kFloat32) {
        f32.assign(pruned.blocks.begin(), pruned.blocks.end());
        b.blocks_f64 = {};
        b.blocks_f32 = f32;
      }
      const builder::PruningError e = builder::pruning_error(ref, b, full.samples);
      const double bytes = double(pruned.block_node.size()) * (9 * (prec == bank::Precision::kFloat32 ? 4 : 8) + 4);
      const double saved = 1.0 - bytes / unpruned64;
      std::printf("%-10g %-8s %12zu %10s %7.1f%% %9.3g%% %9.3g%% %9.3g%% %9.3g%% %9.3g%% %9.3g%%\n", t,
                  precision_name(prec).c_str(), pruned.block_node.size(), builder::human_bytes(bytes).c_str(),
                  100 * saved, 100 * e.disp_max, 100 * e.disp_rms, 100 * e.disp_rms_worst, 100 * e.disp_l2,
                  100 * e.force_max, 100 * e.force_nodes_max);
      char line[400];
      std::snprintf(line, sizeof line, "%g,%s,%zu,%llu,%.0f,%.6f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n", t,
                    precision_name(prec).c_str(), pruned.block_node.size(),
                    static_cast<unsigned long long>(full.data.num_blocks_unpruned), bytes, saved, e.disp_max,
                    e.disp_rms, e.disp_rms_worst, e.disp_l2, e.force_max, e.force_rms, e.force_nodes_max);
      csv += line;
    }
  }
  std::printf(
      "(memory = blocks + indices; saved is against the unpruned float64 bank; errors against it, "
      "displacements in units of each contact's largest displacement)\n");
  if (!csv_path.empty()) {
    const std::string tmp = csv_path + ".tmp";
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f || std::fputs(csv.c_str(), f) < 0 || std::fclose(f) != 0) throw InputError(csv_path + ": cannot write");
    fs::rename(tmp, csv_path);
  }
  return 0;
}

// ---- info -------------------------------------------------------------------------------------------------------
int cmd_info(const std::string& path, bool json, bool list_candidates) {
  const bank::Bank b = bank::Bank::open(path, false);
  if (list_candidates) {  // one line per candidate: mesh position, file id, rest position (m), outward normal
    for (const auto& c : b.candidates()) {
      const auto& n = b.nodes()[c.stored_index];
      std::printf("%u %lld %.9g %.9g %.9g %.6f %.6f %.6f\n", n.mesh_index, static_cast<long long>(n.file_id),
                  n.position[0], n.position[1], n.position[2], n.normal[0], n.normal[1], n.normal[2]);
    }
    return 0;
  }
  const auto& h = b.header();
  std::size_t surface = 0, fixed = 0, springs = 0;
  for (const auto& n : b.nodes()) {
    surface += (n.flags & bank::kNodeSurface) != 0;
    fixed += (n.flags & bank::kNodeFixed) != 0;
    springs += (n.flags & bank::kNodeSpring) != 0;
  }
  // Depth of the surface BVH (parents come before their children, so one forward pass).
  std::vector<unsigned> node_depth(b.surface_bvh().size(), 1);
  unsigned depth = 0;
  for (std::size_t i = 0; i < b.surface_bvh().size(); ++i) {
    const auto& n = b.surface_bvh()[i];
    depth = std::max(depth, node_depth[i]);
    if (n.count == 0) node_depth[n.left] = node_depth[n.right] = node_depth[i] + 1;
  }
  if (json) {
    std::printf(
        "{\"file\": %s, \"bytes\": %zu, \"version\": \"%u.%u\", \"precision\": \"%s\", \"threshold\": %s, "
        "\"mesh_nodes\": %llu, \"mesh_tets\": %llu, \"stored\": %llu, \"triangles\": %llu, \"candidates\": %llu, "
        "\"blocks\": %llu, \"blocks_unpruned\": %llu, \"bvh_nodes\": %llu, \"bvh_depth\": %u, \"provenance\": %.*s}\n",
        json_str(path).c_str(), b.file_bytes(), h.version_major, h.version_minor, precision_name(b.precision()).c_str(),
        num(h.threshold).c_str(), static_cast<unsigned long long>(h.num_mesh_nodes),
        static_cast<unsigned long long>(h.num_mesh_tets), static_cast<unsigned long long>(h.num_stored),
        static_cast<unsigned long long>(h.num_triangles), static_cast<unsigned long long>(h.num_candidates),
        static_cast<unsigned long long>(h.num_blocks), static_cast<unsigned long long>(h.num_blocks_unpruned),
        static_cast<unsigned long long>(h.num_bvh_nodes), depth, static_cast<int>(b.provenance().size()),
        b.provenance().data());
    return 0;
  }
  std::printf("bank %s: %s, format %u.%u, checksum ok\n", path.c_str(),
              builder::human_bytes(double(b.file_bytes())).c_str(), h.version_major, h.version_minor);
  std::printf("  mesh         %llu nodes, %llu tets, size %.4g m\n", static_cast<unsigned long long>(h.num_mesh_nodes),
              static_cast<unsigned long long>(h.num_mesh_tets), h.length_scale_m);
  std::printf("  stored nodes %llu (%zu surface, %zu fixed, %zu with springs); %llu surface triangles\n",
              static_cast<unsigned long long>(h.num_stored), surface, fixed, springs,
              static_cast<unsigned long long>(h.num_triangles));
  std::printf("  surface bvh  %llu nodes, depth %u (leaves of <= %u triangles)\n",
              static_cast<unsigned long long>(h.num_bvh_nodes), depth, bank::kBvhLeafMaxTriangles);
  std::printf("  candidates   %llu\n", static_cast<unsigned long long>(h.num_candidates));
  std::printf("  blocks       %llu kept of %llu (%.1f%% pruned at threshold %g), %s\n",
              static_cast<unsigned long long>(h.num_blocks), static_cast<unsigned long long>(h.num_blocks_unpruned),
              h.num_blocks_unpruned ? 100.0 * (1.0 - double(h.num_blocks) / double(h.num_blocks_unpruned)) : 0.0,
              h.threshold, precision_name(b.precision()).c_str());
  std::printf("  provenance   %.*s", static_cast<int>(b.provenance().size()), b.provenance().data());
  return 0;
}

// ---- check ------------------------------------------------------------------------------------------------------
int cmd_check(const std::string& path, std::string scene_path, int samples, const std::vector<int>& sizes,
              std::uint64_t seed, double tolerance, bool json) {
  const bank::Bank b = bank::Bank::open(path, false);
  if (scene_path.empty()) scene_path = provenance_field(b.provenance(), "scene", "path");
  if (scene_path.empty()) throw InputError(path + ": the bank names no scene; pass --scene");
  const scene::Scene sc = scene::load_scene(scene_path);
  const scene::Model model = scene::build_model(sc);
  const std::string want_hash = provenance_field(b.provenance(), "mesh", "sha256");
  if (!want_hash.empty() && want_hash != model.mesh_sha256)
    throw InputError(path + ": built from another mesh than " + sc.mesh_file.string() + " (sha256 differs)");
  if (b.nodes().size() != model.stored.size())
    throw InputError(path + ": the scene " + scene_path + " stores " + std::to_string(model.stored.size()) +
                     " nodes, the bank " + std::to_string(b.nodes().size()) + ": not the same scene");
  const builder::BankRef ref = builder::BankRef::of(b);
  const builder::DirectSolver direct(model);
  const auto sets = builder::sample_contacts(model, samples, seed, sizes);
  double worst_u = 0, worst_f = 0, worst_rms = 0;
  std::string rows;
  for (const auto& s : sets) {
    const builder::Response got = builder::bank_response(ref, s, true);
    const builder::Response want = direct.solve(s, model.stored);
    const builder::ResponseError e = builder::compare(got, want);
    worst_u = std::max(worst_u, e.disp_max);
    worst_rms = std::max(worst_rms, e.disp_rms);
    worst_f = std::max(worst_f, e.force);
    char line[200];
    std::snprintf(line, sizeof line, "  %2zu contact node(s) at node %u: displacement max %.3e, RMS %.3e; force %.3e\n",
                  s.nodes.size(), s.nodes.front(), e.disp_max, e.disp_rms, e.force);
    rows += line;
  }
  const bool pass = tolerance <= 0 || (worst_u <= tolerance && worst_f <= tolerance);
  if (json) {
    std::printf(
        "{\"bank\": %s, \"samples\": %zu, \"disp_max_rel\": %s, \"disp_rms_rel\": %s, \"force_max_rel\": %s, "
        "\"tolerance\": %s, \"pass\": %s}\n",
        json_str(path).c_str(), sets.size(), num(worst_u).c_str(), num(worst_rms).c_str(), num(worst_f).c_str(),
        num(tolerance).c_str(), pass ? "true" : "false");
  } else {
    std::printf("check %s against a direct sparse solve of the full system (%zu sampled contacts):\n%s", path.c_str(),
                sets.size(), rows.c_str());
    std::printf("max relative error: displacement %.3e, force %.3e%s\n", worst_u, worst_f,
                tolerance > 0 ? (pass ? " (within tolerance)" : " (EXCEEDS tolerance)") : "");
  }
  return pass ? 0 : 1;
}

// ---- query ------------------------------------------------------------------------------------------------------
int cmd_query(const std::string& path, const std::vector<std::uint32_t>& nodes, const std::vector<std::string>& disps,
              const std::vector<std::uint32_t>& show, bool show_all) {
  if (nodes.empty()) throw InputError("query: give at least one --node N --disp dx,dy,dz");
  if (nodes.size() != disps.size())
    throw InputError("query: each --node needs its --disp (" + std::to_string(nodes.size()) + " nodes, " +
                     std::to_string(disps.size()) + " displacements)");
  const bank::Bank b = bank::Bank::open(path, false);
  const builder::BankRef ref = builder::BankRef::of(b);
  builder::ContactSet s;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (ref.candidate_of_mesh_node(nodes[i]) < 0)
      throw InputError(path + ": node " + std::to_string(nodes[i]) +
                       " is not a contact candidate of this bank (interior, fixed, or outside the touchable region)");
    if (std::count(nodes.begin(), nodes.end(), nodes[i]) > 1)
      throw InputError("query: node " + std::to_string(nodes[i]) + " is given twice");
    s.nodes.push_back(nodes[i]);
    s.disp_m.push_back(parse_vec3(disps[i], "--disp"));
  }
  const bool want_disp = show_all || !show.empty();
  const builder::Response r = builder::bank_response(ref, s, want_disp);
  for (const auto& w : r.warnings) std::fprintf(stderr, "%s: warning: %s\n", path.c_str(), w.c_str());
  Eigen::Vector3d total = Eigen::Vector3d::Zero();
  for (const auto& f : r.force_n) total += f;
  auto vec = [](const Eigen::Vector3d& v) { return "[" + num(v.x()) + ", " + num(v.y()) + ", " + num(v.z()) + "]"; };
  auto stored_of = [&](std::uint32_t mesh_node) -> std::int64_t {
    const auto ns = b.nodes();
    const auto it = std::lower_bound(ns.begin(), ns.end(), mesh_node,
                                     [](const bank::StoredNode& n, std::uint32_t v) { return n.mesh_index < v; });
    return it != ns.end() && it->mesh_index == mesh_node ? it - ns.begin() : -1;
  };
  std::string out = "{\n  \"bank\": " + json_str(path) + ",\n  \"contacts\": [\n";
  for (std::size_t i = 0; i < s.nodes.size(); ++i) {
    const auto k = static_cast<std::size_t>(stored_of(s.nodes[i]));
    out += "    {\"node\": " + std::to_string(s.nodes[i]) + ", \"file_id\": " + std::to_string(b.nodes()[k].file_id) +
           ", \"disp_m\": " + vec(s.disp_m[i]) + ", \"force_n\": " + vec(r.force_n[i]) + "}" +
           (i + 1 < s.nodes.size() ? ",\n" : "\n");
  }
  // The tool feels the opposite of what it pushes the tissue with.
  out += "  ],\n  \"force_on_tissue_n\": " + vec(total) + ",\n  \"reaction_on_tool_n\": " + vec(-total);
  if (want_disp) {
    std::vector<std::size_t> ks;
    if (show_all) {
      for (std::size_t k = 0; k < b.nodes().size(); ++k) ks.push_back(k);
    } else {
      for (auto m : show) {
        const std::int64_t k = stored_of(m);
        if (k < 0) throw InputError(path + ": node " + std::to_string(m) + " is not stored in this bank");
        ks.push_back(static_cast<std::size_t>(k));
      }
    }
    out += ",\n  \"displacements\": [\n";
    for (std::size_t i = 0; i < ks.size(); ++i) {
      const auto& n = b.nodes()[ks[i]];
      out += "    {\"node\": " + std::to_string(n.mesh_index) + ", \"file_id\": " + std::to_string(n.file_id) +
             ", \"disp_m\": " + vec(r.disp_m[ks[i]]) + "}" + (i + 1 < ks.size() ? ",\n" : "\n");
    }
    out += "  ]";
  }
  out += "\n}\n";
  std::fputs(out.c_str(), stdout);
  return 0;
}

// ---- mesh -------------------------------------------------------------------------------------------------------
int cmd_mesh(const std::string& path, bool fix) {
  mesh::Mesh m = mesh::read_mesh(path);
  mesh::CheckReport r = mesh::check_mesh(m);
  std::size_t flipped = 0;
  if (fix && r.inverted) {
    flipped = mesh::fix_orientation(m);
    r = mesh::check_mesh(m);
  }
  const auto& q = r.quality;
  std::printf("mesh %s (%s): %zu nodes, %zu tets, %zu tagged triangles\n", path.c_str(), m.format.c_str(),
              m.num_nodes(), m.num_tets(), m.triangles.size());
  if (flipped) std::printf("  flipped %zu inverted tets\n", flipped);
  std::printf("  volume %.6g (file units^3), tet volume %.3g .. %.3g, edges %.3g .. %.3g\n", q.total_volume,
              q.min_volume, q.max_volume, q.min_edge, q.max_edge);
  std::printf("  dihedral angles %.2f .. %.2f deg, aspect ratio max %.2f mean %.2f, %zu slivers\n", q.min_dihedral_deg,
              q.max_dihedral_deg, q.max_aspect_ratio, q.mean_aspect_ratio, q.slivers);
  for (const auto& w : r.warnings) std::printf("  warning: %s\n", w.c_str());
  for (const auto& e : r.errors) std::printf("  error: %s\n", e.c_str());
  std::printf("%s\n", r.ok() ? "ok" : "NOT usable as it is");
  return r.ok() ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tensorhap-build " TENSORHAP_VERSION ": precompute the tensor bank of a scene, inspect and verify it"};
  app.require_subcommand(1);
  app.set_version_flag("--version", TENSORHAP_VERSION);

  std::string scene_path, out, precision, bank_path;
  std::vector<double> threshold;
  int threads = 2;
  bool fix = false, quiet = false, json = false, show_all = false;
  auto* build =
      app.add_subcommand("build", "build the bank of a scene (progress and timing on stderr, report on stdout)");
  build->add_option("scene", scene_path, "scene file (TOML)")->required()->check(CLI::ExistingFile);
  build->add_option("-o,--output", out, "bank file to write (default: <scene dir>/<scene name>.bank)");
  build->add_option("--threshold", threshold, "override storage.threshold (relative to ||C_nn||)")->expected(1);
  build->add_option("--precision", precision, "override storage.precision")
      ->check(CLI::IsMember({"float32", "float64"}));
  build->add_option("--threads", threads, "solver threads")->check(CLI::Range(1, 64));
  build->add_flag("--fix-orientation", fix, "flip inverted tets (mesh.fix_orientation)");
  build->add_flag("-q,--quiet", quiet, "no progress output");

  std::vector<double> sweep_t = {0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 2e-2, 3e-2, 1e-1};
  std::string csv_path;
  int sweep_samples = 0;
  auto* sweep = app.add_subcommand("sweep", "memory and error vs pruning threshold and precision, from one build");
  sweep->add_option("scene", scene_path, "scene file (TOML)")->required()->check(CLI::ExistingFile);
  sweep->add_option("--thresholds", sweep_t, "thresholds to try")->delimiter(',');
  sweep->add_option("--samples", sweep_samples, "sampled contacts (default: the scene's check.samples)");
  sweep->add_option("--threads", threads, "solver threads")->check(CLI::Range(1, 64));
  sweep->add_option("--csv", csv_path, "also write the table as CSV");

  auto* info = app.add_subcommand("info", "describe what a bank holds");
  info->add_option("bank", bank_path, "bank file")->required();
  info->add_flag("--json", json, "JSON on stdout");
  bool list_candidates = false;
  info->add_flag("--candidates", list_candidates,
                 "list the contact candidates: node, file id, x y z (m), outward normal");

  int samples = 8;
  std::vector<int> sizes = {1, 2, 5, 20};
  std::uint64_t seed = 7;
  double tolerance = 0;
  auto* check = app.add_subcommand("check", "compare a bank against a direct sparse solve of the full system");
  check->add_option("bank", bank_path, "bank file")->required();
  check->add_option("--scene", scene_path, "scene file (default: the one recorded in the bank)");
  check->add_option("--samples", samples, "sampled contacts")->check(CLI::Range(1, 10000));
  check->add_option("--sizes", sizes, "contact-set sizes to cycle through")->delimiter(',');
  check->add_option("--seed", seed, "random seed for the samples");
  check->add_option("--tolerance", tolerance, "exit 1 if a max relative error exceeds this");
  check->add_flag("--json", json, "JSON on stdout");

  std::vector<std::uint32_t> q_nodes, q_show;
  std::vector<std::string> q_disp;
  auto* query = app.add_subcommand("query", "reaction force (and displacements) for imposed displacements, JSON");
  query->add_option("bank", bank_path, "bank file")->required();
  query->add_option("--node", q_nodes, "contact node (0-based position in the mesh file), repeatable");
  query->add_option("--disp", q_disp, "imposed displacement dx,dy,dz in m, one per --node");
  query->add_option("--show", q_show, "print the displacement of this stored node, repeatable");
  query->add_flag("--show-all", show_all, "print the displacement of every stored node");

  std::string mesh_path;
  auto* meshc = app.add_subcommand("mesh", "read a mesh and print its checks and quality statistics");
  meshc->add_option("file", mesh_path, "mesh file")->required();
  meshc->add_flag("--fix-orientation", fix, "flip inverted tets before checking");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (*build) return cmd_build(scene_path, out, threshold, precision, threads, fix, quiet);
    if (*sweep) return cmd_sweep(scene_path, sweep_t, sweep_samples, threads, csv_path);
    if (*info) return cmd_info(bank_path, json, list_candidates);
    if (*check) return cmd_check(bank_path, scene_path, samples, sizes, seed, tolerance, json);
    if (*query) return cmd_query(bank_path, q_nodes, q_disp, q_show, show_all);
    if (*meshc) return cmd_mesh(mesh_path, fix);
  } catch (const InputError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  } catch (const bank::FormatError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 3;
  }
  return 0;
}
