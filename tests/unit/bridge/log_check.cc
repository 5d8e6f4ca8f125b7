// bridge_log_check LOG [--min-draws N]: decodes every tensorhap.* message of an lcm-logger file and checks what a
// viewer relies on: all four channels present, every message decodes and is under 64 kB, each load's patches all
// arrive, draws and patches belong to a load that was announced, patch sizes match their rest patch. Prints counts
// and sizes per channel; exit 1 naming the first problem.
// Also: the draws' loop statistics are plausible (rate near the sim rig's 1 kHz, step and jitter not all zero), and
// the session's press shows (contact sets in draws, displaced patches).
#include <lcm/lcm-cpp.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <tensorhap/draw_t.hpp>
#include <tensorhap/load_t.hpp>
#include <tensorhap/surface_patch_t.hpp>
#include <tensorhap/surface_rest_t.hpp>
#include <utility>

namespace {

struct Count {
  long messages = 0, bytes = 0, max_bytes = 0;
};

template <typename Msg>
bool decode(const lcm::LogEvent* e, Msg* m) {
  return m->decode(e->data, 0, e->datalen) == e->datalen;
}

int fail(const std::string& what) {
  std::fprintf(stderr, "bridge_log_check: %s\n", what.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return fail("usage: bridge_log_check LOG [--min-draws N]");
  long min_draws = 1;
  if (argc == 4 && std::strcmp(argv[2], "--min-draws") == 0) min_draws = std::atol(argv[3]);
  lcm::LogFile log(argv[1], "r");
  if (!log.good()) return fail(std::string(argv[1]) + ": cannot open");
  std::map<std::string, Count> counts;
  using Key = std::pair<std::int64_t, std::int32_t>;  // (generation, load_seq)
  std::map<Key, int> num_patches;
  std::map<Key, std::map<int, int>> rest_vertices;  // patch -> vertices
  std::set<std::int64_t> generations;
  long contacts = 0;
  float max_disp = 0;
  double max_rate_hz = 0, max_step_p50_us = 0, max_jitter_p99_us = 0;
  for (const lcm::LogEvent* e = log.readNextEvent(); e; e = log.readNextEvent()) {
    Count& c = counts[e->channel];
    ++c.messages;
    c.bytes += e->datalen;
    c.max_bytes = std::max<long>(c.max_bytes, e->datalen);
    if (e->datalen >= 65536) return fail(e->channel + ": a message of " + std::to_string(e->datalen) + " bytes");
    if (e->channel == "TENSORHAP_LOAD") {
      tensorhap::load_t m;
      if (!decode(e, &m)) return fail("TENSORHAP_LOAD: does not decode");
      num_patches[{m.generation, m.load_seq}] = m.num_patches;
      generations.insert(m.generation);
    } else if (e->channel == "TENSORHAP_SURFACE_REST") {
      tensorhap::surface_rest_t m;
      if (!decode(e, &m)) return fail("TENSORHAP_SURFACE_REST: does not decode");
      const Key k{m.generation, m.load_seq};
      if (!num_patches.count(k)) return fail("TENSORHAP_SURFACE_REST: before its load");
      rest_vertices[k][m.patch] = m.num_vertices;
      for (const auto& t : m.triangle)
        for (std::int32_t v : t)
          if (v < 0 || v >= m.num_vertices) return fail("TENSORHAP_SURFACE_REST: triangle vertex out of range");
    } else if (e->channel == "TENSORHAP_DRAW") {
      tensorhap::draw_t m;
      if (!decode(e, &m)) return fail("TENSORHAP_DRAW: does not decode");
      if (!num_patches.count({m.generation, m.load_seq})) return fail("TENSORHAP_DRAW: for a load never announced");
      contacts += m.num_contacts;
      max_rate_hz = std::max(max_rate_hz, m.rate_hz);
      max_step_p50_us = std::max(max_step_p50_us, m.step_p50_us);
      max_jitter_p99_us = std::max(max_jitter_p99_us, m.jitter_p99_us);
    } else if (e->channel == "TENSORHAP_SURFACE") {
      tensorhap::surface_patch_t m;
      if (!decode(e, &m)) return fail("TENSORHAP_SURFACE: does not decode");
      const auto r = rest_vertices.find({m.generation, m.load_seq});
      if (r == rest_vertices.end() || !r->second.count(m.patch))
        return fail("TENSORHAP_SURFACE: patch " + std::to_string(m.patch) + " before its rest patch");
      if (r->second.at(m.patch) != m.num_vertices) return fail("TENSORHAP_SURFACE: vertex count differs from rest");
      max_disp = std::max(max_disp, m.max_displacement_m);
    }
  }
  for (const auto& [k, n] : num_patches)
    if (static_cast<int>(rest_vertices[k].size()) != n)
      return fail("load " + std::to_string(k.second) + ": " + std::to_string(rest_vertices[k].size()) + " of " +
                  std::to_string(n) + " rest patches");
  for (const char* ch : {"TENSORHAP_LOAD", "TENSORHAP_SURFACE_REST", "TENSORHAP_DRAW", "TENSORHAP_SURFACE"})
    if (counts[ch].messages == 0) return fail(std::string(ch) + ": no message in the log");
  if (counts["TENSORHAP_DRAW"].messages < min_draws)
    return fail("only " + std::to_string(counts["TENSORHAP_DRAW"].messages) + " draws");
  // The statistics come through: the sim rig's loop runs at 1 kHz, its step and wake-up take some time.
  if (max_rate_hz < 500 || max_rate_hz > 1500) return fail("draw rate_hz peaks at " + std::to_string(max_rate_hz));
  if (max_step_p50_us <= 0 || max_jitter_p99_us <= 0) return fail("draw step/jitter percentiles are all zero");
  // The scripted session presses the organ: the daemon's contact set reached the bridge and deformed the surface.
  if (contacts == 0 || max_disp <= 0) return fail("no contact set in any draw, or no patch displaced");
  for (const auto& [ch, c] : counts)
    std::printf("%-24s %6ld messages, %8ld bytes, mean %6ld, max %6ld\n", ch.c_str(), c.messages, c.bytes,
                c.messages ? c.bytes / c.messages : 0, c.max_bytes);
  std::printf("generations %zu, loads %zu, contact entries %ld, largest displacement %.3g mm, rate up to %.0f Hz\n",
              generations.size(), num_patches.size(), contacts, 1e3 * max_disp, max_rate_hz);
  return 0;
}
