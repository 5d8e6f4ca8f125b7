// encode_lcm: LCM message -> the browser's wire format (docs/viz.md, "Wire format").
#include "tensorhap/viz/encode.h"

#include <gtest/gtest.h>

#include <cstring>
#include <nlohmann/json.hpp>

#include "test_messages.h"

namespace tensorhap::viz {
namespace {

using nlohmann::json;
constexpr std::int64_t kBigGeneration = 0x7a3b1c2d00000001;  // above 2^53

template <class Msg>
std::optional<WireMessage> enc(std::string_view channel, const Msg& m) {
  const auto b = test::encoded(m);
  return encode_lcm(channel, b.data(), b.size(), 123456, false);
}

// The JSON header and the array payload of a binary frame.
std::pair<json, std::string_view> split(const WireMessage& w) {
  std::uint32_t n = 0;
  std::memcpy(&n, w.bytes.data() + 4, 4);
  return {json::parse(w.bytes.substr(8, n)), std::string_view(w.bytes).substr(8 + n)};
}

TEST(Encode, DrawIsJsonWithEveryFieldAndExactIds) {
  const auto w = enc(kChannelDraw, test::draw(kBigGeneration, 3, 42));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->kind, WireMessage::Kind::kDraw);
  EXPECT_FALSE(w->binary);
  const json j = json::parse(w->bytes);
  EXPECT_EQ(j["type"], "draw");
  EXPECT_EQ(j["generation"], "8807664475852242945");  // a string: a JS number would round it
  EXPECT_EQ(j["tick"], 42);
  EXPECT_EQ(j["gw_utime"], 123456);
  EXPECT_EQ(j["replay"], false);
  EXPECT_EQ(j["f_out_N"], json::array({0.25, -1.5, 2.0}));
  EXPECT_EQ(j["f_out_scene_N"], json::array({1.5, 0.25, 2.0}));
  EXPECT_EQ(j["tools"][0]["tip_m"], json::array({0.01, 0.02, 0.03}));
  EXPECT_EQ(j["tools"][0]["points"], 2);
  EXPECT_EQ(j["contact_node"], json::array({4, 9}));
  EXPECT_EQ(j["contact_force_N"].size(), 6u);
  EXPECT_EQ(j["safety"]["enabled"], true);
  EXPECT_EQ(j["safety"]["faults_text"], "");
  EXPECT_EQ(j["rt"]["step_p99_us"], 25.0);
  EXPECT_EQ(w->generation, "8807664475852242945");
  EXPECT_EQ(w->load_seq, 3);
}

TEST(Encode, LoadCarriesTheToolsAndTheKey) {
  const auto w = enc(kChannelLoad, test::load(5, 2));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->kind, WireMessage::Kind::kLoad);
  const json j = json::parse(w->bytes);
  EXPECT_EQ(j["type"], "load");
  EXPECT_EQ(j["num_patches"], 2);
  EXPECT_EQ(j["tools"][0]["shape"], "sphere");
  EXPECT_DOUBLE_EQ(j["tools"][0]["radius_m"].get<double>(), 0.005);
  EXPECT_EQ(j["tools"][0]["axis"], json::array({0.0, 0.0, 1.0}));
  EXPECT_EQ(w->generation, "5");
  EXPECT_EQ(w->load_seq, 2);
}

TEST(Encode, RestIsAnAlignedBinaryFrame) {
  const auto w = enc(kChannelSurfaceRest, test::rest(5, 2, 1));
  ASSERT_TRUE(w);
  EXPECT_TRUE(w->binary);
  EXPECT_EQ(w->bytes.substr(0, 4), "REST");
  const auto [head, arrays] = split(*w);
  EXPECT_EQ((w->bytes.size() - arrays.size()) % 4, 0u);  // typed arrays need 4-byte alignment
  EXPECT_EQ(head["patch"], 1);
  EXPECT_EQ(head["num_vertices"], 3);
  EXPECT_EQ(head["num_triangles"], 1);
  ASSERT_EQ(arrays.size(), 3 * 4 + 9 * 4 + 3 * 4u);
  std::int32_t node[3];
  float pos[9];
  std::int32_t tri[3];
  std::memcpy(node, arrays.data(), sizeof node);
  std::memcpy(pos, arrays.data() + 12, sizeof pos);
  std::memcpy(tri, arrays.data() + 48, sizeof tri);
  EXPECT_EQ(node[2], 12);
  EXPECT_FLOAT_EQ(pos[3], 0.1f);
  EXPECT_EQ(tri[1], 1);
  EXPECT_EQ(w->patch, 1);
}

TEST(Encode, DispIsAnAlignedBinaryFrame) {
  const auto w = enc(kChannelSurface, test::disp(5, 2, 0, 0.003f));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->bytes.substr(0, 4), "DISP");
  const auto [head, arrays] = split(*w);
  EXPECT_EQ((w->bytes.size() - arrays.size()) % 4, 0u);
  EXPECT_EQ(head["tick"], 7);
  EXPECT_FLOAT_EQ(head["max_displacement_m"].get<float>(), 0.003f);
  ASSERT_EQ(arrays.size(), 9 * 4u);
  float d[9];
  std::memcpy(d, arrays.data(), sizeof d);
  EXPECT_FLOAT_EQ(d[2], 0.003f);
  EXPECT_FLOAT_EQ(d[8], -0.003f);
}

TEST(Encode, RefusesWhatDoesNotDecode) {
  const auto b = test::encoded(test::draw(1, 1, 1));
  EXPECT_FALSE(encode_lcm(kChannelDraw, b.data(), b.size() - 1, 0, false)) << "truncated";
  EXPECT_FALSE(encode_lcm(kChannelLoad, b.data(), b.size(), 0, false)) << "another type's fingerprint";
  EXPECT_FALSE(encode_lcm("OTHER", b.data(), b.size(), 0, false)) << "another channel";
  auto bad = test::encoded(test::rest(1, 1, 0));
  bad[8 + 8 + 8 + 4 + 4 + 4] = 0xff;  // num_vertices' high byte (big-endian): a negative count
  EXPECT_FALSE(encode_lcm(kChannelSurfaceRest, bad.data(), bad.size(), 0, false));
  auto out_of_range = test::rest(1, 1, 0);
  out_of_range.triangle = {{0, 1, 3}};  // vertex 3 of a 3-vertex patch
  EXPECT_FALSE(enc(kChannelSurfaceRest, out_of_range));
}

TEST(Encode, FaultTextThatIsNotUtf8IsReplacedNotFatal) {
  auto d = test::draw(1, 1, 1);
  d.faults = 3;
  d.faults_text = "bad \xff byte";
  const auto w = enc(kChannelDraw, d);
  ASSERT_TRUE(w);
  EXPECT_EQ(json::parse(w->bytes)["safety"]["faults"], 3);
}

TEST(Encode, HelloSaysWhereTheDataComesFrom) {
  const json j = json::parse(encode_hello("log", "x.lcm", 2.0, true).bytes);
  EXPECT_EQ(j["type"], "hello");
  EXPECT_EQ(j["source"], "log");
  EXPECT_EQ(j["speed"], 2.0);
  EXPECT_EQ(j["loop"], true);
}

}  // namespace
}  // namespace tensorhap::viz
