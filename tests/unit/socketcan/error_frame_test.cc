// decode_error_frame and describe_error_frame on error frames laid out as linux/can/error.h specifies.
#include "tensorhap/socketcan/error_frame.h"

#include <linux/can.h>
#include <linux/can/error.h>

#include <gtest/gtest.h>

#include "malloc_guard.h"

namespace tensorhap::socketcan {
namespace {

TEST(ErrorFrame, DecodesClassesAndBytes) {
  const std::uint8_t data[8] = {7,
                                CAN_ERR_CRTL_TX_PASSIVE | CAN_ERR_CRTL_RX_WARNING,
                                CAN_ERR_PROT_STUFF,
                                CAN_ERR_PROT_LOC_ACK,
                                CAN_ERR_TRX_CANH_NO_WIRE,
                                0xEE,
                                140,
                                99};
  ErrorFrame e;
  ASSERT_TRUE(
      decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_CNT | CAN_ERR_LOSTARB, data, 8, &e));
  EXPECT_EQ(e.classes, CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_CNT | CAN_ERR_LOSTARB);
  EXPECT_TRUE(e.has(CAN_ERR_CRTL));
  EXPECT_FALSE(e.has(CAN_ERR_BUSOFF));
  EXPECT_EQ(e.lost_arbitration_bit, 7);
  EXPECT_EQ(e.controller, CAN_ERR_CRTL_TX_PASSIVE | CAN_ERR_CRTL_RX_WARNING);
  EXPECT_EQ(e.protocol_type, CAN_ERR_PROT_STUFF);
  EXPECT_EQ(e.protocol_location, CAN_ERR_PROT_LOC_ACK);
  EXPECT_EQ(e.transceiver, CAN_ERR_TRX_CANH_NO_WIRE);
  EXPECT_TRUE(e.has_error_counts);
  EXPECT_EQ(e.tx_error_count, 140);
  EXPECT_EQ(e.rx_error_count, 99);
}

TEST(ErrorFrame, CountersOnlyWithCanErrCnt) {
  const std::uint8_t data[8] = {0, 0, 0, 0, 0, 0, 140, 99};
  ErrorFrame e;
  ASSERT_TRUE(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, data, 8, &e));
  EXPECT_FALSE(e.has_error_counts);
  EXPECT_EQ(e.classes, CAN_ERR_BUSOFF);
}

TEST(ErrorFrame, ShortFrameReadsMissingBytesAsZero) {
  const std::uint8_t data[2] = {0, CAN_ERR_CRTL_ACTIVE};
  ErrorFrame e;
  ASSERT_TRUE(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data, 2, &e));
  EXPECT_EQ(e.controller, CAN_ERR_CRTL_ACTIVE);
  EXPECT_EQ(e.tx_error_count, 0);
  ASSERT_TRUE(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_RESTARTED, nullptr, 0, &e));
  EXPECT_EQ(e.classes, CAN_ERR_RESTARTED);
}

TEST(ErrorFrame, RejectsDataFrames) {
  ErrorFrame e;
  e.classes = 0x1234;
  const std::uint8_t data[8] = {};
  EXPECT_FALSE(decode_error_frame(CAN_ERR_BUSOFF, data, 8, &e));  // class bits without CAN_ERR_FLAG: a data id
  EXPECT_EQ(e.classes, 0x1234U);                                  // untouched
}

TEST(ErrorFrame, Describe) {
  ErrorFrame e;
  e.classes = CAN_ERR_CRTL | CAN_ERR_CNT;
  e.controller = CAN_ERR_CRTL_TX_PASSIVE | CAN_ERR_CRTL_RX_WARNING;
  e.has_error_counts = true;
  e.tx_error_count = 130;
  e.rx_error_count = 97;
  EXPECT_EQ(describe_error_frame(e), "controller: rx warning, tx passive; error counters tx 130 rx 97");
  ErrorFrame b;
  b.classes = CAN_ERR_BUSOFF;
  EXPECT_EQ(describe_error_frame(b), "bus-off");
  ErrorFrame p;
  p.classes = CAN_ERR_PROT | CAN_ERR_ACK;
  p.protocol_type = CAN_ERR_PROT_FORM | CAN_ERR_PROT_TX;
  p.protocol_location = CAN_ERR_PROT_LOC_CRC_DEL;
  EXPECT_EQ(describe_error_frame(p), "protocol: form error, on transmission at location 0x18; no ACK");
  ErrorFrame r;
  r.classes = CAN_ERR_RESTARTED;
  EXPECT_EQ(describe_error_frame(r), "controller restarted");
  EXPECT_EQ(describe_error_frame(ErrorFrame{}), "error frame without a class");
  ErrorFrame u;
  u.classes = CAN_ERR_CRTL;
  EXPECT_EQ(describe_error_frame(u), "controller: unspecified");
}

TEST(ErrorFrame, DecodeAllocatesNothing) {
  const std::uint8_t data[8] = {1, 2, 3, 4, 5, 6, 7, 8};
  ErrorFrame e;
  std::uint32_t sum = 0;
  {
    test::NoAllocScope guard;
    for (std::uint32_t i = 0; i < 1000; ++i) {
      (void)decode_error_frame(CAN_ERR_FLAG | (i & CAN_ERR_MASK), data, 8, &e);
      sum += e.classes;
    }
  }
  EXPECT_GT(sum, 0U);
}

}  // namespace
}  // namespace tensorhap::socketcan
