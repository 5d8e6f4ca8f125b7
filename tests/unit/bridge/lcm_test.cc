// The bridge end to end in one process: an in-process TelemetryWriter plays tensorhapd, the bridge publishes over
// memq://, and subscribers on the same LCM decode every channel (load, rest surface, draw, surface patches); then the
// writer is destroyed and recreated (a restarted daemon): the bridge notices, re-attaches and sends a new load with
// the new generation.
#include <gtest/gtest.h>
#include <unistd.h>

#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <tensorhap/draw_t.hpp>
#include <tensorhap/load_t.hpp>
#include <tensorhap/surface_patch_t.hpp>
#include <tensorhap/surface_rest_t.hpp>
#include <vector>

#include "../contact/contact_fixture.h"
#include "tensorhap/bridge/bridge.h"

namespace tensorhap::bridge {
namespace {

using V3 = Eigen::Vector3d;

struct Received {
  std::vector<tensorhap::load_t> load;
  std::vector<tensorhap::surface_rest_t> rest;
  std::vector<tensorhap::draw_t> draw;
  std::vector<tensorhap::surface_patch_t> surface;
  std::size_t max_bytes = 0;
  void on_load(const lcm::ReceiveBuffer* b, const std::string&, const tensorhap::load_t* m) {
    load.push_back(*m);
    max_bytes = std::max<std::size_t>(max_bytes, b->data_size);
  }
  void on_rest(const lcm::ReceiveBuffer* b, const std::string&, const tensorhap::surface_rest_t* m) {
    rest.push_back(*m);
    max_bytes = std::max<std::size_t>(max_bytes, b->data_size);
  }
  void on_draw(const lcm::ReceiveBuffer* b, const std::string&, const tensorhap::draw_t* m) {
    draw.push_back(*m);
    max_bytes = std::max<std::size_t>(max_bytes, b->data_size);
  }
  void on_surface(const lcm::ReceiveBuffer* b, const std::string&, const tensorhap::surface_patch_t* m) {
    surface.push_back(*m);
    max_bytes = std::max<std::size_t>(max_bytes, b->data_size);
  }
  void clear() { *this = Received{}; }
};

// A stand-in for tensorhapd: the two segments, ticks at 1 kHz with a known step time and jitter, and a pressed
// contact set from the real solver.
struct FakeDaemon {
  rt::TelemetryWriter<rt::TickSample> ticks;
  rt::TelemetryWriter<rt::ContactSample> contacts;
  std::uint64_t tick = 0;
  FakeDaemon(const std::string& name)
      : ticks(rt::TelemetryConfig{name, 1024, 0}), contacts(rt::TelemetryConfig{name + ".contacts", 1, 0}) {}
  void run(int n, const rt::ContactSample& cs) {
    for (int i = 0; i < n; ++i, ++tick) {
      rt::TickSample s;
      s.tick = tick;
      s.t_ns = 1'000'000 * static_cast<std::int64_t>(tick + 1);
      s.stage_ns[rt::kStageTotal] = 5000;
      s.wake_jitter_ns = 20'000;
      s.overruns = 3;
      s.f_out_N[0] = 0.25;
      s.f_out_N[2] = 0.5;
      s.tip_scene_m[0][0] = 0.031;
      s.points[0] = 4;
      s.live = s.enable = s.rig_ok = true;
      ticks.push(s);
      ticks.publish(s);
      rt::ContactSample c = cs;
      c.tick = tick;
      contacts.publish(c);
    }
  }
};

TEST(BridgeLcm, RoundTripOverMemqAndReattach) {
  const rt::testing::Block b("bridge-lcm", 1e-3, "float64");
  // The contact set of a real press.
  rt::ContactSolver solver(*b.contact, rt::ContactConfig{}, std::vector<rt::ToolSpec>{rt::ToolSpec{}});
  auto state = std::make_unique<rt::ContactState>(*b.contact);
  const rt::ToolPose pose{V3(0.0312, 0.0291, rt::testing::kLz + 0.005 - 0.002), true};
  for (int i = 0; i < 3; ++i) solver.step(std::span(&pose, 1), state.get());
  rt::ContactSample cs;
  rt::make_contact_sample(*state, &cs);
  cs.bank_checksum = b.bank->header().checksum;
  ASSERT_GT(cs.num_nodes, 0);

  const std::string name = "/tensorhap-test-bridge-" + std::to_string(getpid());
  lcm::LCM lcm("memq://");
  ASSERT_TRUE(lcm.good());
  Received rx;
  lcm.subscribe(kLoadChannel, &Received::on_load, &rx);
  lcm.subscribe(kRestChannel, &Received::on_rest, &rx);
  lcm.subscribe(kDrawChannel, &Received::on_draw, &rx);
  lcm.subscribe(kSurfaceChannel, &Received::on_surface, &rx);
  auto handle_all = [&] {
    while (lcm.handleTimeout(0) > 0) {
    }
  };

  BridgeConfig cfg;
  cfg.telemetry_name = name;
  cfg.contacts_name = name + ".contacts";
  cfg.scene = "block.toml";
  cfg.bank_sha256 = "00ff";
  cfg.tools = {{"probe", "capsule", 0.005, 0.04, {0.0, 0.6, 0.8}}};
  // Device x is scene y, device y is scene -x (90 degrees about z): draw_t.f_out_scene_N = R f_out_N.
  const double rz[3][3] = {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) cfg.R_scene_device[i][j] = rz[i][j];
  cfg.draw_period_s = 0;  // a draw every step
  cfg.load_period_s = 100;
  cfg.patch_limits.max_triangles = 64;
  cfg.surface_tolerance_m = 1e-4;  // the soft block moves everywhere by > 10 µm: far patches stay out at 0.1 mm
  Bridge bridge(cfg, *b.bank, &lcm);
  ASSERT_GT(bridge.patches().size(), 2u);

  // No daemon yet: waiting, nothing published.
  EXPECT_FALSE(bridge.step(0));
  handle_all();
  EXPECT_TRUE(rx.load.empty() && rx.draw.empty());

  auto daemon = std::make_unique<FakeDaemon>(name);
  daemon->run(500, cs);
  const std::int64_t t1 = 1'000'000'000;
  ASSERT_TRUE(bridge.step(t1));
  handle_all();
  const std::uint64_t gen1 = daemon->ticks.generation();
  ASSERT_EQ(rx.load.size(), 1u);
  const tensorhap::load_t& l = rx.load[0];
  EXPECT_EQ(l.generation, static_cast<std::int64_t>(gen1));
  EXPECT_EQ(l.load_seq, 1);
  EXPECT_EQ(l.scene, "block.toml");
  EXPECT_EQ(l.num_triangles, static_cast<std::int32_t>(b.bank->triangles().size()));
  EXPECT_EQ(l.num_patches, static_cast<std::int32_t>(bridge.patches().size()));
  ASSERT_EQ(l.num_tools, 1);
  EXPECT_EQ(l.tools[0].name, "probe");
  EXPECT_EQ(l.tools[0].shape, "capsule");
  EXPECT_DOUBLE_EQ(l.tools[0].axis[1], 0.6);
  EXPECT_DOUBLE_EQ(l.tools[0].axis[2], 0.8);
  // The rest surface: every patch once, positions from the bank, triangles in range.
  ASSERT_EQ(rx.rest.size(), bridge.patches().size());
  std::size_t tris = 0;
  for (std::size_t p = 0; p < rx.rest.size(); ++p) {
    const tensorhap::surface_rest_t& r = rx.rest[p];
    EXPECT_EQ(r.patch, static_cast<std::int32_t>(p));
    EXPECT_EQ(r.load_seq, 1);
    for (std::int32_t v = 0; v < r.num_vertices; ++v)
      EXPECT_FLOAT_EQ(r.position[static_cast<std::size_t>(v)][2],
                      static_cast<float>(
                          b.bank->nodes()[static_cast<std::size_t>(r.node[static_cast<std::size_t>(v)])].position[2]));
    for (const auto& t : r.triangle)
      for (std::int32_t v : t) EXPECT_TRUE(v >= 0 && v < r.num_vertices);
    tris += static_cast<std::size_t>(r.num_triangles);
  }
  EXPECT_EQ(tris, b.bank->triangles().size());
  // The draw: the latest tick, the contact set, statistics over the last second of ticks.
  ASSERT_EQ(rx.draw.size(), 1u);
  const tensorhap::draw_t& d = rx.draw[0];
  EXPECT_EQ(d.tick, 499);
  EXPECT_EQ(d.generation, static_cast<std::int64_t>(gen1));
  EXPECT_DOUBLE_EQ(d.f_out_N[2], 0.5);
  EXPECT_DOUBLE_EQ(d.f_out_scene_N[0], 0.0);  // the device's x force is the scene's y
  EXPECT_DOUBLE_EQ(d.f_out_scene_N[1], 0.25);
  EXPECT_DOUBLE_EQ(d.f_out_scene_N[2], 0.5);
  EXPECT_EQ(d.tool_points[0], 4);
  EXPECT_EQ(d.num_contacts, cs.num_nodes);
  EXPECT_EQ(d.contact_node[0], static_cast<std::int32_t>(cs.node[0]));
  EXPECT_FLOAT_EQ(d.contact_force_N[0][2], static_cast<float>(cs.force_N[0][2]));
  const V3 u0 = solver.displacement(*state, cs.node[0]);
  EXPECT_NEAR(d.contact_position_m[0][2], b.bank->nodes()[cs.node[0]].position[2] + u0.z(), 1e-6);
  EXPECT_NEAR(d.rate_hz, 1000, 1e-6);
  EXPECT_DOUBLE_EQ(d.step_p50_us, 5);
  EXPECT_DOUBLE_EQ(d.jitter_p99_us, 20);
  EXPECT_EQ(d.overruns, 3);
  EXPECT_EQ(d.ticks_missed, 0);
  EXPECT_TRUE(d.live);
  // The pressed patches, keyed to this load.
  ASSERT_FALSE(rx.surface.empty());
  EXPECT_LT(rx.surface.size(), bridge.patches().size());
  for (const auto& m : rx.surface) {
    EXPECT_EQ(m.generation, static_cast<std::int64_t>(gen1));
    EXPECT_EQ(m.load_seq, 1);
    EXPECT_EQ(m.num_vertices, rx.rest[static_cast<std::size_t>(m.patch)].num_vertices);
    EXPECT_GT(m.max_displacement_m, 1e-4f);
  }
  EXPECT_LT(rx.max_bytes, 65536u);

  const std::size_t pressed_patches = rx.surface.size();
  // Same contact set again: a draw, no surface.
  rx.clear();
  daemon->run(10, cs);
  ASSERT_TRUE(bridge.step(t1 + 10'000'000));
  handle_all();
  EXPECT_EQ(rx.draw.size(), 1u);
  EXPECT_TRUE(rx.surface.empty());
  EXPECT_TRUE(rx.load.empty());

  // No new tick at all (a draw faster than the loop): a draw, and the surface is not even recomputed.
  rx.clear();
  ASSERT_TRUE(bridge.step(t1 + 15'000'000));
  handle_all();
  EXPECT_EQ(rx.draw.size(), 1u);
  EXPECT_TRUE(rx.surface.empty());

  // The tool lifts off: every patch that was sent goes back to rest once, with zeros.
  rx.clear();
  daemon->run(10, rt::ContactSample{.bank_checksum = b.bank->header().checksum});
  ASSERT_TRUE(bridge.step(t1 + 17'000'000));
  handle_all();
  EXPECT_EQ(rx.surface.size(), pressed_patches);
  for (const auto& m : rx.surface) {
    EXPECT_EQ(m.max_displacement_m, 0.0f);
    for (const auto& v : m.displacement) EXPECT_EQ(v[2], 0.0f);
  }
  rx.clear();
  daemon->run(10, rt::ContactSample{.bank_checksum = b.bank->header().checksum});
  ASSERT_TRUE(bridge.step(t1 + 18'000'000));
  handle_all();
  EXPECT_TRUE(rx.surface.empty()) << "at rest: nothing more";

  // The daemon stops: the bridge notices and waits, without throwing.
  daemon.reset();
  rx.clear();
  EXPECT_FALSE(bridge.step(t1 + 20'000'000));
  EXPECT_FALSE(bridge.attached());
  // It restarts (a new generation): re-attached at the next retry, a new load for the new generation.
  daemon = std::make_unique<FakeDaemon>(name);
  const std::uint64_t gen2 = daemon->ticks.generation();
  ASSERT_NE(gen1, gen2);
  daemon->run(100, rt::ContactSample{.bank_checksum = b.bank->header().checksum});
  EXPECT_FALSE(bridge.step(t1 + 30'000'000)) << "retries wait reattach_period";
  ASSERT_TRUE(bridge.step(t1 + 300'000'000));
  handle_all();
  EXPECT_EQ(bridge.generation(), gen2);
  ASSERT_EQ(rx.load.size(), 1u);
  EXPECT_EQ(rx.load[0].generation, static_cast<std::int64_t>(gen2));
  EXPECT_EQ(rx.load[0].load_seq, 2);
  EXPECT_EQ(rx.rest.size(), bridge.patches().size());
  ASSERT_EQ(rx.draw.size(), 1u);
  EXPECT_EQ(rx.draw[0].generation, static_cast<std::int64_t>(gen2));
  EXPECT_EQ(rx.draw[0].num_contacts, 0);
  EXPECT_TRUE(rx.surface.empty()) << "a new load starts at rest: nothing to send without contact";
  EXPECT_EQ(bridge.stats().attaches, 2u);
}

TEST(BridgeLcm, RefusesAnotherBanksContacts) {
  const rt::testing::Block b("bridge-lcm-bank", 1e-2, "float64");
  const std::string name = "/tensorhap-test-bridge-bank-" + std::to_string(getpid());
  lcm::LCM lcm("memq://");
  Received rx;
  lcm.subscribe(kSurfaceChannel, &Received::on_surface, &rx);
  lcm.subscribe(kDrawChannel, &Received::on_draw, &rx);
  BridgeConfig cfg;
  cfg.telemetry_name = name;
  cfg.contacts_name = name + ".contacts";
  cfg.draw_period_s = 0;
  Bridge bridge(cfg, *b.bank, &lcm);
  FakeDaemon daemon(name);
  rt::ContactSample cs;
  cs.num_nodes = 1;
  cs.node[0] = static_cast<std::uint32_t>(b.bank->candidates()[0].stored_index);
  cs.force_N[0][2] = -1;
  cs.bank_checksum = b.bank->header().checksum + 1;
  daemon.run(10, cs);
  ASSERT_TRUE(bridge.step(0));
  while (lcm.handleTimeout(0) > 0) {
  }
  EXPECT_TRUE(rx.surface.empty());
  ASSERT_EQ(rx.draw.size(), 1u);
  EXPECT_EQ(rx.draw[0].num_contacts, 0);
  bool said = false;
  for (const std::string& e : bridge.take_events()) said = said || e.find("another bank") != std::string::npos;
  EXPECT_TRUE(said);
}

}  // namespace
}  // namespace tensorhap::bridge
