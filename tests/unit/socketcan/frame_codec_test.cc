// canopen::CanFrame <-> struct can_frame / canfd_frame, and the classification of what a CAN_RAW read returns.
#include "tensorhap/socketcan/frame_codec.h"

#include <linux/can/error.h>

#include <cstring>

#include <gtest/gtest.h>

#include "malloc_guard.h"

namespace tensorhap::socketcan {
namespace {

::can_frame raw(std::uint32_t id, std::uint8_t len) {
  ::can_frame f;
  std::memset(&f, 0, sizeof f);
  f.can_id = id;
  f.len = len;
  for (std::uint8_t i = 0; i < 8; ++i) f.data[i] = static_cast<std::uint8_t>(0xA0 + i);
  return f;
}

TEST(FrameCodec, ToCanFrame) {
  canopen::CanFrame c = canopen::make_frame(0x601, 3);
  c.data[0] = 0x40;
  c.data[1] = 0x41;
  c.data[2] = 0x60;
  c.data[5] = 0x99;  // past len: not sent
  ::can_frame f;
  std::memset(&f, 0xFF, sizeof f);
  ASSERT_TRUE(to_can_frame(c, &f));
  EXPECT_EQ(f.can_id, 0x601U);
  EXPECT_EQ(f.len, 3);
  EXPECT_EQ(f.data[0], 0x40);
  EXPECT_EQ(f.data[2], 0x60);
  EXPECT_EQ(f.data[5], 0);
  EXPECT_EQ(f.len8_dlc, 0);
  EXPECT_EQ(f.__pad, 0);
}

TEST(FrameCodec, ToCanFrameRefusesWhatCanopenDoesNotSend) {
  ::can_frame f = raw(0x123, 1);
  canopen::CanFrame c{};
  c.id = 0x800;  // beyond 11 bits
  EXPECT_FALSE(to_can_frame(c, &f));
  c.id = 0x7FF;
  c.len = 9;
  EXPECT_FALSE(to_can_frame(c, &f));
  EXPECT_EQ(f.can_id, 0x123U);  // untouched
  c.len = 8;
  EXPECT_TRUE(to_can_frame(c, &f));
  EXPECT_EQ(f.can_id, 0x7FFU);
}

TEST(FrameCodec, DataFrameRoundTrip) {
  for (std::uint8_t len = 0; len <= 8; ++len) {
    const ::can_frame f = raw(0x181, len);
    canopen::CanFrame c{};
    std::uint32_t id = 0;
    ASSERT_EQ(from_raw(&f, CAN_MTU, &c, &id), FrameKind::kData);
    EXPECT_EQ(c.id, 0x181U);
    EXPECT_EQ(id, 0x181U);
    EXPECT_EQ(c.len, len);
    for (std::uint8_t i = 0; i < 8; ++i) EXPECT_EQ(c.data[i], i < len ? 0xA0 + i : 0) << int(i);
    ::can_frame back;
    ASSERT_TRUE(to_can_frame(c, &back));
    EXPECT_EQ(back.can_id, f.can_id);
    EXPECT_EQ(std::memcmp(back.data, f.data, len), 0);
  }
}

TEST(FrameCodec, IgnoresExtendedAndRemote) {
  canopen::CanFrame c = canopen::make_frame(0x55, 1);
  std::uint32_t id = 0;
  ::can_frame eff = raw(CAN_EFF_FLAG | 0x181, 8);  // low bits look like TPDO1 of node 1
  EXPECT_EQ(from_raw(&eff, CAN_MTU, &c, &id), FrameKind::kExtended);
  EXPECT_EQ(id, CAN_EFF_FLAG | 0x181U);
  ::can_frame rtr = raw(CAN_RTR_FLAG | 0x701, 0);
  EXPECT_EQ(from_raw(&rtr, CAN_MTU, &c, &id), FrameKind::kRemote);
  ::can_frame both = raw(CAN_EFF_FLAG | CAN_RTR_FLAG | 0x1, 0);
  EXPECT_EQ(from_raw(&both, CAN_MTU, &c, &id), FrameKind::kExtended);
  EXPECT_EQ(c.id, 0x55U);  // untouched by ignored frames
}

TEST(FrameCodec, ErrorFrame) {
  ::can_frame f = raw(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_CNT, CAN_ERR_DLC);
  f.data[1] = CAN_ERR_CRTL_TX_PASSIVE;
  canopen::CanFrame c{};
  std::uint32_t id = 0;
  ASSERT_EQ(from_raw(&f, CAN_MTU, &c, &id), FrameKind::kError);
  EXPECT_EQ(id, CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_CNT);
  EXPECT_EQ(c.id, CAN_ERR_CRTL | CAN_ERR_CNT);
  EXPECT_EQ(c.len, 8);
  EXPECT_EQ(c.data[1], CAN_ERR_CRTL_TX_PASSIVE);
  EXPECT_EQ(c.data[7], 0xA7);
}

TEST(FrameCodec, FdAndMalformed) {
  canfd_frame fd;
  std::memset(&fd, 0, sizeof fd);
  fd.can_id = 0x181;
  fd.len = 12;
  canopen::CanFrame c{};
  std::uint32_t id = 0;
  EXPECT_EQ(from_raw(&fd, CANFD_MTU, &c, &id), FrameKind::kFd);
  EXPECT_EQ(id, 0x181U);
  const ::can_frame f = raw(0x181, 8);
  EXPECT_EQ(from_raw(&f, CAN_MTU - 1, &c, &id), FrameKind::kMalformed);
  EXPECT_EQ(id, 0U);
  EXPECT_EQ(from_raw(&f, 0, &c, &id), FrameKind::kMalformed);
  ::can_frame bad = raw(0x181, 9);
  EXPECT_EQ(from_raw(&bad, CAN_MTU, &c, &id), FrameKind::kMalformed);
}

TEST(FrameCodec, NoAllocation) {
  ::can_frame f = raw(0x281, 8);
  canopen::CanFrame c{};
  std::uint32_t id = 0;
  std::uint32_t n = 0;
  {
    test::NoAllocScope guard;
    for (std::uint32_t i = 0; i < 2000; ++i) {
      f.can_id = (i & 1) != 0 ? (i & CAN_SFF_MASK) : (CAN_EFF_FLAG | i);
      if (from_raw(&f, CAN_MTU, &c, &id) == FrameKind::kData) ++n;
      (void)to_can_frame(c, &f);
    }
  }
  EXPECT_EQ(n, 1000U);
}

}  // namespace
}  // namespace tensorhap::socketcan
