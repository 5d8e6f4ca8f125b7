// MetaImage reader (ITK MetaIO .mhd / .mha: "Key = Value" lines, ElementDataFile last, then the data).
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
  std::string key;  // as written, for messages
  std::string value;
  std::size_t line;
};

std::optional<Scalar> met_type(std::string_view v) {
  const std::string s = image_detail::lower(image_detail::trim(v));
  // MetaIO's sizes: MET_LONG and MET_ULONG are 4 bytes whatever the platform's long.
  static const std::pair<const char*, Scalar> kTypes[] = {
      {"met_char", Scalar::kInt8},         {"met_uchar", Scalar::kUInt8},  {"met_short", Scalar::kInt16},
      {"met_ushort", Scalar::kUInt16},     {"met_int", Scalar::kInt32},    {"met_uint", Scalar::kUInt32},
      {"met_long", Scalar::kInt32},        {"met_ulong", Scalar::kUInt32}, {"met_long_long", Scalar::kInt64},
      {"met_ulong_long", Scalar::kUInt64}, {"met_float", Scalar::kFloat},  {"met_double", Scalar::kDouble},
  };
  for (const auto& [n, t] : kTypes)
    if (s == n) return t;
  return std::nullopt;
}

// Keys that are spellings of one field in MetaIO.
std::string canonical_key(const std::string& k) {
  if (k == "origin" || k == "position") return "offset";
  if (k == "rotation" || k == "orientation") return "transformmatrix";
  return k;
}

class MetaHeader {
 public:
  MetaHeader(std::string name, std::map<std::string, Field> fields) : name_(std::move(name)), f_(std::move(fields)) {}

  const Field* get(const std::string& key) const {
    auto it = f_.find(key);
    return it == f_.end() ? nullptr : &it->second;
  }
  const Field& need(const std::string& key, const char* label) const {
    if (const Field* f = get(key)) return *f;
    throw InputError(where(name_, 0, std::string("missing ") + label));
  }
  [[noreturn]] void fail(const Field& f, const std::string& what) const {
    throw InputError(where(name_, f.line, f.key + ": " + what));
  }

  long long integer(const Field& f) const {
    long long v = 0;
    if (!image_detail::parse_int(image_detail::trim(f.value), &v))
      fail(f, "'" + image_detail::quote(f.value) + "' is not an integer");
    return v;
  }
  std::vector<double> numbers(const Field& f, std::size_t n) const {
    const auto toks = image_detail::split_ws(f.value);
    if (toks.size() != n) fail(f, std::to_string(toks.size()) + " values, expected " + std::to_string(n));
    std::vector<double> r(n);
    for (std::size_t i = 0; i < n; ++i)
      if (!image_detail::parse_double(toks[i], &r[i]))
        fail(f, "'" + image_detail::quote(toks[i]) + "' is not a number");
    return r;
  }
  std::optional<bool> boolean(const std::string& key) const {
    const Field* f = get(key);
    if (!f) return std::nullopt;
    const std::string v = image_detail::lower(image_detail::trim(f->value));
    if (v == "true" || v == "1") return true;
    if (v == "false" || v == "0") return false;
    fail(*f, "expected True or False, got '" + image_detail::quote(f->value) + "'");
  }

 private:
  std::string name_;
  std::map<std::string, Field> f_;
};

}  // namespace

Image3D read_metaimage(std::string_view bytes, const std::string& name, const std::filesystem::path& base_dir) {
  using namespace image_detail;
  // Header: "Key = Value" lines; ElementDataFile ends it and LOCAL data starts on the next byte.
  std::map<std::string, Field> fields;
  std::size_t pos = 0, number = 0, data_at = std::string_view::npos;
  while (pos < bytes.size()) {
    const Line l = line_at(bytes, pos, ++number);
    pos = l.next;
    const std::string_view t = trim(l.text);
    if (t.empty() || t.front() == '#') continue;
    const std::size_t eq = t.find('=');
    if (eq == std::string_view::npos || trim(t.substr(0, eq)).empty())
      throw InputError(where(name, l.number, "expected 'Key = Value', got '" + quote(t) + "'"));
    const std::string written(trim(t.substr(0, eq)));
    const std::string key = canonical_key(lower(written));
    auto [it, fresh] = fields.emplace(key, Field{written, std::string(trim(t.substr(eq + 1))), l.number});
    if (!fresh)
      throw InputError(
          where(name, l.number,
                quote(written) + " repeats " + it->second.key + " from line " + std::to_string(it->second.line)));
    if (key == "elementdatafile") {
      data_at = pos;
      break;
    }
  }
  if (data_at == std::string_view::npos) {
    if (fields.empty()) throw InputError(where(name, 0, "empty header, not a MetaImage"));
    throw InputError(where(name, 0, "missing ElementDataFile (it must be the last header line)"));
  }
  const MetaHeader h(name, std::move(fields));

  if (const Field* f = h.get("objecttype"); f && lower(f->value) != "image")
    h.fail(*f, "'" + quote(f->value) + "' is not supported (only Image)");
  const Field& nd = h.need("ndims", "NDims");
  if (const long long n = h.integer(nd); n != 3)
    h.fail(nd, std::to_string(n) + " is not supported: tensorhap reads scalar 3D images (NDims = 3)");

  Image3D img;
  img.source = name;
  const Field& ds = h.need("dimsize", "DimSize");
  std::uint64_t count = 0;
  {
    const auto toks = split_ws(ds.value);
    if (toks.size() != 3) h.fail(ds, std::to_string(toks.size()) + " values, NDims is 3");
    std::array<long long, 3> s{};
    for (int a = 0; a < 3; ++a)
      if (!parse_int(toks[a], &s[a])) h.fail(ds, "'" + quote(toks[a]) + "' is not an integer");
    count = check_dims(s, name, ds.line, "DimSize", &img.dims);
  }

  const Field& et = h.need("elementtype", "ElementType");
  const auto type = met_type(et.value);
  if (!type) {
    if (lower(et.value).find("_array") != std::string::npos)
      h.fail(et, "'" + quote(et.value) + "' is multi-channel; tensorhap reads scalar images");
    h.fail(et, "unknown type '" + quote(et.value) +
                   "' (expected MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, MET_INT, MET_FLOAT or "
                   "MET_DOUBLE)");
  }
  if (const Field* f = h.get("elementnumberofchannels"); f && h.integer(*f) != 1)
    h.fail(*f, quote(f->value) + " channels; tensorhap reads scalar images (1 channel)");

  Eigen::Vector3d spacing = Eigen::Vector3d::Ones();
  if (const Field* f = h.get("elementspacing")) {
    const auto v = h.numbers(*f, 3);
    spacing = Eigen::Vector3d(v[0], v[1], v[2]);
  }
  if (const Field* f = h.get("offset")) {
    const auto v = h.numbers(*f, 3);
    img.origin = Eigen::Vector3d(v[0], v[1], v[2]);
  }
  Eigen::Matrix3d rot = Eigen::Matrix3d::Identity();
  const Field* tm = h.get("transformmatrix");
  if (tm) {
    // As ITK reads it: numbers 3a..3a+2 are the direction cosines of axis a, i.e. column a.
    const auto v = h.numbers(*tm, 9);
    for (int a = 0; a < 3; ++a) rot.col(a) = Eigen::Vector3d(v[3 * a], v[3 * a + 1], v[3 * a + 2]);
  }
  // AnatomicalOrientation (RAI, LPS...) is not used: coordinates are taken as written, as for NRRD spaces.
  img.directions = rot * spacing.asDiagonal();
  check_geometry(img, name, tm ? tm->line : 0);

  const std::optional<bool> msb1 = h.boolean("binarydatabyteordermsb"), msb2 = h.boolean("elementbyteordermsb");
  if (msb1 && msb2 && *msb1 != *msb2) h.fail(*h.get("elementbyteordermsb"), "disagrees with BinaryDataByteOrderMSB");
  const bool big_endian = msb1.value_or(msb2.value_or(false));
  const bool binary = h.boolean("binarydata").value_or(true);
  const bool compressed = h.boolean("compresseddata").value_or(false);
  if (compressed && !binary) h.fail(*h.get("compresseddata"), "compressed data must be binary (BinaryData = True)");

  const Field& edf = *h.get("elementdatafile");
  const std::string_view file = trim(edf.value);
  const bool local = lower(file) == "local";
  long long header_size = 0;
  if (const Field* f = h.get("headersize")) {
    header_size = h.integer(*f);
    if (header_size < -1) h.fail(*f, "must be >= -1");
    if (local && header_size != 0) h.fail(*f, "applies only to a detached ElementDataFile");
    if (header_size == -1 && (compressed || !binary))
      h.fail(*f, "-1 (data at the end of the file) needs uncompressed binary data");
  }

  std::string owned;
  std::string_view data;
  std::string data_name = name;
  if (local) {
    data = bytes.substr(data_at);
  } else {
    if (file.empty()) h.fail(edf, "is empty (expected LOCAL or a file name)");
    const std::string lf = lower(file.substr(0, 4));
    if (lf == "list" && (file.size() == 4 || file[4] == ' '))
      h.fail(edf, "LIST (one file per slice) is not supported; use a single data file");
    if (file.find('%') != std::string_view::npos && split_ws(file).size() >= 4)
      h.fail(edf, "file patterns are not supported; use a single data file");
    std::filesystem::path p(file);
    if (p.is_relative()) p = base_dir / p;
    data_name = p.string();
    owned = read_file(p);
    data = owned;
  }

  const std::uint64_t need = count * scalar_size(*type);
  const std::uint64_t skip = header_size > 0 ? static_cast<std::uint64_t>(header_size) : 0;
  if (skip > data.size()) throw_short(data_name, "data holds", 0, img.dims, *type, need, header_size);
  data.remove_prefix(skip);
  if (!binary) {
    img.data = decode_ascii(data, img.dims, data_name);
  } else if (compressed) {
    const std::string raw = inflate_capped(data, need, data_name, "zlib");
    if (raw.size() < need) throw_short(data_name, "zlib data inflates to", raw.size(), img.dims, *type, need, 0);
    img.data = decode_binary(raw, *type, big_endian, img.dims, data_name);
  } else {
    if (data.size() < need) throw_short(data_name, "data holds", data.size(), img.dims, *type, need, header_size);
    if (header_size == -1) data = data.substr(data.size() - need);
    img.data = decode_binary(data, *type, big_endian, img.dims, data_name);
  }
  return img;
}

}  // namespace tensorhap::fem
