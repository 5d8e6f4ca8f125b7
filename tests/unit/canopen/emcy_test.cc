// EMCY decode byte layout and error-code texts.
#include "tensorhap/canopen/emcy.h"

#include <gtest/gtest.h>

#include <cstring>

#include "malloc_guard.h"

namespace tensorhap::canopen {
namespace {

TEST(Emcy, DecodeByteLayout) {
  // CiA 301 7.2.7.3.1: COB-ID 0x80+node, 8 bytes: error code (u16 LE), error register (0x1001), 5 manufacturer.
  CanFrame f = make_frame(0x08A, 8);
  const std::uint8_t bytes[8] = {0x30, 0x81, 0x11, 0xDE, 0xAD, 0xBE, 0xEF, 0x01};
  std::memcpy(f.data, bytes, 8);
  Emcy e;
  ASSERT_EQ(decode_emcy(f, e), EmcyResult::kOk);
  EXPECT_EQ(e.node, 0x0A);
  EXPECT_EQ(e.error_code, 0x8130);  // heartbeat error
  EXPECT_EQ(e.error_register, error_register::kGeneric | error_register::kCommunication);
  const std::uint8_t mfr[5] = {0xDE, 0xAD, 0xBE, 0xEF, 0x01};
  EXPECT_EQ(std::memcmp(e.manufacturer, mfr, 5), 0);
}

TEST(Emcy, BuildDecodeRoundTrip) {
  const std::uint8_t mfr[5] = {1, 2, 3, 4, 5};
  const CanFrame f = make_emcy_frame(0x7F, 0x3210, error_register::kVoltage, mfr);
  EXPECT_EQ(f.id, 0x0FFU);
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.data[0], 0x10);
  EXPECT_EQ(f.data[1], 0x32);
  Emcy e;
  ASSERT_EQ(decode_emcy(f, e), EmcyResult::kOk);
  EXPECT_EQ(e.node, 0x7F);
  EXPECT_EQ(e.error_code, 0x3210);
  EXPECT_EQ(e.error_register, 0x04);
  EXPECT_EQ(e.manufacturer[4], 5);
}

TEST(Emcy, RejectsSyncShortAndOtherIds) {
  Emcy e;
  e.error_code = 0x1234;
  EXPECT_EQ(decode_emcy(make_frame(0x080, 8), e), EmcyResult::kNotEmcy);  // SYNC, not EMCY of node 0
  EXPECT_EQ(decode_emcy(make_frame(0x181, 8), e), EmcyResult::kNotEmcy);
  EXPECT_EQ(decode_emcy(make_frame(0x081, 7), e), EmcyResult::kBadLength);
  EXPECT_EQ(decode_emcy(make_frame(0x081, 0), e), EmcyResult::kBadLength);
  EXPECT_EQ(e.error_code, 0x1234);
}

TEST(Emcy, ErrorCodeTexts) {
  // CiA 301 table 21 classes and the communication codes.
  EXPECT_STREQ(emcy_error_text(0x0000), "error reset or no error");
  EXPECT_STREQ(emcy_error_text(0x1000), "generic error");
  EXPECT_STREQ(emcy_error_text(0x2000), "current");
  EXPECT_STREQ(emcy_error_text(0x2310), "continuous over-current (output)");
  EXPECT_STREQ(emcy_error_text(0x2345), "current, device output side");
  EXPECT_STREQ(emcy_error_text(0x3000), "voltage");
  EXPECT_STREQ(emcy_error_text(0x3210), "DC link over-voltage");
  EXPECT_STREQ(emcy_error_text(0x4000), "temperature");
  EXPECT_STREQ(emcy_error_text(0x4210), "device temperature");
  EXPECT_STREQ(emcy_error_text(0x5530), "device hardware");
  EXPECT_STREQ(emcy_error_text(0x6000), "device software");
  EXPECT_STREQ(emcy_error_text(0x7000), "additional modules");
  EXPECT_STREQ(emcy_error_text(0x8000), "monitoring");
  EXPECT_STREQ(emcy_error_text(0x8100), "communication");
  EXPECT_STREQ(emcy_error_text(0x8110), "CAN overrun (objects lost)");
  EXPECT_STREQ(emcy_error_text(0x8120), "CAN in error passive mode");
  EXPECT_STREQ(emcy_error_text(0x8130), "life guard error or heartbeat error");
  EXPECT_STREQ(emcy_error_text(0x8140), "recovered from bus off");
  EXPECT_STREQ(emcy_error_text(0x8210), "PDO not processed due to length error");
  EXPECT_STREQ(emcy_error_text(0x8611), "monitoring");
  EXPECT_STREQ(emcy_error_text(0x9000), "external error");
  EXPECT_STREQ(emcy_error_text(0xF000), "additional functions");
  EXPECT_STREQ(emcy_error_text(0xFF00), "device specific");
  EXPECT_STREQ(emcy_error_text(0xFF42), "device specific");
  EXPECT_STREQ(emcy_error_text(0xA000), "unknown error code");
  for (std::uint32_t c = 0; c <= 0xFFFF; ++c) ASSERT_NE(emcy_error_text(static_cast<std::uint16_t>(c)), nullptr);
}

TEST(Emcy, DecodeDoesNotAllocate) {
  const std::uint8_t mfr[5] = {};
  const CanFrame f = make_emcy_frame(2, 0x8120, 0x11, mfr);
  Emcy e;
  int ok = 0;
  {
    test::NoAllocScope guard;
    for (int i = 0; i < 1000; ++i) {
      if (decode_emcy(f, e) == EmcyResult::kOk) ++ok;
      (void)emcy_error_text(e.error_code);
    }
  }
  EXPECT_EQ(ok, 1000);
}

}  // namespace
}  // namespace tensorhap::canopen
