// validate(SocketConfig): every rule, each with the field named in the message.
#include "tensorhap/socketcan/socket_config.h"

#include <linux/can.h>

#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

namespace tensorhap::socketcan {
namespace {

std::string error_of(const SocketConfig& c) {
  try {
    validate(c);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(SocketConfig, DefaultsAreValid) {
  const SocketConfig c;
  EXPECT_EQ(c.interface, "vcan0");
  EXPECT_TRUE(c.filters.empty());
  EXPECT_TRUE(c.error_frames);
  EXPECT_FALSE(c.receive_own);
  EXPECT_FALSE(c.fd);
  EXPECT_EQ(c.receive_buffer_bytes, 0);
  EXPECT_EQ(c.busy_fault_streak, 10U);
  EXPECT_NO_THROW(validate(c));
}

TEST(SocketConfig, InterfaceName) {
  SocketConfig c;
  c.interface = "";
  EXPECT_NE(error_of(c).find("SocketConfig.interface must be 1..15 characters"), std::string::npos) << error_of(c);
  c.interface = "can_interface_16";  // 16 characters: no room for the NUL in IFNAMSIZ
  EXPECT_NE(error_of(c).find("interface"), std::string::npos);
  c.interface = "can_interface15";
  EXPECT_EQ(error_of(c), "");
  for (const char* bad : {"can 0", "can/0", "can:0", "can\t0"}) {
    c.interface = bad;
    EXPECT_NE(error_of(c).find("has a character not allowed"), std::string::npos) << bad;
  }
}

TEST(SocketConfig, Filters) {
  SocketConfig c;
  c.filters = {{0x181, 0x7FF},
               {0x200, 0x780},
               {0x080, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG},
               {0x700 | CAN_INV_FILTER, 0x780},
               {0, 0}};
  EXPECT_EQ(error_of(c), "");
  c.filters = {{0x181, 0x7FF}, {0x800, 0x7FF}};
  EXPECT_EQ(error_of(c), "SocketConfig.filters[1].id 0x800 is not an 11-bit id (0..0x7FF, or CAN_INV_FILTER)");
  c.filters = {{0x181, 0x1FFFFFFF}};
  EXPECT_EQ(error_of(c),
            "SocketConfig.filters[0].mask 0x1FFFFFFF has bits outside 0x7FF | CAN_EFF_FLAG | CAN_RTR_FLAG");
  c.filters = {{0x181, 0x780}};
  EXPECT_EQ(error_of(c), "SocketConfig.filters[0].id 0x181 has bits outside its mask 0x780");
  c.filters.assign(kMaxFilters, Filter{0x181, 0x7FF});
  EXPECT_EQ(error_of(c), "");
  c.filters.push_back(Filter{0x181, 0x7FF});
  EXPECT_EQ(error_of(c), "SocketConfig.filters: at most 512 (CAN_RAW_FILTER_MAX), got 513");
}

TEST(SocketConfig, NumbersAndThrowsInvalidArgument) {
  SocketConfig c;
  c.receive_buffer_bytes = -1;
  EXPECT_EQ(error_of(c), "SocketConfig.receive_buffer_bytes must be >= 0 (0 = kernel default), got -1");
  c.receive_buffer_bytes = 4096;
  EXPECT_EQ(error_of(c), "");
  c.busy_fault_streak = 0;
  EXPECT_EQ(error_of(c), "SocketConfig.busy_fault_streak must be >= 1, got 0");
  EXPECT_THROW(validate(c), std::invalid_argument);
  c.busy_fault_streak = 1;
  EXPECT_NO_THROW(validate(c));
}

}  // namespace
}  // namespace tensorhap::socketcan
