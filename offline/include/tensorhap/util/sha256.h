// SHA-256 (FIPS 180-4): content hashes that tie a bank to the exact mesh, image and scene it was built from.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace tensorhap {

/// Incremental SHA-256. update() any number of times; final_hex() gives the digest of everything so far without
/// changing the state, so hashing can go on afterwards (a running digest).
class Sha256 {
 public:
  Sha256();
  void update(std::string_view bytes);
  void update(const void* data, std::size_t size);
  std::array<std::uint8_t, 32> digest() const;
  /// 64 lowercase hex digits.
  std::string final_hex() const;

 private:
  void compress(const std::uint8_t* block);

  std::array<std::uint32_t, 8> h_;
  std::array<std::uint8_t, 64> buf_{};
  std::size_t buf_len_ = 0;
  std::uint64_t total_ = 0;  // bytes
};

/// 64 lowercase hex digits of SHA-256(bytes).
std::string sha256_hex(std::string_view bytes);

/// SHA-256 of a file's contents, read in chunks. Throws InputError naming the file if it cannot be read.
std::string sha256_file(const std::filesystem::path& path);

}  // namespace tensorhap
