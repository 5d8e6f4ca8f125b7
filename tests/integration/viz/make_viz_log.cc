// tensorhap-viz-mklog: writes a realistic LCM log of the four tensorhap channels for tensorhap-viz's tests, from a
// real bank (by default the bundled liver's, built in-process): a 5 mm probe presses the top of the organ with a
// minimum-jerk force profile, from 0 up to the force that indents the pressed node by --indent-mm (the soft SOFA
// liver takes about 0.04 N for 8 mm) and back, and the surface deforms by the bank's single-contact formula
// u_k = C_kn f_n, as tensorhapd's would. Timing is the bridge's: load_t + rest patches at start and every 2 s, draw_t
// and the changed surface patches at 60 Hz. Optionally a fault is latched near the end.
//
//   tensorhap-viz-mklog --out viz.lcm [--bank FILE | --scene config/scenes/liver.toml] [--duration 10]
//                       [--indent-mm 8] [--patches 4] [--fault-at S]
//   tensorhap-viz-mklog --publish udpm://... [same options]   # live, at the real pace, utime = the wall clock
//
// A log file is deterministic (no clock, no randomness): the same arguments give the same file. --publish is the
// end-to-end latency source: every draw_t.utime is the wall clock when it is published.
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <lcm/lcm-cpp.hpp>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/builder.h"
#include "tensorhap/draw_t.hpp"
#include "tensorhap/load_t.hpp"
#include "tensorhap/scene/model.h"
#include "tensorhap/scene/scene.h"
#include "tensorhap/surface_patch_t.hpp"
#include "tensorhap/surface_rest_t.hpp"

using namespace tensorhap;

namespace {

constexpr std::int64_t kStartUtime = 1'780'000'000'000'000;  // a fixed epoch: the log is reproducible
// Above 2^53 on purpose: the gateway must carry it to the page exactly (as a string).
constexpr std::int64_t kGeneration = 0x7a3b1c2d00000001;
constexpr double kToolRadius_m = 0.005;

double min_jerk(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}

// The press: up over [1, 3.5] s, held, down over [6.5, 8.5] s (scaled to the duration).
double force_profile(double t_s, double duration_s, double peak_N) {
  const double k = duration_s / 10.0;
  if (t_s < 6.5 * k) return peak_N * min_jerk((t_s - 1.0 * k) / (2.5 * k));
  return peak_N * (1 - min_jerk((t_s - 6.5 * k) / (2.0 * k)));
}

struct Patch {
  std::vector<std::uint32_t> node;               // stored-node indices
  std::vector<std::array<std::int32_t, 3>> tri;  // local indices
};

std::int64_t wall_utime() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

// Where the messages go: a log file, or (with --publish) an LCM URL at the real pace.
struct Out {
  lcm::LogFile* log = nullptr;
  lcm::LCM* lcm = nullptr;
};

template <class Msg>
void write(Out& out, const std::string& channel, const Msg& msg, std::int64_t utime) {
  std::vector<std::uint8_t> buf(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(buf.data(), 0, static_cast<int>(buf.size()));
  if (buf.size() > 64000) throw std::runtime_error(channel + ": message over 64 kB (LCM 1.3.1 fragments it)");
  if (out.lcm != nullptr) {
    if (out.lcm->publish(channel, buf.data(), static_cast<unsigned>(buf.size())) != 0)
      throw std::runtime_error(channel + ": publish failed");
    return;
  }
  lcm::LogFile& log = *out.log;
  lcm::LogEvent ev{};
  ev.timestamp = utime;
  ev.channel = channel;
  ev.datalen = static_cast<std::int32_t>(buf.size());
  ev.data = buf.data();
  if (log.writeEvent(&ev) != 0) throw std::runtime_error("cannot write the log");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tensorhap-viz-mklog: a realistic tensorhap LCM log for tensorhap-viz's tests"};
  std::string out, publish_url, bank_path;
  std::string scene_path = std::string(TENSORHAP_SOURCE_DIR) + "/config/scenes/liver.toml";
  double duration_s = 10, indent_mm = 8, fault_at_s = -1;
  int num_patches = 4;
  auto* out_opt = app.add_option("--out", out, "log file to write");
  app.add_option("--publish", publish_url, "publish live on this LCM URL instead (utime = wall clock)")
      ->excludes(out_opt);
  app.add_option("--bank", bank_path, "an existing bank (default: build --scene's in-process)");
  app.add_option("--scene", scene_path, "scene to build the bank of")->capture_default_str();
  app.add_option("--duration", duration_s, "seconds")->check(CLI::Range(1.0, 600.0));
  app.add_option("--indent-mm", indent_mm, "peak indentation of the pressed node, mm")->check(CLI::Range(0.0, 30.0));
  app.add_option("--patches", num_patches, "surface patches")->check(CLI::Range(1, 64));
  app.add_option("--fault-at", fault_at_s, "latch a fault at this time, s (default none)");
  CLI11_PARSE(app, argc, argv);

  try {
    std::filesystem::path tmp;
    if (bank_path.empty()) {
      const scene::Model model = scene::build_model(scene::load_scene(scene_path));
      const builder::BuildResult built = builder::build_bank(model, builder::BuildOptions{});
      tmp = std::filesystem::temp_directory_path() / ("viz_mklog_" + std::to_string(::getpid()) + ".bank");
      bank::write_bank(tmp, built.data);
      bank_path = tmp.string();
    }
    const bank::Bank bank = bank::Bank::open(bank_path);
    if (!tmp.empty()) std::filesystem::remove(tmp);
    const auto nodes = bank.nodes();
    const auto tris = bank.triangles();

    // The pressed node: the candidate whose outward normal is closest to straight up (+z, the scene's up).
    std::int64_t cand = -1;
    double best = -2;
    for (std::size_t c = 0; c < bank.candidates().size(); ++c) {
      const auto& n = nodes[bank.candidates()[c].stored_index];
      if (n.normal[2] > best) best = n.normal[2], cand = static_cast<std::int64_t>(c);
    }
    if (cand < 0) throw std::runtime_error(bank_path + ": no contact candidate");
    const std::uint32_t pressed = bank.candidates()[static_cast<std::size_t>(cand)].stored_index;
    const double* nrm = nodes[pressed].normal;

    // Patches: the triangles in BVH order, cut into equal runs (spatially coherent), each with its own vertices.
    std::vector<Patch> patches(static_cast<std::size_t>(num_patches));
    const std::size_t per = (tris.size() + patches.size() - 1) / patches.size();
    for (std::size_t p = 0; p < patches.size(); ++p) {
      std::map<std::uint32_t, std::int32_t> local;
      for (std::size_t t = p * per; t < std::min(tris.size(), (p + 1) * per); ++t) {
        std::array<std::int32_t, 3> lt{};
        for (int k = 0; k < 3; ++k) {
          const auto [it, added] = local.try_emplace(tris[t].v[k], static_cast<std::int32_t>(patches[p].node.size()));
          if (added) patches[p].node.push_back(tris[t].v[k]);
          lt[static_cast<std::size_t>(k)] = it->second;
        }
        patches[p].tri.push_back(lt);
      }
    }

    // Unit-force displacement of every stored node for a unit force along -normal at the pressed node: T_k n.
    std::vector<std::array<double, 3>> unit_disp(nodes.size(), {0, 0, 0});
    for (std::size_t k = 0; k < nodes.size(); ++k) {
      const std::int64_t b = bank.find_block(static_cast<std::uint32_t>(cand), static_cast<std::uint32_t>(k));
      if (b < 0) continue;
      double c[9];
      bank.block(static_cast<std::uint64_t>(b), c);
      for (int r = 0; r < 3; ++r)
        unit_disp[k][r] = -(c[3 * r] * nrm[0] + c[3 * r + 1] * nrm[1] + c[3 * r + 2] * nrm[2]);
    }

    const auto& un = unit_disp[pressed];
    const double compliance_m_per_N = std::sqrt(un[0] * un[0] + un[1] * un[1] + un[2] * un[2]);
    if (!(compliance_m_per_N > 0)) throw std::runtime_error("the pressed node does not move under a force");
    const double peak_N = indent_mm * 1e-3 / compliance_m_per_N;

    double bmin[3] = {1e9, 1e9, 1e9}, bmax[3] = {-1e9, -1e9, -1e9};
    for (const auto& t : tris)
      for (const auto v : t.v)
        for (int k = 0; k < 3; ++k) {
          bmin[k] = std::min(bmin[k], nodes[v].position[k]);
          bmax[k] = std::max(bmax[k], nodes[v].position[k]);
        }

    if (out.empty() == publish_url.empty()) throw std::runtime_error("give one of --out FILE or --publish URL");
    std::unique_ptr<lcm::LogFile> logfile;
    std::unique_ptr<lcm::LCM> lcm;
    Out log;
    std::int64_t start_utime = kStartUtime;
    if (!out.empty()) {
      logfile = std::make_unique<lcm::LogFile>(out, "w");
      if (!logfile->good()) throw std::runtime_error(out + ": cannot open for writing");
      log.log = logfile.get();
    } else {
      lcm = std::make_unique<lcm::LCM>(publish_url);
      if (!lcm->good()) throw std::runtime_error("cannot open LCM URL " + publish_url);
      log.lcm = lcm.get();
      start_utime = wall_utime() + 100'000;
    }

    tensorhap::load_t load{};
    load.generation = kGeneration;
    load.load_seq = 1;
    load.scene = std::filesystem::path(scene_path).filename().string();
    load.bank_sha256 = std::string(64, '0');
    load.period_s = 0.001;
    std::copy(bmin, bmin + 3, load.bbox_min);
    std::copy(bmax, bmax + 3, load.bbox_max);
    load.num_surface_nodes = 0;
    for (const auto& n : nodes) load.num_surface_nodes += (n.flags & bank::kNodeSurface) ? 1 : 0;
    load.num_triangles = static_cast<std::int32_t>(tris.size());
    load.num_patches = num_patches;
    load.num_tools = 1;
    load.tools.push_back({"probe", "sphere", kToolRadius_m, 0.0, {0.0, 0.0, 1.0}});

    const auto write_load = [&](std::int64_t utime) {
      load.utime = utime;
      write(log, "TENSORHAP_LOAD", load, utime);
      for (std::size_t p = 0; p < patches.size(); ++p) {
        tensorhap::surface_rest_t r{};
        r.utime = utime;
        r.generation = kGeneration;
        r.load_seq = load.load_seq;
        r.patch = static_cast<std::int32_t>(p);
        r.num_patches = num_patches;
        r.num_vertices = static_cast<std::int32_t>(patches[p].node.size());
        for (const auto n : patches[p].node) {
          r.node.push_back(static_cast<std::int32_t>(n));
          r.position.push_back({static_cast<float>(nodes[n].position[0]), static_cast<float>(nodes[n].position[1]),
                                static_cast<float>(nodes[n].position[2])});
        }
        r.num_triangles = static_cast<std::int32_t>(patches[p].tri.size());
        for (const auto& t : patches[p].tri) r.triangle.push_back({t[0], t[1], t[2]});
        write(log, "TENSORHAP_SURFACE_REST", r, utime + 1 + static_cast<std::int64_t>(p));
      }
    };

    const int frames = static_cast<int>(std::lround(duration_s * 60));
    std::vector<double> last_force(patches.size(), -1);
    std::int64_t overruns = 0;
    for (int i = 0; i < frames; ++i) {
      const double t_s = i / 60.0;
      const std::int64_t tick = std::llround(t_s * 1000);
      const std::int64_t utime = start_utime + std::llround(t_s * 1e6);
      if (log.lcm != nullptr) {  // live: wait for the frame's wall-clock time
        for (std::int64_t now = wall_utime(); now < utime; now = wall_utime())
          ::usleep(static_cast<unsigned>(std::min<std::int64_t>(utime - now, 100'000)));
      }
      if (i % 120 == 0) write_load(utime);  // every 2 s, as the bridge's load_period
      const double F = force_profile(t_s, duration_s, peak_N);
      const bool faulted = fault_at_s >= 0 && t_s >= fault_at_s;
      const double f_hand = faulted ? 0.0 : F;  // a latched fault commands zero force

      tensorhap::draw_t d{};
      d.utime = log.lcm != nullptr ? wall_utime() : utime + 200;
      d.generation = kGeneration;
      d.load_seq = load.load_seq;
      d.tick = tick;
      d.t_ns = 5'000'000'000 + tick * 1'000'000;
      const auto& pn = nodes[pressed];
      const auto& u = unit_disp[pressed];
      double tip[3];
      for (int k = 0; k < 3; ++k) tip[k] = pn.position[k] + F * u[k] + kToolRadius_m * nrm[k];
      for (int k = 0; k < 3; ++k) {
        d.x_device_m[k] = tip[k];
        d.f_model_N[k] = F * nrm[k];  // the organ pushes the probe back along its normal
        d.f_out_N[k] = f_hand * nrm[k];
        d.f_out_scene_N[k] = d.f_out_N[k];  // this log's device frame is the scene frame
      }
      d.num_tools = 1;
      d.tip_m.push_back({tip[0], tip[1], tip[2]});
      d.indentation_m.push_back(F * std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]));
      d.tool_points.push_back(F > 1e-6 ? 1 : 0);
      if (F > 1e-6) {
        d.num_contacts = 1;
        d.contact_node.push_back(static_cast<std::int32_t>(pressed));
        d.contact_force_N.push_back(
            {static_cast<float>(-F * nrm[0]), static_cast<float>(-F * nrm[1]), static_cast<float>(-F * nrm[2])});
        d.contact_position_m.push_back({static_cast<float>(pn.position[0] + F * u[0]),
                                        static_cast<float>(pn.position[1] + F * u[1]),
                                        static_cast<float>(pn.position[2] + F * u[2])});
      }
      d.enabled = !faulted;
      d.live = true;
      d.rig_ok = true;
      d.faults = faulted ? (1 << 2) : 0;  // rt::Fault::kWorkspace
      d.faults_text = faulted ? "workspace: handle outside the workspace box" : "";
      d.contact_status = 0;
      if (i % 97 == 50) ++overruns;  // a rare overrun, like a busy VM
      d.rate_hz = 1000.0 - (i % 7 == 0 ? 1 : 0);
      d.overruns = overruns;
      d.step_p50_us = 11.5 + 0.5 * std::sin(t_s);
      d.step_p99_us = 24.0 + 3 * F;
      d.step_p999_us = 38.0 + 5 * F;
      d.step_max_us = 61.0 + 8 * F;
      d.ticks_missed = 0;
      write(log, "TENSORHAP_DRAW", d, d.utime);

      // The surface patches whose displacement changed (all of them move together with F here).
      for (std::size_t p = 0; p < patches.size(); ++p) {
        if (std::abs(F - last_force[p]) < 1e-9) continue;
        last_force[p] = F;
        tensorhap::surface_patch_t sp{};
        sp.utime = utime + 300;
        sp.generation = kGeneration;
        sp.load_seq = load.load_seq;
        sp.tick = tick;
        sp.patch = static_cast<std::int32_t>(p);
        sp.num_vertices = static_cast<std::int32_t>(patches[p].node.size());
        float mx = 0;
        for (const auto n : patches[p].node) {
          const auto& u_n = unit_disp[n];
          const std::vector<float> v{static_cast<float>(F * u_n[0]), static_cast<float>(F * u_n[1]),
                                     static_cast<float>(F * u_n[2])};
          mx = std::max(mx, std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
          sp.displacement.push_back(v);
        }
        sp.max_displacement_m = mx;
        write(log, "TENSORHAP_SURFACE", sp, sp.utime);
      }
    }
    std::printf("%s: %d draws over %.1f s, %zu surface nodes in %d patches, stored node %u pressed %.1f mm by %.4f N\n",
                out.empty() ? publish_url.c_str() : out.c_str(), frames, duration_s,
                static_cast<std::size_t>(load.num_surface_nodes), num_patches, pressed, indent_mm, peak_N);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-viz-mklog: %s\n", e.what());
    return 1;
  }
}
