#include "tensorhap/viz/encode.h"

#include <bit>
#include <cstring>
#include <exception>
#include <nlohmann/json.hpp>
#include <vector>

#include "tensorhap/draw_t.hpp"
#include "tensorhap/load_t.hpp"
#include "tensorhap/surface_patch_t.hpp"
#include "tensorhap/surface_rest_t.hpp"

namespace tensorhap::viz {
namespace {

// The binary frames are the host's memory layout; the page reads them as little-endian typed arrays.
static_assert(std::endian::native == std::endian::little, "the binary wire format assumes a little-endian host");

using nlohmann::json;

template <class Msg>
bool decode(Msg& msg, const void* data, std::size_t size) {
  if (size > static_cast<std::size_t>(INT32_MAX)) return false;
  try {
    // A negative or absurd array count makes the generated code's resize() throw: treat it as undecodable.
    return msg.decode(data, 0, static_cast<int>(size)) == static_cast<int>(size);
  } catch (const std::exception&) {
    return false;
  }
}

json vec3(const double v[3]) { return json::array({v[0], v[1], v[2]}); }

template <class Rows>
json flat3(const Rows& rows) {
  json out = json::array();
  for (const auto& r : rows) {
    out.push_back(r[0]);
    out.push_back(r[1]);
    out.push_back(r[2]);
  }
  return out;
}

template <class Rows>
bool rows_are_3(const Rows& rows) {
  for (const auto& r : rows)
    if (r.size() != 3) return false;
  return true;
}

// "TAG" + u32 header length + JSON header padded with spaces to 4-byte alignment; arrays follow.
std::string binary_frame(const char tag[4], const json& header, std::size_t payload_bytes) {
  std::string head = header.dump();
  while ((8 + head.size()) % 4 != 0) head.push_back(' ');
  std::string out;
  out.reserve(8 + head.size() + payload_bytes);
  out.append(tag, 4);
  const auto n = static_cast<std::uint32_t>(head.size());
  out.append(reinterpret_cast<const char*>(&n), 4);
  out.append(head);
  return out;
}

template <class T>
void append_pod(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

std::optional<WireMessage> encode_load(const void* data, std::size_t size) {
  tensorhap::load_t m;
  if (!decode(m, data, size) || m.num_tools < 0) return std::nullopt;
  json tools = json::array();
  for (const auto& t : m.tools)
    tools.push_back({{"name", t.name},
                     {"shape", t.shape},
                     {"radius_m", t.radius_m},
                     {"length_m", t.length_m},
                     {"axis", vec3(t.axis)}});
  const json j = {{"type", "load"},
                  {"utime", m.utime},
                  {"generation", std::to_string(m.generation)},
                  {"load_seq", m.load_seq},
                  {"scene", m.scene},
                  {"bank_sha256", m.bank_sha256},
                  {"period_s", m.period_s},
                  {"bbox_min", vec3(m.bbox_min)},
                  {"bbox_max", vec3(m.bbox_max)},
                  {"num_surface_nodes", m.num_surface_nodes},
                  {"num_triangles", m.num_triangles},
                  {"num_patches", m.num_patches},
                  {"tools", tools}};
  WireMessage w;
  w.kind = WireMessage::Kind::kLoad;
  w.bytes = j.dump(-1, ' ', false, json::error_handler_t::replace);
  w.generation = std::to_string(m.generation);
  w.load_seq = m.load_seq;
  return w;
}

std::optional<WireMessage> encode_rest(const void* data, std::size_t size) {
  tensorhap::surface_rest_t m;
  if (!decode(m, data, size) || m.num_vertices < 0 || m.num_triangles < 0 || m.patch < 0) return std::nullopt;
  if (!rows_are_3(m.position) || !rows_are_3(m.triangle)) return std::nullopt;
  // Triangles index this patch's vertices: refuse a patch the page could not draw rather than let it read past
  // its buffers.
  for (const auto& t : m.triangle)
    for (const std::int32_t v : t)
      if (v < 0 || v >= m.num_vertices) return std::nullopt;
  const auto nv = static_cast<std::size_t>(m.num_vertices);
  const auto nt = static_cast<std::size_t>(m.num_triangles);
  const json head = {{"type", "rest"},
                     {"utime", m.utime},
                     {"generation", std::to_string(m.generation)},
                     {"load_seq", m.load_seq},
                     {"patch", m.patch},
                     {"num_patches", m.num_patches},
                     {"num_vertices", m.num_vertices},
                     {"num_triangles", m.num_triangles}};
  WireMessage w;
  w.kind = WireMessage::Kind::kRest;
  w.binary = true;
  w.bytes = binary_frame("REST", head, 4 * nv + 12 * nv + 12 * nt);
  w.arrays_offset = w.bytes.size();
  for (const std::int32_t n : m.node) append_pod(w.bytes, n);
  for (const auto& p : m.position)
    for (const float c : p) append_pod(w.bytes, c);
  for (const auto& t : m.triangle)
    for (const std::int32_t v : t) append_pod(w.bytes, v);
  w.generation = std::to_string(m.generation);
  w.load_seq = m.load_seq;
  w.patch = m.patch;
  return w;
}

std::optional<WireMessage> encode_disp(const void* data, std::size_t size) {
  tensorhap::surface_patch_t m;
  if (!decode(m, data, size) || m.num_vertices < 0 || m.patch < 0 || !rows_are_3(m.displacement)) return std::nullopt;
  const json head = {{"type", "disp"},
                     {"utime", m.utime},
                     {"generation", std::to_string(m.generation)},
                     {"load_seq", m.load_seq},
                     {"tick", m.tick},
                     {"patch", m.patch},
                     {"num_vertices", m.num_vertices},
                     {"max_displacement_m", m.max_displacement_m}};
  WireMessage w;
  w.kind = WireMessage::Kind::kDisp;
  w.binary = true;
  w.bytes = binary_frame("DISP", head, 12 * static_cast<std::size_t>(m.num_vertices));
  w.arrays_offset = w.bytes.size();
  for (const auto& d : m.displacement)
    for (const float c : d) append_pod(w.bytes, c);
  w.generation = std::to_string(m.generation);
  w.load_seq = m.load_seq;
  w.patch = m.patch;
  return w;
}

std::optional<WireMessage> encode_draw(const void* data, std::size_t size, std::int64_t gateway_utime, bool replay) {
  tensorhap::draw_t m;
  if (!decode(m, data, size) || m.num_tools < 0 || m.num_contacts < 0) return std::nullopt;
  if (!rows_are_3(m.tip_m) || !rows_are_3(m.contact_force_N) || !rows_are_3(m.contact_position_m)) return std::nullopt;
  json tools = json::array();
  for (std::size_t i = 0; i < m.tip_m.size(); ++i)
    tools.push_back({{"tip_m", {m.tip_m[i][0], m.tip_m[i][1], m.tip_m[i][2]}},
                     {"indentation_m", m.indentation_m[i]},
                     {"points", m.tool_points[i]}});
  const json j = {
      {"type", "draw"},
      {"utime", m.utime},
      {"gw_utime", gateway_utime},
      {"replay", replay},
      {"generation", std::to_string(m.generation)},
      {"load_seq", m.load_seq},
      {"tick", m.tick},
      {"t_ns", std::to_string(m.t_ns)},
      {"x_device_m", vec3(m.x_device_m)},
      {"f_model_N", vec3(m.f_model_N)},
      {"f_out_N", vec3(m.f_out_N)},
      {"f_out_scene_N", vec3(m.f_out_scene_N)},
      {"tools", tools},
      {"contact_node", m.contact_node},
      {"contact_force_N", flat3(m.contact_force_N)},
      {"contact_position_m", flat3(m.contact_position_m)},
      {"safety",
       {{"enabled", m.enabled != 0},
        {"live", m.live != 0},
        {"rig_ok", m.rig_ok != 0},
        {"faults", m.faults},
        {"faults_text", m.faults_text},
        {"contact_status", m.contact_status}}},
      {"rt",
       {{"rate_hz", m.rate_hz},
        {"overruns", m.overruns},
        {"step_p50_us", m.step_p50_us},
        {"step_p99_us", m.step_p99_us},
        {"step_p999_us", m.step_p999_us},
        {"step_max_us", m.step_max_us},
        {"ticks_missed", m.ticks_missed}}},
  };
  WireMessage w;
  w.kind = WireMessage::Kind::kDraw;
  // A faults_text that is not UTF-8 would make dump() throw; replace instead, the page only displays it.
  w.bytes = j.dump(-1, ' ', false, json::error_handler_t::replace);
  w.generation = std::to_string(m.generation);
  w.load_seq = m.load_seq;
  return w;
}

}  // namespace

std::optional<WireMessage> encode_lcm(std::string_view channel, const void* data, std::size_t size,
                                      std::int64_t gateway_utime, bool replay) {
  try {
    if (channel == kChannelLoad) return encode_load(data, size);
    if (channel == kChannelSurfaceRest) return encode_rest(data, size);
    if (channel == kChannelSurface) return encode_disp(data, size);
    if (channel == kChannelDraw) return encode_draw(data, size, gateway_utime, replay);
  } catch (const json::exception&) {
    // Not expected (strings are dumped with replacement): drop the message like an undecodable one.
  }
  return std::nullopt;
}

WireMessage encode_hello(std::string_view source, std::string_view name, double speed, bool loop) {
  const json j = {{"type", "hello"}, {"source", source}, {"name", name}, {"speed", speed}, {"loop", loop}};
  WireMessage w;
  w.kind = WireMessage::Kind::kHello;
  w.bytes = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return w;
}

}  // namespace tensorhap::viz
