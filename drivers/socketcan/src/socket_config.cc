#include "tensorhap/socketcan/socket_config.h"

#include <linux/can.h>
#include <net/if.h>

#include <cstdio>
#include <stdexcept>

namespace tensorhap::socketcan {
namespace {

std::string hex(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%X", v);
  return buf;
}

[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument("SocketConfig." + what); }

}  // namespace

void validate(const SocketConfig& config) {
  const std::string& name = config.interface;
  if (name.empty() || name.size() >= IFNAMSIZ) {
    fail("interface must be 1.." + std::to_string(IFNAMSIZ - 1) + " characters, got '" + name + "'");
  }
  for (char c : name) {
    if (c == '/' || c == ':' || c <= ' ' || c == 0x7F) fail("interface '" + name + "' has a character not allowed");
  }
  if (config.filters.size() > kMaxFilters) {
    fail("filters: at most " + std::to_string(kMaxFilters) + " (CAN_RAW_FILTER_MAX), got " +
         std::to_string(config.filters.size()));
  }
  constexpr std::uint32_t kIdBits = CAN_SFF_MASK | CAN_INV_FILTER;
  constexpr std::uint32_t kMaskBits = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
  for (std::size_t i = 0; i < config.filters.size(); ++i) {
    const Filter& f = config.filters[i];
    const std::string at = "filters[" + std::to_string(i) + "]";
    if ((f.id & ~kIdBits) != 0) fail(at + ".id " + hex(f.id) + " is not an 11-bit id (0..0x7FF, or CAN_INV_FILTER)");
    if ((f.mask & ~kMaskBits) != 0) {
      fail(at + ".mask " + hex(f.mask) + " has bits outside 0x7FF | CAN_EFF_FLAG | CAN_RTR_FLAG");
    }
    // An id bit the mask does not look at is almost always a typo (e.g. id 0x181 with mask 0x780).
    if ((f.id & CAN_SFF_MASK & ~f.mask) != 0) {
      fail(at + ".id " + hex(f.id) + " has bits outside its mask " + hex(f.mask));
    }
  }
  if (config.receive_buffer_bytes < 0) {
    fail("receive_buffer_bytes must be >= 0 (0 = kernel default), got " + std::to_string(config.receive_buffer_bytes));
  }
  if (config.busy_fault_streak == 0) fail("busy_fault_streak must be >= 1, got 0");
}

}  // namespace tensorhap::socketcan
