// The two CRC-32C implementations behind tensorhap::bank::crc32c, exposed so tests can check that they agree.
// Not part of the stable API.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tensorhap::bank::detail {

/// Table-driven CRC-32C (slicing-by-8, tables built at compile time). Any CPU. RT-safe.
std::uint32_t crc32c_portable(const void* data, std::size_t bytes, std::uint32_t crc = 0) noexcept;

/// True when the CPU has the SSE4.2 crc32 instruction (always false off x86).
bool crc32c_hardware_available() noexcept;

/// CRC-32C with the SSE4.2 crc32 instruction. Call only when crc32c_hardware_available(); off x86 it is the
/// portable version. RT-safe.
std::uint32_t crc32c_hardware(const void* data, std::size_t bytes, std::uint32_t crc = 0) noexcept;

}  // namespace tensorhap::bank::detail
