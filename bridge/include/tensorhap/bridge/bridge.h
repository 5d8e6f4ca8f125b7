// tensorhap-bridge's core: follows tensorhapd's telemetry (read-only shared memory) and publishes the tensorhap.*
// LCM messages of msg/ (msg/README.md, docs/bridge.md). It is only ever a reader: it never blocks, slows or writes to
// the daemon; when the daemon goes away or restarts it keeps running and re-attaches.
//
// Not RT: everything here allocates, may make system calls, and runs in its own process. step() does one round
// (attach if needed, drain the tick ring, publish what is due) and never sleeps; the caller paces it.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "tensorhap/bank/bank.h"
#include "tensorhap/bridge/patches.h"
#include "tensorhap/bridge/surface.h"
#include "tensorhap/rt/controller.h"
#include "tensorhap/rt/telemetry.h"

namespace tensorhap::bridge {

inline constexpr const char* kLoadChannel = "TENSORHAP_LOAD";
inline constexpr const char* kRestChannel = "TENSORHAP_SURFACE_REST";
inline constexpr const char* kDrawChannel = "TENSORHAP_DRAW";
inline constexpr const char* kSurfaceChannel = "TENSORHAP_SURFACE";

struct ToolInfo {
  std::string name;
  std::string shape;  ///< "sphere" or "capsule"
  double radius_m = 0;
  double length_m = 0;
  double axis[3] = {0, 0, 1};  ///< capsule: unit direction from the tip up the shaft, scene frame
};

struct BridgeConfig {
  std::string telemetry_name = "/tensorhap.telemetry";  ///< the daemon's TickSample segment
  std::string contacts_name = "/tensorhap.telemetry.contacts";
  std::string scene;        ///< for load_t.scene
  std::string bank_sha256;  ///< for load_t.bank_sha256
  double period_s = 1e-3;   ///< the loop period
  /// Scene frame from device frame (the rig's [device.mount] rotation), for draw_t.f_out_scene_N. Row-major.
  double R_scene_device[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  std::vector<ToolInfo> tools;
  double draw_period_s = 1.0 / 60;  ///< 0: a draw every step() (flat out)
  double load_period_s = 2.0;
  double reattach_period_s = 0.2;
  /// A patch is resent when a vertex moved more than this since it was last sent. 50 µm is a third of a pixel for
  /// a 15 cm organ across 1000 pixels: below it a viewer could not see the difference.
  double surface_tolerance_m = 5e-5;
  PatchLimits patch_limits;
};

/// Per channel: messages and bytes published (encoded payload), and the largest message.
struct ChannelStats {
  std::uint64_t messages = 0, bytes = 0, max_bytes = 0;
};
struct BridgeStats {
  ChannelStats load, rest, draw, surface;
  std::uint64_t attaches = 0;  ///< successful attaches (1 + re-attaches)
  std::uint64_t ticks_read = 0, ticks_missed = 0;
};

class Bridge {
 public:
  /// Keeps references to `bank` and `lcm`. Splits the surface into patches (throws std::invalid_argument if one
  /// cannot fit the limits). Does not attach yet.
  Bridge(const BridgeConfig& config, const bank::Bank& bank, lcm::LCM* lcm);
  ~Bridge();

  /// One round at time now_ns (CLOCK_MONOTONIC): attach or re-attach when due, drain the tick ring, publish the
  /// load (on attach and every load_period), and a draw plus the changed patches when draw_period has elapsed.
  /// Never throws for telemetry trouble (a missing or restarted daemon is a state, not an error). Returns whether
  /// it is attached.
  bool step(std::int64_t now_ns);

  bool attached() const noexcept { return ticks_ != nullptr; }
  std::uint64_t generation() const noexcept { return generation_; }
  std::int32_t load_seq() const noexcept { return load_seq_; }
  const BridgeStats& stats() const noexcept { return stats_; }
  const std::vector<Patch>& patches() const noexcept { return patches_; }
  /// Human-readable state changes ("attached to /tensorhap.telemetry (generation ..., pid ...)"), drained by the
  /// caller for its log.
  std::vector<std::string> take_events();

 private:
  bool try_attach(std::int64_t now_ns);
  void detach(const std::string& why);
  void drain();
  void publish_load();
  void publish_draw();

  template <typename Msg>
  void publish(const char* channel, const Msg& m, ChannelStats* st);

  BridgeConfig config_;
  const bank::Bank& bank_;
  lcm::LCM* lcm_;
  std::vector<Patch> patches_;
  Deformer deformer_;
  PatchTracker tracker_;
  double bbox_min_[3], bbox_max_[3];
  std::size_t num_surface_nodes_ = 0;

  std::unique_ptr<rt::TelemetryReader<rt::TickSample>> ticks_;
  std::unique_ptr<rt::TelemetryReader<rt::ContactSample>> contacts_;
  std::uint64_t generation_ = 0;
  std::int32_t load_seq_ = 0;
  std::int64_t next_attach_ns_ = 0, next_load_ns_ = 0, next_draw_ns_ = 0;
  bool bank_mismatch_ = false;
  bool deformed_ = false;            // deformer_ holds the surface for deformed_tick_'s contact set
  std::uint64_t deformed_tick_ = 0;  // ~0: no contact set (at rest)
  std::string last_error_;

  // The last second of ticks: (t_ns, step ns, wake jitter ns).
  struct TickStat {
    std::int64_t t_ns, step_ns, jitter_ns;
  };
  std::deque<TickStat> window_;
  rt::TickSample latest_{};
  bool have_latest_ = false;
  std::uint64_t missed_before_ = 0;  // ticks missed on earlier attaches
  BridgeStats stats_;
  std::vector<std::string> events_;
};

}  // namespace tensorhap::bridge
