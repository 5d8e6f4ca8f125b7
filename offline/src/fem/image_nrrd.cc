// NRRD reader (http://teem.sourceforge.net/nrrd/format.html), restricted to what a scalar 3D grey image uses.
#include <map>
#include <optional>
#include <utility>

#include "image_detail.h"
#include "tensorhap/fem/image.h"
#include "tensorhap/util/error.h"

namespace tensorhap::fem {

namespace {

using image_detail::Scalar;

struct Field {
  std::string value;
  std::size_t line;
};

enum class Encoding { kRaw, kGzip, kAscii, kHex };

// Field identifiers compared without case or spaces: teem accepts both "data file" and "datafile".
std::string field_key(std::string_view s) {
  std::string r;
  for (char c : image_detail::lower(s))
    if (c != ' ' && c != '\t') r += c;
  return r;
}

std::optional<Scalar> nrrd_type(std::string_view v) {
  std::string s;  // lowercased, single spaces: "unsigned  Short" == "unsigned short"
  for (auto t : image_detail::split_ws(v)) {
    if (!s.empty()) s += ' ';
    s += image_detail::lower(t);
  }
  static const std::pair<const char*, Scalar> kTypes[] = {
      {"signed char", Scalar::kInt8},
      {"int8", Scalar::kInt8},
      {"int8_t", Scalar::kInt8},
      {"uchar", Scalar::kUInt8},
      {"unsigned char", Scalar::kUInt8},
      {"uint8", Scalar::kUInt8},
      {"uint8_t", Scalar::kUInt8},
      {"short", Scalar::kInt16},
      {"short int", Scalar::kInt16},
      {"signed short", Scalar::kInt16},
      {"signed short int", Scalar::kInt16},
      {"int16", Scalar::kInt16},
      {"int16_t", Scalar::kInt16},
      {"ushort", Scalar::kUInt16},
      {"unsigned short", Scalar::kUInt16},
      {"unsigned short int", Scalar::kUInt16},
      {"uint16", Scalar::kUInt16},
      {"uint16_t", Scalar::kUInt16},
      {"int", Scalar::kInt32},
      {"signed int", Scalar::kInt32},
      {"int32", Scalar::kInt32},
      {"int32_t", Scalar::kInt32},
      {"uint", Scalar::kUInt32},
      {"unsigned int", Scalar::kUInt32},
      {"uint32", Scalar::kUInt32},
      {"uint32_t", Scalar::kUInt32},
      {"longlong", Scalar::kInt64},
      {"long long", Scalar::kInt64},
      {"long long int", Scalar::kInt64},
      {"signed long long", Scalar::kInt64},
      {"signed long long int", Scalar::kInt64},
      {"int64", Scalar::kInt64},
      {"int64_t", Scalar::kInt64},
      {"ulonglong", Scalar::kUInt64},
      {"unsigned long long", Scalar::kUInt64},
      {"unsigned long long int", Scalar::kUInt64},
      {"uint64", Scalar::kUInt64},
      {"uint64_t", Scalar::kUInt64},
      {"float", Scalar::kFloat},
      {"double", Scalar::kDouble},
  };
  for (const auto& [n, t] : kTypes)
    if (s == n) return t;
  return std::nullopt;
}

// Number of dimensions of a NRRD "space", 0 if unknown.
int space_dimension(std::string_view v) {
  const std::string s = image_detail::lower(image_detail::trim(v));
  static const char* const k3[] = {"right-anterior-superior",
                                   "ras",
                                   "left-anterior-superior",
                                   "las",
                                   "left-posterior-superior",
                                   "lps",
                                   "scanner-xyz",
                                   "3d-right-handed",
                                   "3d-left-handed"};
  static const char* const k4[] = {"right-anterior-superior-time",
                                   "rast",
                                   "left-anterior-superior-time",
                                   "last",
                                   "left-posterior-superior-time",
                                   "lpst",
                                   "scanner-xyz-time",
                                   "3d-right-handed-time",
                                   "3d-left-handed-time"};
  for (const char* n : k3)
    if (s == n) return 3;
  for (const char* n : k4)
    if (s == n) return 4;
  return 0;
}

class NrrdHeader {
 public:
  NrrdHeader(std::string name, std::map<std::string, Field> fields) : name_(std::move(name)), f_(std::move(fields)) {}

  const Field* get(const std::string& key) const {
    auto it = f_.find(key);
    return it == f_.end() ? nullptr : &it->second;
  }
  const Field& need(const std::string& key, const char* label) const {
    if (const Field* f = get(key)) return *f;
    throw InputError(where(name_, 0, std::string("missing field '") + label + "'"));
  }
  [[noreturn]] void fail(const Field& f, const std::string& what) const {
    throw InputError(where(name_, f.line, what));
  }

  long long integer(const Field& f, const char* label) const {
    long long v = 0;
    if (!image_detail::parse_int(image_detail::trim(f.value), &v))
      fail(f, std::string(label) + ": '" + image_detail::quote(f.value) + "' is not an integer");
    return v;
  }
  std::array<double, 3> numbers3(const Field& f, const char* label) const {
    const auto toks = image_detail::split_ws(f.value);
    if (toks.size() != 3)
      fail(f, std::string(label) + " has " + std::to_string(toks.size()) + " values, dimension is 3");
    std::array<double, 3> r{};
    for (int a = 0; a < 3; ++a)
      if (!image_detail::parse_double(toks[a], &r[a]))
        fail(f, std::string(label) + ": '" + image_detail::quote(toks[a]) + "' is not a number");
    return r;
  }
  // "(x,y,z) (x,y,z) none ...": each vector, or nullopt for "none".
  std::vector<std::optional<std::vector<double>>> vectors(const Field& f, const char* label) const {
    std::vector<std::optional<std::vector<double>>> out;
    std::string_view s = f.value;
    for (;;) {
      s = image_detail::trim(s);
      if (s.empty()) break;
      if (s.substr(0, 4) == "none" && (s.size() == 4 || s[4] == ' ' || s[4] == '\t')) {
        out.emplace_back(std::nullopt);
        s.remove_prefix(4);
        continue;
      }
      const std::size_t close = s.find(')');
      if (s.front() != '(' || close == std::string_view::npos)
        fail(f, std::string(label) + ": expected '(x,y,z)' or 'none', got '" + image_detail::quote(s) + "'");
      std::vector<double> v;
      std::string_view in = s.substr(1, close - 1);
      for (;;) {
        const std::size_t comma = in.find(',');
        const std::string_view tok = image_detail::trim(in.substr(0, comma));
        double x = 0;
        if (!image_detail::parse_double(tok, &x))
          fail(f, std::string(label) + ": '" + image_detail::quote(tok) + "' is not a number");
        v.push_back(x);
        if (comma == std::string_view::npos) break;
        in.remove_prefix(comma + 1);
      }
      out.emplace_back(std::move(v));
      s.remove_prefix(close + 1);
    }
    return out;
  }

 private:
  std::string name_;
  std::map<std::string, Field> f_;
};

std::string decode_hex(std::string_view text, const std::string& name) {
  std::string out;
  out.reserve(text.size() / 2);
  int hi = -1;
  for (char c : text) {
    int v;
    if (c >= '0' && c <= '9') {
      v = c - '0';
    } else if (c >= 'a' && c <= 'f') {
      v = c - 'a' + 10;
    } else if (c >= 'A' && c <= 'F') {
      v = c - 'A' + 10;
    } else if (c == ' ' || c == '\t' || c == '\n' || c == '\r') {
      continue;
    } else {
      throw InputError(
          where(name, 0, "hex data holds '" + image_detail::quote(std::string_view(&c, 1)) + "', not a hex digit"));
    }
    if (hi < 0) {
      hi = v;
    } else {
      out += static_cast<char>(hi * 16 + v);
      hi = -1;
    }
  }
  return out;
}

}  // namespace

Image3D read_nrrd(std::string_view bytes, const std::string& name, const std::filesystem::path& base_dir) {
  using namespace image_detail;
  if (bytes.empty()) throw InputError(where(name, 0, "empty file, not a NRRD image"));
  const Line first = line_at(bytes, 0, 1);
  if (first.text.size() != 8 || first.text.substr(0, 7) != "NRRD000" || first.text[7] < '1' || first.text[7] > '5')
    throw InputError(where(
        name, 1, "not a NRRD file: the first line must be NRRD0001 .. NRRD0005, got '" + quote(first.text) + "'"));

  // Header: fields up to the first empty line (attached data follows it) or the end of the file (.nhdr).
  std::map<std::string, Field> fields;
  std::size_t pos = first.next, number = 1, data_at = std::string_view::npos;
  while (pos < bytes.size()) {
    const Line l = line_at(bytes, pos, ++number);
    pos = l.next;
    if (l.text.empty()) {
      data_at = pos;
      break;
    }
    if (l.text.front() == '#') continue;
    const std::size_t colon = l.text.find(':');
    if (colon == std::string_view::npos || colon == 0)
      throw InputError(where(name, l.number, "expected 'field: value', got '" + quote(l.text) + "'"));
    if (colon + 1 < l.text.size() && l.text[colon + 1] == '=') continue;  // key:=value pairs carry no geometry
    const std::string key = field_key(l.text.substr(0, colon));
    auto [it, fresh] = fields.emplace(key, Field{std::string(trim(l.text.substr(colon + 1))), l.number});
    if (!fresh)
      throw InputError(where(name, l.number,
                             "field '" + quote(trim(l.text.substr(0, colon))) + "' given twice (first on line " +
                                 std::to_string(it->second.line) + ")"));
  }
  const NrrdHeader h(name, std::move(fields));

  const Field& dim = h.need("dimension", "dimension");
  if (const long long d = h.integer(dim, "dimension"); d != 3)
    h.fail(dim,
           "dimension " + std::to_string(d) + " is not supported: tensorhap reads scalar 3D images (dimension: 3)");

  const Field& typef = h.need("type", "type");
  const auto type = nrrd_type(typef.value);
  if (!type) {
    if (lower(trim(typef.value)) == "block") h.fail(typef, "type 'block' is not supported: voxels must be numbers");
    h.fail(typef, "unknown type '" + quote(typef.value) +
                      "' (expected e.g. uchar, uint8, short, int16, ushort, uint16, int, uint, float, double)");
  }

  Image3D img;
  img.source = name;
  const Field& sizesf = h.need("sizes", "sizes");
  std::uint64_t count = 0;
  {
    const auto toks = split_ws(sizesf.value);
    if (toks.size() != 3) h.fail(sizesf, "sizes has " + std::to_string(toks.size()) + " values, dimension is 3");
    std::array<long long, 3> s{};
    for (int a = 0; a < 3; ++a)
      if (!parse_int(toks[a], &s[a])) h.fail(sizesf, "sizes: '" + quote(toks[a]) + "' is not an integer");
    count = check_dims(s, name, sizesf.line, "sizes", &img.dims);
  }

  const Field& encf = h.need("encoding", "encoding");
  Encoding enc{};
  {
    const std::string e = lower(trim(encf.value));
    if (e == "raw") {
      enc = Encoding::kRaw;
    } else if (e == "gzip" || e == "gz") {
      enc = Encoding::kGzip;
    } else if (e == "ascii" || e == "txt" || e == "text") {
      enc = Encoding::kAscii;
    } else if (e == "hex") {
      enc = Encoding::kHex;
    } else if (e == "bzip2" || e == "bz2") {
      h.fail(encf, "encoding bzip2 is not supported (use raw or gzip)");
    } else {
      h.fail(encf, "unknown encoding '" + quote(encf.value) + "' (expected raw, gzip, ascii or hex)");
    }
  }

  bool big_endian = false;
  if (const Field* f = h.get("endian")) {
    const std::string e = lower(trim(f->value));
    if (e != "little" && e != "big") h.fail(*f, "endian must be 'little' or 'big', got '" + quote(f->value) + "'");
    big_endian = e == "big";
  } else if (scalar_size(*type) > 1 && enc != Encoding::kAscii) {
    throw InputError(
        where(name, 0,
              std::string("missing field 'endian' (required for ") + scalar_name(*type) + " data that is not ascii)"));
  }

  // Anatomical spaces (RAS, LPS...) are accepted but not converted: coordinates are used exactly as written, so
  // the mesh must be given in the same space as the image.
  if (const Field* f = h.get("space")) {
    const int sd = space_dimension(f->value);
    if (sd == 0)
      h.fail(*f, "unknown space '" + quote(f->value) +
                     "' (expected e.g. RAS, LPS, LAS, scanner-xyz, 3D-right-handed, 3D-left-handed)");
    if (sd != 3) h.fail(*f, "space '" + quote(f->value) + "' has " + std::to_string(sd) + " dimensions; 3 are needed");
  }
  if (const Field* f = h.get("spacedimension")) {
    if (const long long sd = h.integer(*f, "space dimension"); sd != 3)
      h.fail(*f, "space dimension " + std::to_string(sd) + " is not supported (3 is needed)");
  }
  if (const Field* f = h.get("kinds")) {
    const auto toks = split_ws(f->value);
    if (toks.size() != 3) h.fail(*f, "kinds has " + std::to_string(toks.size()) + " values, dimension is 3");
    for (std::size_t a = 0; a < 3; ++a) {
      const std::string k = lower(toks[a]);
      if (k != "domain" && k != "space" && k != "none" && k != "???")
        h.fail(*f, "kinds: axis " + std::to_string(a) + " is '" + quote(toks[a]) +
                       "'; tensorhap reads scalar images, every axis must be 'domain' or 'space'");
    }
  }

  const Field* dirf = h.get("spacedirections");
  const Field* spf = h.get("spacings");
  if (dirf && spf) h.fail(*spf, "'space directions' and 'spacings' are both given; NRRD allows only one");
  if (dirf) {
    const auto v = h.vectors(*dirf, "space directions");
    if (v.size() != 3) h.fail(*dirf, "space directions has " + std::to_string(v.size()) + " vectors, dimension is 3");
    for (int a = 0; a < 3; ++a) {
      if (!v[a])
        h.fail(*dirf, "space directions: axis " + std::to_string(a) + " is 'none'; all 3 axes must be spatial");
      if (v[a]->size() != 3)
        h.fail(*dirf, "space directions: axis " + std::to_string(a) + " has " + std::to_string(v[a]->size()) +
                          " components, the space has 3");
      img.directions.col(a) = Eigen::Vector3d((*v[a])[0], (*v[a])[1], (*v[a])[2]);
    }
  } else if (spf) {
    const auto s = h.numbers3(*spf, "spacings");
    img.directions = Eigen::Vector3d(s[0], s[1], s[2]).asDiagonal();
  }
  if (const Field* f = h.get("spaceorigin")) {
    const auto v = h.vectors(*f, "space origin");
    if (v.size() != 1 || !v[0] || v[0]->size() != 3) h.fail(*f, "space origin must be one vector '(x,y,z)'");
    img.origin = Eigen::Vector3d((*v[0])[0], (*v[0])[1], (*v[0])[2]);
  }
  check_geometry(img, name, dirf ? dirf->line : spf ? spf->line : 0);

  long long line_skip = 0, byte_skip = 0;
  if (const Field* f = h.get("lineskip")) {
    line_skip = h.integer(*f, "line skip");
    if (line_skip < 0) h.fail(*f, "line skip must be >= 0");
  }
  if (const Field* f = h.get("byteskip")) {
    byte_skip = h.integer(*f, "byte skip");
    if (byte_skip < -1) h.fail(*f, "byte skip must be >= -1");
    if (byte_skip == -1 && enc != Encoding::kRaw)
      h.fail(*f, "byte skip -1 (data at the end of the file) needs raw encoding");
  }

  // The data: a detached file (relative to the header's directory) or what follows the blank line.
  std::string owned;
  std::string_view data;
  std::string data_name = name;
  if (const Field* f = h.get("datafile")) {
    const std::string_view v = trim(f->value);
    if (v.empty()) h.fail(*f, "data file is empty");
    if (v.substr(0, 4) == "LIST" && (v.size() == 4 || v[4] == ' '))
      h.fail(*f, "data file LIST (one file per slice) is not supported; use a single data file");
    if (v.find('%') != std::string_view::npos && split_ws(v).size() >= 4)
      h.fail(*f, "data file formats with a slice pattern are not supported; use a single data file");
    std::filesystem::path p(v);
    if (p.is_relative()) p = base_dir / p;
    data_name = p.string();
    owned = read_file(p);
    data = owned;
  } else {
    if (data_at == std::string_view::npos)
      throw InputError(where(name, 0,
                             "no data: the header has neither a blank line before attached data nor a "
                             "'data file' field"));
    data = bytes.substr(data_at);
  }
  for (long long i = 0; i < line_skip; ++i) {
    const std::size_t nl = data.find('\n');
    if (nl == std::string_view::npos)
      throw InputError(where(data_name, 0, "line skip " + std::to_string(line_skip) + " passes the end of the data"));
    data.remove_prefix(nl + 1);
  }

  const std::uint64_t need = count * scalar_size(*type);
  const std::uint64_t skip = byte_skip > 0 ? static_cast<std::uint64_t>(byte_skip) : 0;
  switch (enc) {
    case Encoding::kRaw: {
      const std::uint64_t have = data.size() > skip ? data.size() - skip : 0;
      if (have < need) throw_short(data_name, "data holds", have, img.dims, *type, need, byte_skip);
      data = byte_skip == -1 ? data.substr(data.size() - need) : data.substr(skip);
      img.data = decode_binary(data, *type, big_endian, img.dims, data_name);
      break;
    }
    case Encoding::kGzip: {
      // Byte skip counts decompressed bytes (as teem does), so the cap includes it.
      const std::string raw = inflate_capped(data, skip + need, data_name, "gzip");
      if (raw.size() < skip + need)
        throw_short(data_name, "gzip data inflates to", raw.size() > skip ? raw.size() - skip : 0, img.dims, *type,
                    need, byte_skip);
      img.data = decode_binary(std::string_view(raw).substr(skip), *type, big_endian, img.dims, data_name);
      break;
    }
    case Encoding::kAscii:
    case Encoding::kHex: {
      if (skip > data.size())
        throw InputError(where(data_name, 0,
                               "byte skip " + std::to_string(byte_skip) + " passes the end of the data (" +
                                   std::to_string(data.size()) + " bytes)"));
      data.remove_prefix(skip);
      if (enc == Encoding::kAscii) {
        img.data = decode_ascii(data, img.dims, data_name);
      } else {
        const std::string raw = decode_hex(data, data_name);
        if (raw.size() < need) throw_short(data_name, "hex data holds", raw.size(), img.dims, *type, need, 0);
        img.data = decode_binary(raw, *type, big_endian, img.dims, data_name);
      }
      break;
    }
  }
  return img;
}

}  // namespace tensorhap::fem
