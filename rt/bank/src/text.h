// Message building for the bank library: one-line, locale-independent, no iostreams.
#pragma once

#include <cerrno>
#include <concepts>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <system_error>

namespace tensorhap::bank::detail {

struct Hex {
  std::uint32_t v;
};

inline void append(std::string& s, std::string_view v) { s += v; }
inline void append(std::string& s, const char* v) { s += v; }
inline void append(std::string& s, const std::string& v) { s += v; }
template <std::integral T>
requires(!std::same_as<T, char> && !std::same_as<T, bool>) void append(std::string& s, T v) { s += std::to_string(v); }
inline void append(std::string& s, double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  s += b;
}
inline void append(std::string& s, float v) { append(s, static_cast<double>(v)); }
inline void append(std::string& s, Hex h) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%08X", static_cast<unsigned>(h.v));
  s += b;
}

/// Concatenates strings, integers, doubles and Hex into one string.
template <class... A>
std::string cat(const A&... a) {
  std::string s;
  (append(s, a), ...);
  return s;
}

/// The text of an errno value ("No space left on device"), thread-safe.
inline std::string errno_text(int e) { return std::generic_category().message(e); }

}  // namespace tensorhap::bank::detail
