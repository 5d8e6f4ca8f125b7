// A classic CAN frame as the CANopen protocol core sees it: 11-bit identifier, 0..8 data bytes. Plain data, so the
// SocketCAN layer can copy it to and from struct can_frame without the core knowing about sockets.
#pragma once

#include <cstdint>

namespace tensorhap::canopen {

struct CanFrame {
  std::uint32_t id;      ///< 11-bit identifier (COB-ID), 0..0x7FF
  std::uint8_t len;      ///< data length, 0..8
  std::uint8_t data[8];  ///< bytes past len are zero in frames this library builds
};

/// A zeroed frame with the given id and length (len is clamped to 8). RT-safe.
constexpr CanFrame make_frame(std::uint32_t id, std::uint8_t len) noexcept {
  CanFrame f{};
  f.id = id;
  f.len = len > 8 ? std::uint8_t{8} : len;
  return f;
}

// Little-endian field access (CANopen is little-endian on the wire, CiA 301 7.1.2). No bounds checks: callers
// check frame.len first.
constexpr void put_u16(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFFU);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
constexpr void put_u32(std::uint8_t* p, std::uint32_t v) noexcept {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFFU);
}
constexpr std::uint16_t get_u16(const std::uint8_t* p) noexcept {
  return static_cast<std::uint16_t>(p[0] | (static_cast<std::uint16_t>(p[1]) << 8));
}
constexpr std::uint32_t get_u32(const std::uint8_t* p) noexcept {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
constexpr void put_i16(std::uint8_t* p, std::int16_t v) noexcept { put_u16(p, static_cast<std::uint16_t>(v)); }
constexpr void put_i32(std::uint8_t* p, std::int32_t v) noexcept { put_u32(p, static_cast<std::uint32_t>(v)); }
constexpr std::int16_t get_i16(const std::uint8_t* p) noexcept { return static_cast<std::int16_t>(get_u16(p)); }
constexpr std::int32_t get_i32(const std::uint8_t* p) noexcept { return static_cast<std::int32_t>(get_u32(p)); }

}  // namespace tensorhap::canopen
