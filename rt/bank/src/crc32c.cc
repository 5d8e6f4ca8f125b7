// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78, initial value and final xor 0xFFFFFFFF).
#include <array>
#include <cstdint>
#include <cstring>

#include "tensorhap/bank/bank.h"
#include "tensorhap/bank/detail/crc32c.h"

#if defined(__x86_64__)
#include <nmmintrin.h>
#define TENSORHAP_CRC32C_X86 1
#endif

namespace tensorhap::bank {
namespace {

constexpr std::uint32_t kPoly = 0x82F63B78u;
using Tables = std::array<std::array<std::uint32_t, 256>, 8>;

// t[0] is the classic byte table; t[s][i] is the CRC of byte i followed by s zero bytes, which lets the loop fold
// 8 input bytes with 8 independent look-ups (slicing-by-8).
constexpr Tables make_tables() {
  Tables t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) {
      c = (c >> 1) ^ ((c & 1u) ? kPoly : 0u);
    }
    t[0][i] = c;
  }
  for (std::size_t s = 1; s < 8; ++s) {
    for (std::size_t i = 0; i < 256; ++i) {
      t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xFFu];
    }
  }
  return t;
}

constexpr Tables kTables = make_tables();
static_assert(kTables[0][1] == 0xF26B8303u && kTables[0][128] == kPoly, "CRC-32C table");

#if TENSORHAP_CRC32C_X86
__attribute__((target("sse4.2"))) std::uint32_t crc32c_sse42(const std::uint8_t* p, std::size_t n,
                                                             std::uint32_t crc) noexcept {
  std::uint64_t c = static_cast<std::uint32_t>(~crc);
  for (; n >= 8; p += 8, n -= 8) {
    std::uint64_t w;
    std::memcpy(&w, p, 8);  // unaligned load
    c = _mm_crc32_u64(c, w);
  }
  auto c32 = static_cast<std::uint32_t>(c);
  for (; n > 0; ++p, --n) {
    c32 = _mm_crc32_u8(c32, *p);
  }
  return ~c32;
}
#endif

}  // namespace

namespace detail {

std::uint32_t crc32c_portable(const void* data, std::size_t bytes, std::uint32_t crc) noexcept {
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::uint32_t c = ~crc;
  for (; bytes >= 8; p += 8, bytes -= 8) {
    std::uint64_t w;
    std::memcpy(&w, p, 8);  // little-endian: the first byte is the low byte
    w ^= c;
    c = kTables[7][w & 0xFF] ^ kTables[6][(w >> 8) & 0xFF] ^ kTables[5][(w >> 16) & 0xFF] ^
        kTables[4][(w >> 24) & 0xFF] ^ kTables[3][(w >> 32) & 0xFF] ^ kTables[2][(w >> 40) & 0xFF] ^
        kTables[1][(w >> 48) & 0xFF] ^ kTables[0][w >> 56];
  }
  for (; bytes > 0; ++p, --bytes) {
    c = kTables[0][(c ^ *p) & 0xFFu] ^ (c >> 8);
  }
  return ~c;
}

bool crc32c_hardware_available() noexcept {
#if TENSORHAP_CRC32C_X86
  static const bool available = __builtin_cpu_supports("sse4.2");
  return available;
#else
  return false;
#endif
}

std::uint32_t crc32c_hardware(const void* data, std::size_t bytes, std::uint32_t crc) noexcept {
#if TENSORHAP_CRC32C_X86
  return crc32c_sse42(static_cast<const std::uint8_t*>(data), bytes, crc);
#else
  return crc32c_portable(data, bytes, crc);
#endif
}

}  // namespace detail

std::uint32_t crc32c(const void* data, std::size_t bytes, std::uint32_t crc) noexcept {
  if (detail::crc32c_hardware_available()) {
    return detail::crc32c_hardware(data, bytes, crc);
  }
  return detail::crc32c_portable(data, bytes, crc);
}

}  // namespace tensorhap::bank
