#include "tensorhap/bridge/bridge.h"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <tensorhap/draw_t.hpp>
#include <tensorhap/load_t.hpp>
#include <tensorhap/surface_patch_t.hpp>
#include <tensorhap/surface_rest_t.hpp>
#include <utility>

#include "tensorhap/rt/safety.h"

namespace tensorhap::bridge {

namespace {

std::int64_t wall_us() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

// Nearest-rank percentile of a sorted vector, in µs.
double pct_us(const std::vector<std::int64_t>& sorted, double p) {
  if (sorted.empty()) return 0;
  const auto i = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(sorted.size())));
  return 1e-3 * static_cast<double>(sorted[std::clamp<std::size_t>(i, 1, sorted.size()) - 1]);
}

}  // namespace

Bridge::Bridge(const BridgeConfig& config, const bank::Bank& bank, lcm::LCM* lcm)
    : config_(config),
      bank_(bank),
      lcm_(lcm),
      patches_(make_patches(bank.nodes(), bank.triangles(), config.patch_limits)),
      deformer_(bank),
      tracker_(patches_, bank.nodes().size(), config.surface_tolerance_m) {
  if (config_.tools.size() > static_cast<std::size_t>(rt::kMaxTools))
    throw std::invalid_argument(std::to_string(config_.tools.size()) + " tools: the daemon renders at most " +
                                std::to_string(rt::kMaxTools));
  for (const Patch& p : patches_)
    if (rest_message_bytes(p.node.size(), p.triangles.size()) > config_.patch_limits.max_bytes)
      throw std::invalid_argument(bank.name() + ": a surface triangle does not fit a patch of " +
                                  std::to_string(config_.patch_limits.max_bytes) + " bytes");
  std::vector<std::uint8_t> on_surface(bank.nodes().size(), 0);
  for (const auto& t : bank.triangles())
    for (std::uint32_t v : t.v) on_surface[v] = 1;
  for (int i = 0; i < 3; ++i) bbox_min_[i] = bbox_max_[i] = 0;
  bool first = true;
  for (std::size_t k = 0; k < on_surface.size(); ++k) {
    if (!on_surface[k]) continue;
    ++num_surface_nodes_;
    for (int i = 0; i < 3; ++i) {
      const double x = bank.nodes()[k].position[i];
      bbox_min_[i] = first ? x : std::min(bbox_min_[i], x);
      bbox_max_[i] = first ? x : std::max(bbox_max_[i], x);
    }
    first = false;
  }
}

Bridge::~Bridge() = default;

std::vector<std::string> Bridge::take_events() { return std::exchange(events_, {}); }

bool Bridge::try_attach(std::int64_t now_ns) {
  next_attach_ns_ = now_ns + static_cast<std::int64_t>(config_.reattach_period_s * 1e9);
  try {
    auto ticks = std::make_unique<rt::TelemetryReader<rt::TickSample>>(config_.telemetry_name);
    auto contacts = std::make_unique<rt::TelemetryReader<rt::ContactSample>>(config_.contacts_name);
    // Both segments come from the same daemon start, or the contact set could belong to another bank or run.
    if (ticks->writer_pid() != contacts->writer_pid())
      throw rt::TelemetryError(config_.contacts_name + ": written by pid " + std::to_string(contacts->writer_pid()) +
                               ", " + config_.telemetry_name + " by " + std::to_string(ticks->writer_pid()));
    // shm_attach accepts a segment its writer has already closed but not yet unlinked (a daemon exiting: it closes
    // the contacts segment, then the ticks segment): attaching to that would announce a load for a dead session.
    if (ticks->writer_gone() || contacts->writer_gone())
      throw rt::TelemetryError(config_.telemetry_name + ": its writer (pid " + std::to_string(ticks->writer_pid()) +
                               ") is closing or gone");
    // Start from the oldest tick still in the ring: the statistics window fills at once.
    ticks->seek_oldest();
    ticks_ = std::move(ticks);
    contacts_ = std::move(contacts);
  } catch (const rt::TelemetryError& e) {
    if (e.what() != last_error_) events_.push_back(std::string("waiting for tensorhapd: ") + e.what());
    last_error_ = e.what();
    return false;
  }
  last_error_.clear();
  generation_ = ticks_->generation();
  ++load_seq_;
  ++stats_.attaches;
  bank_mismatch_ = false;
  window_.clear();
  have_latest_ = false;
  tracker_.reset();
  deformed_ = false;
  events_.push_back("attached to " + config_.telemetry_name + " (generation " + std::to_string(generation_) + ", pid " +
                    std::to_string(ticks_->writer_pid()) + "), load " + std::to_string(load_seq_));
  next_load_ns_ = now_ns;  // a new daemon: viewers need the scene again
  next_draw_ns_ = now_ns;
  return true;
}

void Bridge::detach(const std::string& why) {
  missed_before_ += ticks_->missed();
  ticks_.reset();
  contacts_.reset();
  char every[32];
  std::snprintf(every, sizeof every, "%g", config_.reattach_period_s);
  events_.push_back(why + "; re-attaching every " + every + " s");
}

bool Bridge::step(std::int64_t now_ns) {
  if (ticks_ && (ticks_->writer_gone() || contacts_->writer_gone())) detach("tensorhapd went away or restarted");
  if (!ticks_) {
    if (now_ns < next_attach_ns_ || !try_attach(now_ns)) return false;
  }
  drain();
  if (now_ns >= next_load_ns_) {
    publish_load();
    next_load_ns_ = now_ns + static_cast<std::int64_t>(config_.load_period_s * 1e9);
  }
  if (now_ns >= next_draw_ns_ && have_latest_) {
    publish_draw();
    const auto period = static_cast<std::int64_t>(config_.draw_period_s * 1e9);
    // Fixed cadence without bursts after a stall: the next draw is one period after the later of the two.
    next_draw_ns_ = std::max(next_draw_ns_ + period, now_ns);
  }
  return true;
}

void Bridge::drain() {
  rt::TickSample s;
  bool any = false;
  while (ticks_->next(&s)) {
    window_.push_back({s.t_ns, s.stage_ns[rt::kStageTotal], s.wake_jitter_ns});
    latest_ = s;
    any = true;
    ++stats_.ticks_read;
  }
  // A daemon idle between ticks still has a snapshot (e.g. the first round after attaching to a full ring).
  if (!any && !have_latest_ && ticks_->snapshot(&s)) {
    latest_ = s;
    any = true;
  }
  have_latest_ = have_latest_ || any;
  while (!window_.empty() && window_.front().t_ns <= latest_.t_ns - 1'000'000'000) window_.pop_front();
  stats_.ticks_missed = missed_before_ + ticks_->missed();
}

template <typename Msg>
void Bridge::publish(const char* channel, const Msg& m, ChannelStats* st) {
  const auto bytes = static_cast<std::uint64_t>(m.getEncodedSize());
  lcm_->publish(channel, &m);
  ++st->messages;
  st->bytes += bytes;
  st->max_bytes = std::max(st->max_bytes, bytes);
}

void Bridge::publish_load() {
  tensorhap::load_t l;
  l.utime = wall_us();
  l.generation = static_cast<std::int64_t>(generation_);
  l.load_seq = load_seq_;
  l.scene = config_.scene;
  l.bank_sha256 = config_.bank_sha256;
  l.period_s = config_.period_s;
  for (int i = 0; i < 3; ++i) {
    l.bbox_min[i] = bbox_min_[i];
    l.bbox_max[i] = bbox_max_[i];
  }
  l.num_surface_nodes = static_cast<std::int32_t>(num_surface_nodes_);
  l.num_triangles = static_cast<std::int32_t>(bank_.triangles().size());
  l.num_patches = static_cast<std::int32_t>(patches_.size());
  l.num_tools = static_cast<std::int32_t>(config_.tools.size());
  for (const ToolInfo& t : config_.tools) {
    tensorhap::tool_info_t ti;
    ti.name = t.name;
    ti.shape = t.shape;
    ti.radius_m = t.radius_m;
    ti.length_m = t.length_m;
    for (int i = 0; i < 3; ++i) ti.axis[i] = t.axis[i];
    l.tools.push_back(ti);
  }
  publish(kLoadChannel, l, &stats_.load);

  const auto nodes = bank_.nodes();
  for (std::size_t p = 0; p < patches_.size(); ++p) {
    const Patch& patch = patches_[p];
    tensorhap::surface_rest_t r;
    r.utime = l.utime;
    r.generation = l.generation;
    r.load_seq = load_seq_;
    r.patch = static_cast<std::int32_t>(p);
    r.num_patches = l.num_patches;
    r.num_vertices = static_cast<std::int32_t>(patch.node.size());
    r.node.reserve(patch.node.size());
    r.position.reserve(patch.node.size());
    for (std::uint32_t k : patch.node) {
      r.node.push_back(static_cast<std::int32_t>(k));
      const double* x = nodes[k].position;
      r.position.push_back({static_cast<float>(x[0]), static_cast<float>(x[1]), static_cast<float>(x[2])});
    }
    r.num_triangles = static_cast<std::int32_t>(patch.triangles.size());
    r.triangle.reserve(patch.triangles.size());
    for (const auto& t : patch.triangles) r.triangle.push_back({t[0], t[1], t[2]});
    publish(kRestChannel, r, &stats_.rest);
  }
}

void Bridge::publish_draw() {
  const rt::TickSample& s = latest_;
  rt::ContactSample c;
  const bool have_contacts = contacts_->snapshot(&c);
  if (have_contacts && c.bank_checksum != bank_.header().checksum && !bank_mismatch_) {
    bank_mismatch_ = true;
    events_.push_back("tensorhapd runs another bank than " + bank_.name() + " (checksum " +
                      std::to_string(c.bank_checksum) + "): no deformed surface");
  }
  const bool use_contacts = have_contacts && !bank_mismatch_;
  // The surface only changes when the contact set does (once per daemon tick): a draw faster than the loop (flat
  // out) reuses the last deformation instead of walking the bank's blocks again, which would only compete with the
  // daemon for cache and memory bandwidth.
  const std::uint64_t contacts_tick = use_contacts ? c.tick : ~std::uint64_t{0};
  const bool fresh = !deformed_ || contacts_tick != deformed_tick_;
  if (fresh) {
    if (use_contacts)
      deformer_.compute(c);
    else
      deformer_.compute(rt::ContactSample{});
    deformed_ = true;
    deformed_tick_ = contacts_tick;
  }

  tensorhap::draw_t d;
  d.utime = wall_us();
  d.generation = static_cast<std::int64_t>(generation_);
  d.load_seq = load_seq_;
  d.tick = static_cast<std::int64_t>(s.tick);
  d.t_ns = s.t_ns;
  for (int i = 0; i < 3; ++i) {
    d.x_device_m[i] = s.x_device_m[i];
    d.f_model_N[i] = s.f_model_N[i];
    d.f_out_N[i] = s.f_out_N[i];
    d.f_out_scene_N[i] = 0;
    for (int j = 0; j < 3; ++j) d.f_out_scene_N[i] += config_.R_scene_device[i][j] * s.f_out_N[j];
  }
  d.num_tools = static_cast<std::int32_t>(config_.tools.size());
  for (std::size_t t = 0; t < config_.tools.size(); ++t) {
    d.tip_m.push_back({s.tip_scene_m[t][0], s.tip_scene_m[t][1], s.tip_scene_m[t][2]});
    d.indentation_m.push_back(s.indentation_m[t]);
    d.tool_points.push_back(s.points[t]);
  }
  d.num_contacts = 0;
  if (use_contacts) {
    const auto nodes = bank_.nodes();
    for (int j = 0; j < std::clamp(c.num_nodes, 0, rt::kMaxSlots); ++j) {
      const std::uint32_t k = c.node[j];
      if (k >= nodes.size()) continue;
      const double* u = deformer_.u(k);
      d.contact_node.push_back(static_cast<std::int32_t>(k));
      d.contact_force_N.push_back({static_cast<float>(c.force_N[j][0]), static_cast<float>(c.force_N[j][1]),
                                   static_cast<float>(c.force_N[j][2])});
      d.contact_position_m.push_back({static_cast<float>(nodes[k].position[0] + u[0]),
                                      static_cast<float>(nodes[k].position[1] + u[1]),
                                      static_cast<float>(nodes[k].position[2] + u[2])});
      ++d.num_contacts;
    }
  }
  d.enabled = s.enable;
  d.live = s.live;
  d.rig_ok = s.rig_ok;
  d.faults = static_cast<std::int32_t>(s.faults);
  char buf[256];
  rt::describe(s.faults, buf, sizeof buf);
  d.faults_text = s.faults ? buf : "";
  d.contact_status = static_cast<std::int32_t>(s.contact_status);

  std::vector<std::int64_t> step, jitter;
  step.reserve(window_.size());
  jitter.reserve(window_.size());
  for (const TickStat& w : window_) {
    step.push_back(w.step_ns);
    jitter.push_back(w.jitter_ns);
  }
  std::sort(step.begin(), step.end());
  std::sort(jitter.begin(), jitter.end());
  // Ticks per second over the window (its span, from the first to the last tick's time).
  const double span_s =
      window_.size() > 1 ? 1e-9 * static_cast<double>(window_.back().t_ns - window_.front().t_ns) : 0.0;
  d.rate_hz = span_s > 0 ? static_cast<double>(window_.size() - 1) / span_s : 0.0;
  d.overruns = static_cast<std::int64_t>(s.overruns);
  d.step_p50_us = pct_us(step, 50);
  d.step_p99_us = pct_us(step, 99);
  d.step_p999_us = pct_us(step, 99.9);
  d.step_max_us = step.empty() ? 0 : 1e-3 * static_cast<double>(step.back());
  d.ticks_missed = static_cast<std::int64_t>(stats_.ticks_missed);
  d.jitter_p50_us = pct_us(jitter, 50);
  d.jitter_p99_us = pct_us(jitter, 99);
  d.jitter_max_us = jitter.empty() ? 0 : 1e-3 * static_cast<double>(jitter.back());
  d.skipped_deadlines = static_cast<std::int64_t>(s.skipped_deadlines);
  publish(kDrawChannel, d, &stats_.draw);

  if (!fresh) return;
  for (PatchTracker::Update& up : tracker_.update(deformer_)) {
    tensorhap::surface_patch_t m;
    m.utime = d.utime;
    m.generation = d.generation;
    m.load_seq = load_seq_;
    m.tick = use_contacts ? static_cast<std::int64_t>(c.tick) : d.tick;
    m.patch = static_cast<std::int32_t>(up.patch);
    m.num_vertices = static_cast<std::int32_t>(up.displacement.size() / 3);
    m.displacement.resize(up.displacement.size() / 3);
    for (std::size_t v = 0; v < m.displacement.size(); ++v)
      m.displacement[v].assign(up.displacement.begin() + static_cast<std::ptrdiff_t>(3 * v),
                               up.displacement.begin() + static_cast<std::ptrdiff_t>(3 * v + 3));
    m.max_displacement_m = up.max_displacement_m;
    publish(kSurfaceChannel, m, &stats_.surface);
  }
}

}  // namespace tensorhap::bridge
