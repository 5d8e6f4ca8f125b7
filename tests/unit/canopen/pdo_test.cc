// PDO byte layouts (little-endian, CiA 301 7.1.2) and mapping entries of the cyclic exchange.
#include "tensorhap/canopen/pdo.h"

#include <gtest/gtest.h>

#include <array>
#include <cstring>
#include <stdexcept>
#include <string>

#include "malloc_guard.h"

namespace tensorhap::canopen {
namespace {

std::array<std::uint8_t, 8> bytes_of(const CanFrame& f) {
  std::array<std::uint8_t, 8> b{};
  std::memcpy(b.data(), f.data, 8);
  return b;
}

TEST(Pdo, ConfigIsValidated) {
  try {
    PdoCodec c({0, false});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("PdoCodecConfig.node_id"), std::string::npos);
  }
  EXPECT_THROW(PdoCodec({200, false}), std::invalid_argument);
}

TEST(Pdo, MappingEntries) {
  // index << 16 | sub << 8 | bit length.
  EXPECT_EQ(pdo_map::kRpdo1[0], 0x60400010U);
  EXPECT_EQ(pdo_map::kRpdo1[1], 0x60710010U);
  EXPECT_EQ(pdo_map::kTpdo1[0], 0x60410010U);
  EXPECT_EQ(pdo_map::kTpdo1[1], 0x60640020U);
  EXPECT_EQ(pdo_map::kTpdo2[0], 0x606C0020U);
  EXPECT_EQ(pdo_map::kTpdo2[1], 0x60770010U);
  // Lengths agree with the mapping (bits / 8), and every PDO fits a classic CAN frame.
  EXPECT_EQ(pdo_map::kRpdo1Length, (16 + 16) / 8);
  EXPECT_EQ(pdo_map::kTpdo1Length, (16 + 32) / 8);
  EXPECT_EQ(pdo_map::kTpdo2Length, 32 / 8);
  EXPECT_EQ(pdo_map::kTpdo2LengthWithTorque, (32 + 16) / 8);
}

TEST(Pdo, Rpdo1ByteLayout) {
  const PdoCodec c({0x02, false});
  // Enable operation, target torque -300 per mille = 0xFED4.
  const CanFrame f = c.pack_command({0x000F, -300});
  EXPECT_EQ(f.id, 0x202U);
  EXPECT_EQ(f.len, 4);
  EXPECT_EQ(bytes_of(f), (std::array<std::uint8_t, 8>{0x0F, 0x00, 0xD4, 0xFE, 0, 0, 0, 0}));
  DriveCommand back;
  ASSERT_EQ(c.decode_command(f, back), PdoResult::kRpdo1);
  EXPECT_EQ(back.controlword, 0x000F);
  EXPECT_EQ(back.target_torque_per_mille, -300);
}

TEST(Pdo, TpdoByteLayoutsAndDecode) {
  const PdoCodec c({0x02, true});
  CanFrame t1 = make_frame(0x182, 6);
  const std::uint8_t b1[6] = {0x37, 0x02, 0x78, 0x56, 0x34, 0x12};  // sw 0x0237, position 0x12345678
  std::memcpy(t1.data, b1, 6);
  CanFrame t2 = make_frame(0x282, 6);
  const std::uint8_t b2[6] = {0xF0, 0xFF, 0xFF, 0xFF, 0x18, 0xFC};  // velocity -16, torque -1000
  std::memcpy(t2.data, b2, 6);
  DriveFeedback fb;
  ASSERT_EQ(c.decode_feedback(t1, fb), PdoResult::kTpdo1);
  ASSERT_EQ(c.decode_feedback(t2, fb), PdoResult::kTpdo2);
  EXPECT_EQ(fb.statusword, 0x0237);
  EXPECT_EQ(fb.position_counts, 0x12345678);
  EXPECT_EQ(fb.velocity_counts_s, -16);
  EXPECT_EQ(fb.torque_actual_per_mille, -1000);
  // And the drive side packs the same bytes.
  EXPECT_EQ(bytes_of(c.pack_tpdo1(fb)), bytes_of(t1));
  EXPECT_EQ(bytes_of(c.pack_tpdo2(fb)), bytes_of(t2));
  EXPECT_EQ(c.pack_tpdo2(fb).len, 6);
}

TEST(Pdo, RoundTripExtremes) {
  for (bool torque : {false, true}) {
    const PdoCodec c({127, torque});
    for (std::int32_t v : {INT32_MIN, -1, 0, 1, INT32_MAX}) {
      DriveFeedback in{0xFFFF, v, ~v, static_cast<std::int16_t>(v & 0x7FFF)};
      DriveFeedback out;
      ASSERT_EQ(c.decode_feedback(c.pack_tpdo1(in), out), PdoResult::kTpdo1);
      ASSERT_EQ(c.decode_feedback(c.pack_tpdo2(in), out), PdoResult::kTpdo2);
      EXPECT_EQ(out.statusword, in.statusword);
      EXPECT_EQ(out.position_counts, in.position_counts);
      EXPECT_EQ(out.velocity_counts_s, in.velocity_counts_s);
      EXPECT_EQ(out.torque_actual_per_mille, torque ? in.torque_actual_per_mille : 0);
    }
  }
}

TEST(Pdo, RejectsWrongLengthAndOtherNodes) {
  const PdoCodec c({0x02, false});
  DriveFeedback fb;
  fb.statusword = 0x1111;
  EXPECT_EQ(c.decode_feedback(make_frame(0x182, 5), fb), PdoResult::kBadLength);
  EXPECT_EQ(c.decode_feedback(make_frame(0x182, 8), fb), PdoResult::kBadLength);
  EXPECT_EQ(c.decode_feedback(make_frame(0x282, 6), fb), PdoResult::kBadLength);  // torque not mapped: 4 bytes
  EXPECT_EQ(c.decode_feedback(make_frame(0x183, 6), fb), PdoResult::kNotMine);
  EXPECT_EQ(c.decode_feedback(make_frame(0x202, 4), fb), PdoResult::kNotMine);
  EXPECT_EQ(fb.statusword, 0x1111);
  DriveCommand cmd;
  EXPECT_EQ(c.decode_command(make_frame(0x202, 3), cmd), PdoResult::kBadLength);
  EXPECT_EQ(c.decode_command(make_frame(0x203, 4), cmd), PdoResult::kNotMine);
}

TEST(Pdo, NoAllocation) {
  const PdoCodec c({5, true});
  DriveFeedback fb;
  int n = 0;
  test::NoAllocScope guard;
  for (int i = 0; i < 1000; ++i) {
    const CanFrame cmd = c.pack_command({0x0F, static_cast<std::int16_t>(i)});
    DriveCommand back;
    if (c.decode_command(cmd, back) == PdoResult::kRpdo1) ++n;
    fb.position_counts = i;
    if (c.decode_feedback(c.pack_tpdo1(fb), fb) == PdoResult::kTpdo1) ++n;
    if (c.decode_feedback(c.pack_tpdo2(fb), fb) == PdoResult::kTpdo2) ++n;
  }
  EXPECT_EQ(n, 3000);
}

}  // namespace
}  // namespace tensorhap::canopen
