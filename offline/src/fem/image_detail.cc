#include "image_detail.h"

#include <zlib.h>

#include <Eigen/LU>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <system_error>

#include "tensorhap/util/error.h"

namespace tensorhap::fem::image_detail {

std::size_t scalar_size(Scalar s) {
  switch (s) {
    case Scalar::kInt8:
    case Scalar::kUInt8:
      return 1;
    case Scalar::kInt16:
    case Scalar::kUInt16:
      return 2;
    case Scalar::kInt32:
    case Scalar::kUInt32:
    case Scalar::kFloat:
      return 4;
    case Scalar::kInt64:
    case Scalar::kUInt64:
    case Scalar::kDouble:
      return 8;
  }
  return 1;
}

const char* scalar_name(Scalar s) {
  switch (s) {
    case Scalar::kInt8:
      return "int8";
    case Scalar::kUInt8:
      return "uint8";
    case Scalar::kInt16:
      return "int16";
    case Scalar::kUInt16:
      return "uint16";
    case Scalar::kInt32:
      return "int32";
    case Scalar::kUInt32:
      return "uint32";
    case Scalar::kInt64:
      return "int64";
    case Scalar::kUInt64:
      return "uint64";
    case Scalar::kFloat:
      return "float";
    case Scalar::kDouble:
      return "double";
  }
  return "?";
}

Line line_at(std::string_view bytes, std::size_t pos, std::size_t number) {
  const std::size_t nl = bytes.find('\n', pos);
  const std::size_t end = nl == std::string_view::npos ? bytes.size() : nl;
  std::string_view text = bytes.substr(pos, end - pos);
  if (!text.empty() && text.back() == '\r') text.remove_suffix(1);
  return {text, number, nl == std::string_view::npos ? bytes.size() : nl + 1};
}

std::string_view trim(std::string_view s) {
  const auto ws = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f'; };
  while (!s.empty() && ws(s.front())) s.remove_prefix(1);
  while (!s.empty() && ws(s.back())) s.remove_suffix(1);
  return s;
}

std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return r;
}

std::vector<std::string_view> split_ws(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
    const std::size_t b = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t') ++i;
    if (i > b) out.push_back(s.substr(b, i - b));
  }
  return out;
}

namespace {
// from_chars takes no leading '+'; strip one, but not in front of another sign.
bool strip_plus(std::string_view* s) {
  if (!s->empty() && s->front() == '+') {
    s->remove_prefix(1);
    if (!s->empty() && (s->front() == '+' || s->front() == '-')) return false;
  }
  return !s->empty();
}
}  // namespace

bool parse_double(std::string_view s, double* out) {
  if (!strip_plus(&s)) return false;
  double v = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return false;
  *out = v;
  return true;
}

bool parse_int(std::string_view s, long long* out) {
  if (!strip_plus(&s)) return false;
  long long v = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return false;
  *out = v;
  return true;
}

std::string fmt(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string quote(std::string_view s) {
  constexpr std::size_t kMax = 60;
  std::string r;
  for (std::size_t i = 0; i < s.size() && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    r += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (s.size() > kMax) r += "...";
  return r;
}

std::uint64_t check_dims(const std::array<long long, 3>& sizes, const std::string& name, std::size_t line,
                         const char* field, std::array<int, 3>* dims) {
  std::uint64_t n = 1;
  for (int a = 0; a < 3; ++a) {
    if (sizes[a] < 1)
      throw InputError(where(name, line,
                             std::string(field) + ": axis " + std::to_string(a) + " has size " +
                                 std::to_string(sizes[a]) + "; every size must be >= 1"));
    // Checked per axis so the product below cannot overflow.
    if (static_cast<std::uint64_t>(sizes[a]) > kMaxVoxels || (n *= static_cast<std::uint64_t>(sizes[a])) > kMaxVoxels)
      throw InputError(where(name, line,
                             std::string(field) + ": " + std::to_string(sizes[0]) + "x" + std::to_string(sizes[1]) +
                                 "x" + std::to_string(sizes[2]) + " voxels is more than the " +
                                 std::to_string(kMaxVoxels) + " supported"));
    (*dims)[a] = static_cast<int>(sizes[a]);
  }
  return n;
}

std::string dims_text(const std::array<int, 3>& dims) {
  return std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" + std::to_string(dims[2]);
}

std::string read_file(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) throw InputError(where(name, 0, "cannot open: no such file"));
  if (!std::filesystem::is_regular_file(st)) throw InputError(where(name, 0, "cannot read: not a regular file"));
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(name.c_str(), "rb"), &std::fclose);
  if (!f) throw InputError(where(name, 0, std::string("cannot open: ") + std::strerror(errno)));
  std::string out;
  char buf[1 << 16];
  for (;;) {
    const std::size_t got = std::fread(buf, 1, sizeof buf, f.get());
    out.append(buf, got);
    if (got < sizeof buf) break;
  }
  if (std::ferror(f.get())) throw InputError(where(name, 0, std::string("cannot read: ") + std::strerror(errno)));
  return out;
}

namespace {
struct InflateGuard {
  z_stream* zs;
  ~InflateGuard() { inflateEnd(zs); }
};
}  // namespace

std::string inflate_capped(std::string_view in, std::size_t limit, const std::string& name, const char* what) {
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) throw InputError(where(name, 0, std::string(what) + ": zlib init failed"));
  InflateGuard guard{&zs};
  constexpr std::size_t kChunk = std::size_t{1} << 30;  // zlib counts in uInt
  std::string out;
  std::size_t in_off = 0;
  while (out.size() < limit) {
    if (zs.avail_in == 0 && in_off < in.size()) {
      const std::size_t n = std::min(in.size() - in_off, kChunk);
      zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data() + in_off));
      zs.avail_in = static_cast<uInt>(n);
      in_off += n;
    }
    const std::size_t have = out.size();
    // Grow geometrically rather than reserving `limit` up front: the header may claim far more than the stream has.
    const std::size_t grow = std::min({limit - have, std::max<std::size_t>(have, 1 << 16), kChunk});
    out.resize(have + grow);
    zs.next_out = reinterpret_cast<Bytef*>(out.data() + have);
    zs.avail_out = static_cast<uInt>(grow);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    out.resize(have + (grow - zs.avail_out));
    if (rc == Z_STREAM_END) {
      // Another gzip member may follow (gzip files can be concatenated); anything else is trailing data.
      const std::size_t rest_at = in_off - zs.avail_in;
      if (rest_at + 1 < in.size() && static_cast<unsigned char>(in[rest_at]) == 0x1f &&
          static_cast<unsigned char>(in[rest_at + 1]) == 0x8b && inflateReset(&zs) == Z_OK)
        continue;
      break;
    }
    if (rc == Z_BUF_ERROR && zs.avail_in == 0 && in_off >= in.size()) break;  // truncated: the caller says short
    if (rc != Z_OK && rc != Z_BUF_ERROR)
      throw InputError(where(name, 0, std::string(what) + " data is corrupt: " + (zs.msg ? zs.msg : "inflate failed")));
  }
  return out;
}

void throw_short(const std::string& name, const std::string& holds, std::uint64_t have, const std::array<int, 3>& dims,
                 Scalar type, std::uint64_t need, long long byte_skip) {
  std::string msg = holds + " " + std::to_string(have) + " bytes, dims " + dims_text(dims) + " of " +
                    scalar_name(type) + " need " + std::to_string(need);
  if (byte_skip > 0) msg += " after skipping " + std::to_string(byte_skip) + " bytes";
  throw InputError(where(name, 0, msg));
}

namespace {

std::uint16_t bswap(std::uint16_t v) { return static_cast<std::uint16_t>((v >> 8) | (v << 8)); }
std::uint32_t bswap(std::uint32_t v) { return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24); }
std::uint64_t bswap(std::uint64_t v) {
  return (std::uint64_t{bswap(static_cast<std::uint32_t>(v))} << 32) | bswap(static_cast<std::uint32_t>(v >> 32));
}

template <class U>
U load(const char* p, bool swap) {
  U u;
  std::memcpy(&u, p, sizeof u);
  if constexpr (sizeof(U) > 1) {
    if (swap) u = bswap(u);
  }
  return u;
}

[[noreturn]] void throw_voxel(const std::string& name, const std::array<int, 3>& dims, std::size_t index, double v) {
  const std::size_t nx = static_cast<std::size_t>(dims[0]), ny = static_cast<std::size_t>(dims[1]);
  const std::string ijk =
      std::to_string(index % nx) + ", " + std::to_string(index / nx % ny) + ", " + std::to_string(index / nx / ny);
  const std::string why = std::isfinite(v) ? " does not fit a float" : ": grey levels must be finite";
  throw InputError(where(name, 0, "voxel (" + ijk + ") = " + fmt(v) + why));
}

float to_grey(double v, const std::string& name, const std::array<int, 3>& dims, std::size_t index) {
  if (!std::isfinite(v) || std::fabs(v) > std::numeric_limits<float>::max()) throw_voxel(name, dims, index, v);
  return static_cast<float>(v);
}

std::size_t voxel_count(const std::array<int, 3>& dims) {
  return static_cast<std::size_t>(dims[0]) * static_cast<std::size_t>(dims[1]) * static_cast<std::size_t>(dims[2]);
}

}  // namespace

std::vector<float> decode_binary(std::string_view bytes, Scalar type, bool big_endian, const std::array<int, 3>& dims,
                                 const std::string& name) {
  const std::size_t n = voxel_count(dims);
  const std::size_t sz = scalar_size(type);
  if (bytes.size() / sz < n) throw_short(name, "data holds", bytes.size(), dims, type, std::uint64_t{n} * sz, 0);
  const bool swap = big_endian != (std::endian::native == std::endian::big);
  std::vector<float> out(n);
  const char* p = bytes.data();
  for (std::size_t i = 0; i < n; ++i, p += sz) {
    switch (type) {
      case Scalar::kInt8:
        out[i] = static_cast<float>(static_cast<std::int8_t>(load<std::uint8_t>(p, swap)));
        break;
      case Scalar::kUInt8:
        out[i] = static_cast<float>(load<std::uint8_t>(p, swap));
        break;
      case Scalar::kInt16:
        out[i] = static_cast<float>(static_cast<std::int16_t>(load<std::uint16_t>(p, swap)));
        break;
      case Scalar::kUInt16:
        out[i] = static_cast<float>(load<std::uint16_t>(p, swap));
        break;
      case Scalar::kInt32:
        out[i] = static_cast<float>(static_cast<std::int32_t>(load<std::uint32_t>(p, swap)));
        break;
      case Scalar::kUInt32:
        out[i] = static_cast<float>(load<std::uint32_t>(p, swap));
        break;
      case Scalar::kInt64:
        out[i] = static_cast<float>(static_cast<std::int64_t>(load<std::uint64_t>(p, swap)));
        break;
      case Scalar::kUInt64:
        out[i] = static_cast<float>(load<std::uint64_t>(p, swap));
        break;
      case Scalar::kFloat: {
        const float v = std::bit_cast<float>(load<std::uint32_t>(p, swap));
        if (!std::isfinite(v)) throw_voxel(name, dims, i, v);
        out[i] = v;
        break;
      }
      case Scalar::kDouble:
        out[i] = to_grey(std::bit_cast<double>(load<std::uint64_t>(p, swap)), name, dims, i);
        break;
    }
  }
  return out;
}

std::vector<float> decode_ascii(std::string_view text, const std::array<int, 3>& dims, const std::string& name) {
  const std::size_t n = voxel_count(dims);
  const auto sep = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == ',' || c == '\v'; };
  std::vector<float> out;
  out.reserve(std::min(n, text.size() / 2 + 1));  // never trust the header for the allocation
  std::size_t i = 0;
  while (out.size() < n) {
    while (i < text.size() && sep(text[i])) ++i;
    if (i >= text.size()) break;
    const std::size_t b = i;
    while (i < text.size() && !sep(text[i])) ++i;
    const std::string_view tok = text.substr(b, i - b);
    double v = 0;
    if (!parse_double(tok, &v))
      throw InputError(
          where(name, 0, "ascii value " + std::to_string(out.size() + 1) + " '" + quote(tok) + "' is not a number"));
    out.push_back(to_grey(v, name, dims, out.size()));
  }
  if (out.size() < n)
    throw InputError(where(name, 0,
                           "ascii data holds " + std::to_string(out.size()) + " values, dims " + dims_text(dims) +
                               " need " + std::to_string(n)));
  return out;
}

void check_geometry(const Image3D& img, const std::string& name, std::size_t line) {
  if (!img.origin.allFinite()) throw InputError(where(name, line, "the origin must be finite"));
  // Bounds far outside any physical unit; inside them the 3x3 inverse in sample() cannot overflow.
  constexpr double kMin = 1e-30, kMax = 1e30;
  if (img.origin.cwiseAbs().maxCoeff() > kMax)
    throw InputError(where(name, line, "origin coordinate beyond 1e30 is out of range"));
  double scale = 1;
  for (int a = 0; a < 3; ++a) {
    const double len = img.directions.col(a).norm();
    if (!img.directions.col(a).allFinite() || !(len >= kMin && len <= kMax))
      throw InputError(where(name, line,
                             "axis " + std::to_string(a) + " step length " + fmt(len) +
                                 " is zero, non-finite or out of range [1e-30, 1e30]"));
    scale *= len;
  }
  const double det = img.directions.determinant();
  if (!(std::fabs(det) > 1e-12 * scale))
    throw InputError(where(name, line, "the axis directions are linearly dependent (degenerate voxel grid)"));
}

}  // namespace tensorhap::fem::image_detail
