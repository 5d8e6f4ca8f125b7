// Small LCM messages of the four tensorhap types, encoded, for the viz unit tests.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tensorhap/draw_t.hpp"
#include "tensorhap/load_t.hpp"
#include "tensorhap/surface_patch_t.hpp"
#include "tensorhap/surface_rest_t.hpp"

namespace tensorhap::viz::test {

template <class Msg>
std::vector<std::uint8_t> encoded(const Msg& m) {
  std::vector<std::uint8_t> b(static_cast<std::size_t>(m.getEncodedSize()));
  m.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

inline tensorhap::load_t load(std::int64_t generation, std::int32_t seq, int patches = 2) {
  tensorhap::load_t m{};
  m.utime = 100;
  m.generation = generation;
  m.load_seq = seq;
  m.scene = "liver.toml";
  m.bank_sha256 = "ab";
  m.period_s = 0.001;
  m.bbox_max[0] = m.bbox_max[1] = m.bbox_max[2] = 0.1;
  m.num_surface_nodes = 3 * patches;
  m.num_triangles = patches;
  m.num_patches = patches;
  m.num_tools = 1;
  m.tools.push_back({"probe", "sphere", 0.005, 0.0, {0.0, 0.0, 1.0}});
  return m;
}

inline tensorhap::surface_rest_t rest(std::int64_t generation, std::int32_t seq, std::int32_t patch) {
  tensorhap::surface_rest_t m{};
  m.generation = generation;
  m.load_seq = seq;
  m.patch = patch;
  m.num_patches = 2;
  m.num_vertices = 3;
  m.node = {10 * patch, 10 * patch + 1, 10 * patch + 2};
  m.position = {{0.f, 0.f, 0.f}, {0.1f, 0.f, 0.f}, {0.f, 0.1f, 0.f}};
  m.num_triangles = 1;
  m.triangle = {{0, 1, 2}};
  return m;
}

inline tensorhap::surface_patch_t disp(std::int64_t generation, std::int32_t seq, std::int32_t patch, float dz) {
  tensorhap::surface_patch_t m{};
  m.generation = generation;
  m.load_seq = seq;
  m.tick = 7;
  m.patch = patch;
  m.num_vertices = 3;
  m.displacement = {{0.f, 0.f, dz}, {0.f, 0.f, 0.f}, {0.f, 0.f, -dz}};
  m.max_displacement_m = dz < 0 ? -dz : dz;
  return m;
}

inline tensorhap::draw_t draw(std::int64_t generation, std::int32_t seq, std::int64_t tick) {
  tensorhap::draw_t m{};
  m.utime = 1'000'000 + tick;
  m.generation = generation;
  m.load_seq = seq;
  m.tick = tick;
  m.t_ns = tick * 1'000'000;
  m.f_out_N[0] = 0.25;
  m.f_out_N[1] = -1.5;
  m.f_out_N[2] = 2.0;
  m.f_out_scene_N[0] = 1.5;
  m.f_out_scene_N[1] = 0.25;
  m.f_out_scene_N[2] = 2.0;
  m.num_tools = 1;
  m.tip_m = {{0.01, 0.02, 0.03}};
  m.indentation_m = {0.004};
  m.tool_points = {2};
  m.num_contacts = 2;
  m.contact_node = {4, 9};
  m.contact_force_N = {{0.f, 0.f, -1.f}, {0.f, 0.f, -1.f}};
  m.contact_position_m = {{0.f, 0.f, 0.f}, {0.f, 0.f, 0.f}};
  m.enabled = true;
  m.live = true;
  m.rig_ok = true;
  m.rate_hz = 1000;
  m.step_p99_us = 25;
  return m;
}

}  // namespace tensorhap::viz::test
