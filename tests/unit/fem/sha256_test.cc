// SHA-256 against the FIPS 180-4 / NIST vectors, padding boundaries, incremental use and files.
#include "tensorhap/util/sha256.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "tensorhap/util/error.h"

namespace {

using tensorhap::Sha256;
using tensorhap::sha256_file;
using tensorhap::sha256_hex;

TEST(Sha256, StandardVectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(
      sha256_hex("abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmnopqklmnopqrlmnopqrs"
                 "mnopqrstnopqrstu"),
      "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1");
  EXPECT_EQ(sha256_hex("The quick brown fox jumps over the lazy dog"),
            "d7a8fbb307d7809469ca9abcb0082e4f8d5651e46d3cdb762d02d0bf37c9e592");
}

TEST(Sha256, MillionA) {
  EXPECT_EQ(sha256_hex(std::string(1000000, 'a')), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  Sha256 h;  // the same in uneven pieces
  for (int i = 0; i < 1000; ++i) h.update(std::string(i % 2 ? 999 : 1001, 'a'));
  EXPECT_EQ(h.final_hex(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

std::string pattern(std::size_t n) {
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += static_cast<char>((i * 7 + 3) % 256);
  return s;
}

TEST(Sha256, PaddingBoundaries) {
  // Lengths around the 55/56-byte padding split and the block size; expected values from Python's hashlib.
  const std::pair<std::size_t, const char*> cases[] = {
      {55, "e7313d333c272e639f790978283f9eb392e843d0f29b7016828bb1daa4aac70b"},
      {56, "4324d65f3c103567f5589c710bc08f8523f929a9272e3af36fc968e52abc6c27"},
      {63, "81c80242132f230c3bd41b3e63bbcff16107339549214a99614ff26664625055"},
      {64, "39e3d7b6b5d075d37d053ad89b24b41bef4f3c29760c84447cab3f3be1882241"},
      {65, "aacca6ff74fdbb296d165a45cecfa04e5127bc008770fbbdd48006f2d2fae95e"},
      {119, "9ce7368e4daf32341631b492e80359dc9f594b48453cd0dd5bf0b19279cc177e"},
      {120, "7836b787757e95e58b3ca5aec90b1b004e8deba1e50e9675af9cabf1a13a04b5"},
      {128, "d2742f1f4ac6bb7ca2b239ee18402ba8b3f9f8e652d2a72973c2b9ba11c08cf6"},
  };
  for (const auto& [n, hex] : cases) EXPECT_EQ(sha256_hex(pattern(n)), hex) << n;
}

TEST(Sha256, IncrementalEqualsOneShot) {
  for (std::size_t n = 0; n <= 200; n += 7) {
    const std::string s = pattern(n);
    const std::string want = sha256_hex(s);
    for (std::size_t cut = 0; cut <= n; cut += 5) {
      Sha256 h;
      h.update(std::string_view(s).substr(0, cut));
      h.update(s.data() + cut, n - cut);
      EXPECT_EQ(h.final_hex(), want) << n << " cut " << cut;
    }
  }
}

TEST(Sha256, FinalHexIsARunningDigest) {
  Sha256 h;
  h.update("ab");
  EXPECT_EQ(h.final_hex(), sha256_hex("ab"));
  EXPECT_EQ(h.final_hex(), sha256_hex("ab"));  // unchanged by asking
  h.update("c");
  EXPECT_EQ(h.final_hex(), sha256_hex("abc"));
  const auto d = h.digest();
  static const char kHex[] = "0123456789abcdef";
  std::string hex;
  for (auto b : d) hex += std::string{kHex[b >> 4], kHex[b & 15]};
  EXPECT_EQ(hex, h.final_hex());
}

TEST(Sha256, Files) {
  // The committed liver mesh, against the hash recorded in tests/data/meshes/SOURCES.md.
  EXPECT_EQ(sha256_file(std::string(TENSORHAP_TEST_DATA) + "/meshes/liver.msh"),
            "220e9e2dc51fe511cd185a29085f3fc373d258e613c3e86d86c790268d9c8ed5");
  const auto dir = std::filesystem::temp_directory_path() / ("tensorhap_sha256_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string big = pattern(200000);  // several read chunks
  std::ofstream(dir / "big.bin", std::ios::binary) << big;
  EXPECT_EQ(sha256_file(dir / "big.bin"), sha256_hex(big));
  std::ofstream(dir / "empty.bin", std::ios::binary).close();
  EXPECT_EQ(sha256_file(dir / "empty.bin"), sha256_hex(""));
  try {
    sha256_file(dir / "missing.bin");
    ADD_FAILURE() << "no InputError";
  } catch (const tensorhap::InputError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "missing.bin").string() + ": cannot open: No such file or directory");
  }
  try {
    sha256_file(dir);
    ADD_FAILURE() << "no InputError";
  } catch (const tensorhap::InputError& e) {
    EXPECT_EQ(std::string(e.what()), dir.string() + ": cannot read: is a directory");
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
