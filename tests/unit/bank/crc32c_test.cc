// CRC-32C: published check values, chaining, and agreement of the table and SSE4.2 paths.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/bank/detail/crc32c.h"

namespace tb = tensorhap::bank;

namespace {

std::uint32_t crc(const std::string& s) { return tb::crc32c(s.data(), s.size()); }

TEST(Crc32c, CheckValue) {
  EXPECT_EQ(crc("123456789"), 0xE3069283u);
  EXPECT_EQ(tb::detail::crc32c_portable("123456789", 9), 0xE3069283u);
  if (tb::detail::crc32c_hardware_available()) {
    EXPECT_EQ(tb::detail::crc32c_hardware("123456789", 9), 0xE3069283u);
  }
}

TEST(Crc32c, KnownVectors) {
  // RFC 3720 (iSCSI), appendix B.4.
  EXPECT_EQ(crc(""), 0u);
  EXPECT_EQ(crc(std::string(32, '\0')), 0x8A9136AAu);
  EXPECT_EQ(crc(std::string(32, '\xff')), 0x62A8AB43u);
  std::string inc(32, '\0'), dec(32, '\0');
  for (int i = 0; i < 32; ++i) {
    inc[i] = static_cast<char>(i);
    dec[i] = static_cast<char>(31 - i);
  }
  EXPECT_EQ(crc(inc), 0x46DD794Eu);
  EXPECT_EQ(crc(dec), 0x113FDB5Cu);
}

TEST(Crc32c, ChainingEqualsOneShot) {
  std::mt19937_64 rng(7);
  std::vector<std::uint8_t> buf(4099);
  for (auto& b : buf) {
    b = static_cast<std::uint8_t>(rng());
  }
  const std::uint32_t whole = tb::crc32c(buf.data(), buf.size());
  for (std::size_t cut : {std::size_t{0}, std::size_t{1}, std::size_t{7}, std::size_t{8}, std::size_t{13},
                          std::size_t{1024}, std::size_t{4098}, buf.size()}) {
    const std::uint32_t a = tb::crc32c(buf.data(), cut);
    EXPECT_EQ(tb::crc32c(buf.data() + cut, buf.size() - cut, a), whole) << "cut at " << cut;
  }
  // Many small pieces.
  std::uint32_t c = 0;
  for (std::size_t i = 0; i < buf.size(); i += 3) {
    c = tb::crc32c(buf.data() + i, std::min<std::size_t>(3, buf.size() - i), c);
  }
  EXPECT_EQ(c, whole);
}

TEST(Crc32c, PathsAgreeOnRandomBuffers) {
  if (!tb::detail::crc32c_hardware_available()) {
    GTEST_SKIP() << "no SSE4.2 on this CPU";
  }
  std::mt19937_64 rng(11);
  std::vector<std::uint8_t> buf(1 << 16);
  for (auto& b : buf) {
    b = static_cast<std::uint8_t>(rng());
  }
  for (int trial = 0; trial < 2000; ++trial) {
    // Random start (so every alignment is covered), random length (short tails and long runs), random seed crc.
    const std::size_t start = rng() % 64;
    const std::size_t len = trial < 200 ? static_cast<std::size_t>(trial) : rng() % (buf.size() - 64);
    const auto seed = static_cast<std::uint32_t>(rng());
    ASSERT_EQ(tb::detail::crc32c_portable(buf.data() + start, len, seed),
              tb::detail::crc32c_hardware(buf.data() + start, len, seed))
        << "start " << start << " len " << len;
  }
}

TEST(Crc32c, DetectsEverySingleBitFlip) {
  std::vector<std::uint8_t> buf(256);
  for (std::size_t i = 0; i < buf.size(); ++i) {
    buf[i] = static_cast<std::uint8_t>(i * 31);
  }
  const std::uint32_t ref = tb::crc32c(buf.data(), buf.size());
  for (std::size_t bit = 0; bit < 8 * buf.size(); ++bit) {
    buf[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    ASSERT_NE(tb::crc32c(buf.data(), buf.size()), ref) << "bit " << bit;
    buf[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
  }
}

}  // namespace
