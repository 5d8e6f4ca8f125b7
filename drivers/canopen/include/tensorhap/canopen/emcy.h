// EMCY (emergency object, CiA 301 7.2.7): decode of a drive's emergency message and short texts for its error
// code. Pure functions: RT-safe, no allocation; texts are string literals.
#pragma once

#include <cstdint>

#include "tensorhap/canopen/can_frame.h"

namespace tensorhap::canopen {

/// Bits of the error register 0x1001, sent in byte 2 of every EMCY (CiA 301 7.5.2.2).
namespace error_register {
inline constexpr std::uint8_t kGeneric = 0x01;
inline constexpr std::uint8_t kCurrent = 0x02;
inline constexpr std::uint8_t kVoltage = 0x04;
inline constexpr std::uint8_t kTemperature = 0x08;
inline constexpr std::uint8_t kCommunication = 0x10;
inline constexpr std::uint8_t kDeviceProfile = 0x20;
inline constexpr std::uint8_t kManufacturer = 0x80;
}  // namespace error_register

/// A few codes the master reacts to by number.
namespace emcy_code {
inline constexpr std::uint16_t kErrorReset = 0x0000;  ///< "error reset or no error": the node's errors cleared
inline constexpr std::uint16_t kGeneric = 0x1000;
inline constexpr std::uint16_t kCanOverrun = 0x8110;
inline constexpr std::uint16_t kCanErrorPassive = 0x8120;
inline constexpr std::uint16_t kLifeGuardOrHeartbeat = 0x8130;
inline constexpr std::uint16_t kRecoveredFromBusOff = 0x8140;
inline constexpr std::uint16_t kPdoLengthError = 0x8210;
inline constexpr std::uint16_t kRpdoTimeout = 0x8250;
inline constexpr std::uint16_t kDeviceSpecific = 0xFF00;
}  // namespace emcy_code

struct Emcy {
  std::uint8_t node = 0;
  std::uint16_t error_code = 0;       ///< bytes 0..1, little-endian
  std::uint8_t error_register = 0;    ///< byte 2 (0x1001)
  std::uint8_t manufacturer[5] = {};  ///< bytes 3..7, manufacturer-specific
};

enum class EmcyResult : std::uint8_t {
  kOk,
  kNotEmcy,    ///< id is not 0x081..0x0FF
  kBadLength,  ///< an EMCY has exactly 8 data bytes
};

/// Decodes an EMCY frame; on anything but kOk, out is unchanged. RT-safe.
EmcyResult decode_emcy(const CanFrame& frame, Emcy& out) noexcept;

/// Builds an EMCY (for the rig simulator and tests). node must be 1..127. RT-safe.
CanFrame make_emcy_frame(std::uint8_t node, std::uint16_t error_code, std::uint8_t error_register,
                         const std::uint8_t manufacturer[5]) noexcept;

/// Short text for an error code: the exact code where it is one of the common CiA 301 / 402 codes, otherwise its
/// class (0x2xxx "current", 0x81xx "communication", ...). RT-safe: returns a string literal, never null.
const char* emcy_error_text(std::uint16_t error_code) noexcept;

}  // namespace tensorhap::canopen
