// VTK XML UnstructuredGrid (.vtu) reader. DataArrays may be ascii, inline binary (base64) or appended (raw or
// base64), each optionally zlib-compressed (vtkZLibDataCompressor), with UInt32 or UInt64 size headers and either
// byte order. Several Pieces are merged. The XML scanner is a small tolerant one written for this: it knows
// elements, attributes, comments, processing instructions and CDATA, and treats <AppendedData> as opaque bytes.
#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include "tensorhap/mesh/io.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace {

using detail::quote;

constexpr std::size_t kNone = static_cast<std::size_t>(-1);

struct XmlNode {
  std::string_view name;
  std::vector<std::pair<std::string_view, std::string_view>> attrs;
  std::size_t offset = 0;  // of its '<' in the file, for line numbers
  std::size_t content_begin = 0;
  std::string_view content;  // between the start and the end tag
  std::size_t parent = kNone;
  std::vector<std::size_t> children;

  std::string_view attr(std::string_view key) const {
    for (const auto& [k, v] : attrs)
      if (k == key) return v;
    return {};
  }
};

class Xml {
 public:
  Xml(std::string_view text, const std::string& name) : s_(text), name_(name) {}

  std::size_t line_of(std::size_t offset) const {
    std::size_t line = 1;
    for (std::size_t i = 0; i < offset && i < s_.size(); ++i) line += s_[i] == '\n';
    return line;
  }
  [[noreturn]] void fail_at(std::size_t offset, const std::string& what) const {
    detail::fail(name_, line_of(offset), what);
  }
  std::size_t offset_of(std::string_view part) const { return static_cast<std::size_t>(part.data() - s_.data()); }

  void parse() {
    std::size_t pos = 0;
    std::vector<std::size_t> open;
    for (;;) {
      const std::size_t lt = s_.find('<', pos);
      if (lt == std::string_view::npos) break;
      if (starts(lt, "<!--")) {
        pos = skip_to(lt, "-->", "comment");
      } else if (starts(lt, "<![CDATA[")) {
        pos = skip_to(lt, "]]>", "CDATA section");
      } else if (starts(lt, "<?")) {
        pos = skip_to(lt, "?>", "processing instruction");
      } else if (starts(lt, "<!")) {
        pos = skip_to(lt, ">", "declaration");
      } else if (starts(lt, "</")) {
        std::size_t p = lt + 2;
        const std::string_view name = read_name(p);
        skip_blanks(p);
        if (p >= s_.size() || s_[p] != '>') fail_at(lt, "malformed end tag </" + std::string(name));
        if (open.empty() || nodes[open.back()].name != name)
          fail_at(lt, "end tag </" + std::string(name) + "> does not match " +
                          (open.empty() ? std::string("any open element")
                                        : "<" + std::string(nodes[open.back()].name) + ">"));
        XmlNode& n = nodes[open.back()];
        n.content = s_.substr(n.content_begin, lt - n.content_begin);
        open.pop_back();
        pos = p + 1;
      } else {
        pos = start_tag(lt, open);
      }
    }
    if (!open.empty())
      fail_at(s_.size(), "file ended inside <" + std::string(nodes[open.back()].name) + "> (line " +
                             std::to_string(line_of(nodes[open.back()].offset)) + "): truncated?");
  }

  const XmlNode* child(const XmlNode& n, std::string_view name) const {
    for (std::size_t c : n.children)
      if (nodes[c].name == name) return &nodes[c];
    return nullptr;
  }

  std::vector<XmlNode> nodes;

 private:
  bool starts(std::size_t at, std::string_view what) const { return s_.substr(at, what.size()) == what; }

  std::size_t skip_to(std::size_t at, std::string_view end, const char* what) const {
    const std::size_t e = s_.find(end, at);
    if (e == std::string_view::npos) fail_at(at, std::string("unterminated ") + what);
    return e + end.size();
  }

  void skip_blanks(std::size_t& p) const {
    while (p < s_.size() && detail::is_space(s_[p])) ++p;
  }

  std::string_view read_name(std::size_t& p) const {
    const std::size_t b = p;
    while (p < s_.size() && !detail::is_space(s_[p]) && s_[p] != '>' && s_[p] != '/' && s_[p] != '=' && s_[p] != '<')
      ++p;
    return s_.substr(b, p - b);
  }

  std::size_t start_tag(std::size_t lt, std::vector<std::size_t>& open) {
    std::size_t p = lt + 1;
    XmlNode n;
    n.name = read_name(p);
    n.offset = lt;
    if (n.name.empty()) fail_at(lt, "malformed tag");
    bool closed = false;
    for (;;) {
      skip_blanks(p);
      if (p >= s_.size()) fail_at(lt, "file ended inside the tag <" + std::string(n.name) + ">");
      if (s_[p] == '>') {
        ++p;
        break;
      }
      if (s_[p] == '/') {
        if (p + 1 >= s_.size() || s_[p + 1] != '>') fail_at(lt, "malformed tag <" + std::string(n.name) + ">");
        p += 2;
        closed = true;
        break;
      }
      const std::string_view key = read_name(p);
      if (key.empty()) fail_at(lt, "malformed attribute in <" + std::string(n.name) + ">");
      skip_blanks(p);
      if (p >= s_.size() || s_[p] != '=')
        fail_at(lt, "attribute " + std::string(key) + " of <" + std::string(n.name) + "> has no value");
      ++p;
      skip_blanks(p);
      if (p >= s_.size() || (s_[p] != '"' && s_[p] != '\''))
        fail_at(lt, "attribute " + std::string(key) + " of <" + std::string(n.name) + "> is not quoted");
      const std::size_t e = s_.find(s_[p], p + 1);
      if (e == std::string_view::npos) fail_at(lt, "unterminated value of attribute " + std::string(key));
      n.attrs.emplace_back(key, s_.substr(p + 1, e - p - 1));
      p = e + 1;
    }
    n.parent = open.empty() ? kNone : open.back();
    n.content_begin = p;
    const std::size_t idx = nodes.size();
    const bool appended = n.name == "AppendedData";
    nodes.push_back(std::move(n));
    if (nodes[idx].parent != kNone) nodes[nodes[idx].parent].children.push_back(idx);
    if (closed) return p;
    if (appended) {
      // Raw appended bytes may hold any byte, '<' included: the data runs to the last </AppendedData>.
      const std::size_t e = s_.rfind("</AppendedData>");
      if (e == std::string_view::npos || e < p) fail_at(lt, "<AppendedData> has no </AppendedData>: truncated?");
      nodes[idx].content = s_.substr(p, e - p);
      return e + std::string_view("</AppendedData>").size();
    }
    open.push_back(idx);
    return p;
  }

  std::string_view s_;
  const std::string& name_;
};

// Sources of the bytes of a binary DataArray.
class ByteReader {
 public:
  virtual ~ByteReader() = default;
  /// Appends n bytes to out; false when the input ends first (or is not valid base64).
  virtual bool read(std::size_t n, std::string& out) = 0;
  /// At most this many bytes remain.
  virtual std::uint64_t bound() const = 0;
  virtual bool bad() const { return false; }
};

class RawBytes : public ByteReader {
 public:
  explicit RawBytes(std::string_view s) : s_(s) {}
  bool read(std::size_t n, std::string& out) override {
    if (n > s_.size() - pos_) return false;
    out.append(s_.substr(pos_, n));
    pos_ += n;
    return true;
  }
  std::uint64_t bound() const override { return s_.size() - pos_; }

 private:
  std::string_view s_;
  std::size_t pos_ = 0;
};

// Decodes base64 on demand. Padding in the middle is accepted: VTK encodes the compression header and the data
// as separate base64 runs, each padded, written one after the other.
class Base64Bytes : public ByteReader {
 public:
  explicit Base64Bytes(std::string_view s) : s_(s) {}
  bool read(std::size_t n, std::string& out) override {
    while (n > 0) {
      if (next_ < have_) {
        const std::size_t k = std::min<std::size_t>(n, have_ - next_);
        out.append(reinterpret_cast<const char*>(buf_ + next_), k);
        next_ += static_cast<int>(k);
        n -= k;
      } else if (!quad()) {
        return false;
      }
    }
    return true;
  }
  std::uint64_t bound() const override {
    return (s_.size() - pos_) / 4 * 3 + 3 + static_cast<std::size_t>(have_ - next_);
  }
  bool bad() const override { return bad_; }

 private:
  static int value(char c) {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  }
  bool quad() {
    std::uint32_t w = 0;
    int k = 0, pad = 0;
    while (k < 4 && pos_ < s_.size()) {
      const char c = s_[pos_++];
      if (detail::is_space(c)) continue;
      int v = 0;
      if (c == '=') {
        ++pad;
      } else if ((v = value(c)) < 0 || pad > 0) {
        bad_ = true;
        return false;
      }
      w = (w << 6) | static_cast<std::uint32_t>(v);
      ++k;
    }
    const int data = k - pad;
    if (k == 0) return false;
    if (data < 2) {  // one character cannot encode a byte
      bad_ = true;
      return false;
    }
    w <<= 6 * (4 - k);
    buf_[0] = static_cast<unsigned char>(w >> 16);
    buf_[1] = static_cast<unsigned char>(w >> 8);
    buf_[2] = static_cast<unsigned char>(w);
    have_ = data - 1;
    next_ = 0;
    return true;
  }

  std::string_view s_;
  std::size_t pos_ = 0;
  unsigned char buf_[3] = {0, 0, 0};
  int have_ = 0, next_ = 0;
  bool bad_ = false;
};

enum class Type { kI8, kU8, kI16, kU16, kI32, kU32, kI64, kU64, kF32, kF64 };

bool parse_type(std::string_view t, Type& type, std::size_t& size) {
  static constexpr std::pair<const char*, Type> kTypes[] = {
      {"Int8", Type::kI8},     {"UInt8", Type::kU8},    {"Int16", Type::kI16}, {"UInt16", Type::kU16},
      {"Int32", Type::kI32},   {"UInt32", Type::kU32},  {"Int64", Type::kI64}, {"UInt64", Type::kU64},
      {"Float32", Type::kF32}, {"Float64", Type::kF64}, {"Char", Type::kI8},   {"UChar", Type::kU8}};
  static constexpr std::size_t kSizes[] = {1, 1, 2, 2, 4, 4, 8, 8, 4, 8};
  for (const auto& [n, ty] : kTypes)
    if (t == n) {
      type = ty;
      size = kSizes[static_cast<int>(ty)];
      return true;
    }
  return false;
}

template <class U>
U load(const char* p, bool big_endian) {
  unsigned char b[sizeof(U)];
  std::memcpy(b, p, sizeof(U));
  if (big_endian != (std::endian::native == std::endian::big))
    for (std::size_t i = 0; i < sizeof(U) / 2; ++i) std::swap(b[i], b[sizeof(U) - 1 - i]);
  U u;
  std::memcpy(&u, b, sizeof(U));
  return u;
}

class VtuReader {
 public:
  VtuReader(std::string_view text, const std::string& name) : name_(name), xml_(text, name_) {}

  Mesh run() {
    xml_.parse();
    const XmlNode* root = nullptr;
    for (const XmlNode& n : xml_.nodes)
      if (n.parent == kNone && n.name == "VTKFile") {
        root = &n;
        break;
      }
    if (!root) detail::fail(name_, 0, "not a VTK XML file: no <VTKFile> element");
    const std::string_view type = root->attr("type");
    if (type != "UnstructuredGrid")
      fail(*root, "VTKFile type " + quote(type) + " is not supported: only UnstructuredGrid holds a tet mesh");
    const std::string_view order = root->attr("byte_order");
    if (order == "BigEndian") {
      big_ = true;
    } else if (!order.empty() && order != "LittleEndian") {
      fail(*root, "unknown byte_order " + quote(order));
    }
    const std::string_view header = root->attr("header_type");
    if (header == "UInt64") {
      header_size_ = 8;
    } else if (!header.empty() && header != "UInt32") {
      fail(*root, "header_type " + quote(header) + " is not supported (UInt32 or UInt64)");
    }
    const std::string_view comp = root->attr("compressor");
    if (comp == "vtkZLibDataCompressor") {
      zlib_ = true;
    } else if (!comp.empty()) {
      fail(*root, "compressor " + quote(comp) + " is not supported: only vtkZLibDataCompressor (zlib)");
    }
    if (const XmlNode* app = xml_.child(*root, "AppendedData")) {
      appended_node_ = app;
      const std::string_view enc = app->attr("encoding");
      if (enc == "raw") {
        appended_raw_ = true;
      } else if (!enc.empty() && enc != "base64") {
        fail(*app, "unknown AppendedData encoding " + quote(enc) + " (raw or base64)");
      }
      const std::size_t us = app->content.find('_');
      if (us == std::string_view::npos || !detail::trim(app->content.substr(0, us)).empty())
        fail(*app, "<AppendedData> must start with '_'");
      appended_ = app->content.substr(us + 1);
    }
    const XmlNode* grid = xml_.child(*root, "UnstructuredGrid");
    if (!grid) fail(*root, "no <UnstructuredGrid> in <VTKFile>");
    std::size_t pieces = 0;
    for (std::size_t c : grid->children)
      if (xml_.nodes[c].name == "Piece") piece(xml_.nodes[c], pieces++);
    if (pieces == 0) fail(*grid, "no <Piece> in <UnstructuredGrid>");
    if (m_.tets.empty())
      fail(*grid, "no tetrahedra (cell type 10) among the " + std::to_string(cells_before_) + " cells");
    m_.format = "vtu";
    m_.source = name_;
    return std::move(m_);
  }

 private:
  [[noreturn]] void fail(const XmlNode& n, const std::string& what) const { xml_.fail_at(n.offset, what); }

  std::int64_t count_attr(const XmlNode& n, const char* key) const {
    std::int64_t v = 0;
    const std::string_view t = n.attr(key);
    if (t.empty()) fail(n, "<" + std::string(n.name) + "> has no " + key);
    if (!detail::parse_int(t, v) || v < 0 || v > detail::kMaxCount) fail(n, std::string("bad ") + key + " " + quote(t));
    return v;
  }

  const XmlNode* array(const XmlNode& parent, std::string_view name) const {
    for (std::size_t c : parent.children) {
      const XmlNode& n = xml_.nodes[c];
      if (n.name == "DataArray" && (name.empty() || n.attr("Name") == name)) return &n;
    }
    return nullptr;
  }

  static std::int64_t components(const XmlNode& a) {
    const std::string_view t = a.attr("NumberOfComponents");
    std::int64_t v = 1;
    if (!t.empty() && !detail::parse_int(t, v)) return -1;
    return v;
  }

  // The bytes of a binary array: a size header and the data, or zlib blocks behind a block table.
  std::string block(ByteReader& r, const XmlNode& a, const std::string& what) const {
    auto word = [&](const char* which) -> std::uint64_t {
      std::string b;
      if (!r.read(header_size_, b))
        fail(a, what + (r.bad() ? ": invalid base64 data" : std::string(": data ended inside ") + which));
      return header_size_ == 8 ? load<std::uint64_t>(b.data(), big_) : load<std::uint32_t>(b.data(), big_);
    };
    auto take = [&](std::uint64_t n, std::string& out) {
      if (n > r.bound() || !r.read(static_cast<std::size_t>(n), out))
        fail(a, what + (r.bad() ? ": invalid base64 data"
                                : ": the header announces " + std::to_string(n) + " bytes but fewer follow (at most " +
                                      std::to_string(r.bound()) + ")"));
    };
    std::string out;
    if (!zlib_) {
      const std::uint64_t n = word("the size header");
      take(n, out);
      return out;
    }
    const std::uint64_t blocks = word("the zlib header"), size = word("the zlib header"),
                        last = word("the zlib header");
    if (blocks > r.bound() / header_size_)
      fail(a, what + ": the zlib header announces " + std::to_string(blocks) + " blocks, more than the data holds");
    if (last > size)
      fail(a, what + ": the last zlib block (" + std::to_string(last) + " bytes) is larger than a block");
    std::vector<std::uint64_t> csize(static_cast<std::size_t>(blocks));
    std::uint64_t total = 0;
    for (std::size_t b = 0; b < csize.size(); ++b) {
      csize[b] = word("the zlib block sizes");
      const std::uint64_t usize = (b + 1 == csize.size() && last != 0) ? last : size;
      // zlib cannot expand a stream more than ~1032:1: a bigger claim is corruption, not a reason to allocate.
      if (csize[b] > r.bound() || usize > csize[b] * 1032 + 1024)
        fail(a, what + ": zlib block " + std::to_string(b) + " claims " + std::to_string(usize) + " bytes from " +
                    std::to_string(csize[b]) + " compressed bytes");
      total += usize;
    }
    out.resize(static_cast<std::size_t>(total));
    std::size_t at = 0;
    std::string cbuf;
    for (std::size_t b = 0; b < csize.size(); ++b) {
      cbuf.clear();
      take(csize[b], cbuf);
      const std::uint64_t usize = (b + 1 == csize.size() && last != 0) ? last : size;
      uLongf got = static_cast<uLongf>(usize);
      const int rc = uncompress(reinterpret_cast<Bytef*>(out.data() + at), &got,
                                reinterpret_cast<const Bytef*>(cbuf.data()), static_cast<uLong>(cbuf.size()));
      if (rc != Z_OK || got != usize)
        fail(a, what + ": zlib block " + std::to_string(b) + " of " + std::to_string(blocks) + " is corrupt");
      at += static_cast<std::size_t>(usize);
    }
    return out;
  }

  // Values of a DataArray as T (double or std::int64_t); integers must be whole numbers.
  template <class T>
  std::vector<T> values(const XmlNode& a, const std::string& what) const {
    constexpr bool kInt = std::is_same_v<T, std::int64_t>;
    Type type{};
    std::size_t size = 0;
    const std::string_view tname = a.attr("type");
    if (!parse_type(tname, type, size)) fail(a, what + ": unknown DataArray type " + quote(tname));
    const bool is_float = type == Type::kF32 || type == Type::kF64;
    std::vector<T> out;
    auto put_real = [&](double v, const auto& where_fail) {
      if constexpr (kInt) {
        if (!(v == std::floor(v) && v >= -9.2e18 && v <= 9.2e18)) where_fail();
        out.push_back(static_cast<std::int64_t>(v));
      } else {
        out.push_back(v);
      }
    };
    const std::string_view format = a.attr("format");
    // VTK puts <InformationKey> elements after the values; the data is the text before the first child.
    const std::string_view text = a.content.substr(0, std::min(a.content.find('<'), a.content.size()));
    if (format.empty() || format == "ascii") {
      detail::Cursor cur(text, name_);
      out.reserve(text.size() / 2 + 1);
      for (std::string_view t = cur.next(); !t.empty(); t = cur.next()) {
        auto bad = [&] {
          detail::fail(name_, xml_.line_of(a.content_begin) + cur.line() - 1,
                       what + ": value " + std::to_string(out.size()) + " is " + quote(t) + ", not " +
                           (kInt ? "an integer" : "a number"));
        };
        if (kInt && !is_float) {
          std::int64_t v = 0;
          if (!detail::parse_int(t, v)) bad();
          out.push_back(static_cast<T>(v));
        } else {
          double v = 0;
          if (!detail::parse_real(t, v)) bad();
          put_real(v, bad);
        }
      }
      return out;
    }
    std::string bytes;
    if (format == "binary") {
      Base64Bytes r(text);
      bytes = block(r, a, what);
    } else if (format == "appended") {
      if (!appended_node_) fail(a, what + ": format=\"appended\" but the file has no <AppendedData>");
      std::int64_t off = 0;
      const std::string_view t = a.attr("offset");
      if (!detail::parse_int(t, off) || off < 0 || static_cast<std::uint64_t>(off) > appended_.size())
        fail(a, what + ": bad appended offset " + quote(t));
      const std::string_view data = appended_.substr(static_cast<std::size_t>(off));
      if (appended_raw_) {
        RawBytes r(data);
        bytes = block(r, a, what);
      } else {
        Base64Bytes r(data);
        bytes = block(r, a, what);
      }
    } else {
      fail(a, what + ": unknown DataArray format " + quote(format) + " (ascii, binary or appended)");
    }
    if (bytes.size() % size != 0)
      fail(a, what + ": " + std::to_string(bytes.size()) + " bytes is not a whole number of " + std::string(tname) +
                  " values");
    const std::size_t n = bytes.size() / size;
    out.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      const char* p = bytes.data() + i * size;
      auto bad = [&] { fail(a, what + ": value " + std::to_string(i) + " is not an integer that fits 64 bits"); };
      switch (type) {
        case Type::kI8:
          out.push_back(static_cast<T>(load<std::int8_t>(p, big_)));
          break;
        case Type::kU8:
          out.push_back(static_cast<T>(load<std::uint8_t>(p, big_)));
          break;
        case Type::kI16:
          out.push_back(static_cast<T>(load<std::int16_t>(p, big_)));
          break;
        case Type::kU16:
          out.push_back(static_cast<T>(load<std::uint16_t>(p, big_)));
          break;
        case Type::kI32:
          out.push_back(static_cast<T>(load<std::int32_t>(p, big_)));
          break;
        case Type::kU32:
          out.push_back(static_cast<T>(load<std::uint32_t>(p, big_)));
          break;
        case Type::kI64:
          out.push_back(static_cast<T>(load<std::int64_t>(p, big_)));
          break;
        case Type::kU64: {
          const std::uint64_t u = load<std::uint64_t>(p, big_);
          if (kInt && u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) bad();
          out.push_back(static_cast<T>(u));
          break;
        }
        case Type::kF32:
          put_real(static_cast<double>(load<float>(p, big_)), bad);
          break;
        case Type::kF64:
          put_real(load<double>(p, big_), bad);
          break;
      }
    }
    return out;
  }

  void piece(const XmlNode& pc, std::size_t index) {
    const std::string pn = "Piece " + std::to_string(index);
    const std::int64_t np = count_attr(pc, "NumberOfPoints"), nc = count_attr(pc, "NumberOfCells");
    const std::size_t base = m_.nodes.size();
    if (base + static_cast<std::uint64_t>(np) > static_cast<std::uint64_t>(detail::kMaxCount))
      fail(pc, "too many points");
    if (np > 0) {
      const XmlNode* pts = xml_.child(pc, "Points");
      if (!pts) fail(pc, pn + " has no <Points>");
      const XmlNode* a = array(*pts, "");
      if (!a) fail(*pts, pn + ": <Points> has no <DataArray>");
      if (components(*a) != 3) fail(*a, pn + ": the points DataArray must have NumberOfComponents=\"3\"");
      const std::vector<double> x = values<double>(*a, pn + " points");
      if (x.size() != 3 * static_cast<std::uint64_t>(np))
        fail(*a, pn + ": " + std::to_string(x.size()) + " point coordinates for NumberOfPoints=" + std::to_string(np) +
                     " (expected " + std::to_string(3 * np) + ")");
      for (std::size_t i = 0; i < static_cast<std::size_t>(np); ++i) {
        const Eigen::Vector3d p(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
        if (!p.allFinite()) fail(*a, pn + ": point " + std::to_string(i) + " has a non-finite coordinate");
        m_.nodes.push_back(p);
        m_.node_ids.push_back(static_cast<std::int64_t>(base + i));
      }
    }
    if (nc == 0) return;
    const XmlNode* cells = xml_.child(pc, "Cells");
    if (!cells) fail(pc, pn + " has no <Cells>");
    const XmlNode* ca = array(*cells, "connectivity");
    const XmlNode* oa = array(*cells, "offsets");
    const XmlNode* ta = array(*cells, "types");
    if (!ca || !oa || !ta) fail(*cells, pn + ": <Cells> needs the DataArrays connectivity, offsets and types");
    const std::vector<std::int64_t> off = values<std::int64_t>(*oa, pn + " offsets");
    const std::vector<std::int64_t> types = values<std::int64_t>(*ta, pn + " types");
    const std::vector<std::int64_t> conn = values<std::int64_t>(*ca, pn + " connectivity");
    const std::size_t n = static_cast<std::size_t>(nc);
    if (off.size() != n)
      fail(*oa, pn + ": " + std::to_string(off.size()) + " offsets for NumberOfCells=" + std::to_string(nc));
    if (types.size() != n)
      fail(*ta, pn + ": " + std::to_string(types.size()) + " types for NumberOfCells=" + std::to_string(nc));
    std::vector<std::int64_t> tags;
    if (const XmlNode* cd = xml_.child(pc, "CellData")) {
      for (std::size_t c : cd->children) {
        const XmlNode& a = xml_.nodes[c];
        if (a.name != "DataArray" || !detail::is_tag_name(a.attr("Name")) || components(a) != 1) continue;
        tags = values<std::int64_t>(a, pn + " cell data " + quote(a.attr("Name")));
        if (tags.size() != n)
          fail(a, pn + ": " + std::to_string(tags.size()) + " tags for NumberOfCells=" + std::to_string(nc));
        for (std::size_t i = 0; i < n; ++i)
          if (!detail::fits_i32(tags[i])) fail(a, pn + ": cell " + std::to_string(i) + " has a tag beyond 32 bits");
        break;
      }
    }
    std::int64_t prev = 0;
    for (std::size_t c = 0; c < n; ++c) {
      auto cell = [&] { return std::string(pn + ": cell " + std::to_string(c)); };
      if (off[c] < prev || static_cast<std::uint64_t>(off[c]) > conn.size())
        fail(*oa, cell() + " has offset " + std::to_string(off[c]) + " (previous " + std::to_string(prev) +
                      ", connectivity has " + std::to_string(conn.size()) + " values)");
      const std::size_t b = static_cast<std::size_t>(prev), e = static_cast<std::size_t>(off[c]);
      prev = off[c];
      const std::int64_t type = types[c];
      if (type == 24 || type == 71 || type == 78)
        fail(*ta, cell() + ": second-order (and higher) tets are not supported (VTK cell type " + std::to_string(type) +
                      ")");
      if (type < 0 || type > 81) fail(*ta, cell() + ": unknown VTK cell type " + std::to_string(type));
      if (type != 10 && type != 5) continue;
      const std::size_t want = type == 10 ? 4 : 3;
      const char* kind = type == 10 ? "tetra" : "triangle";
      if (e - b != want)
        fail(*ca,
             cell() + " has type " + std::to_string(type) + " (" + kind + ") but " + std::to_string(e - b) + " points");
      std::uint32_t v[4] = {0, 0, 0, 0};
      for (std::size_t k = 0; k < want; ++k) {
        const std::int64_t p = conn[b + k];
        if (p < 0 || p >= np)
          fail(*ca, cell() + " (" + kind + ") references point " + std::to_string(p) + ", but the piece has " +
                        std::to_string(np) + " points");
        v[k] = static_cast<std::uint32_t>(base + static_cast<std::size_t>(p));
      }
      const std::int32_t tag = tags.empty() ? 0 : static_cast<std::int32_t>(tags[c]);
      if (type == 10) {
        m_.tets.push_back({v[0], v[1], v[2], v[3]});
        m_.tet_ids.push_back(cells_before_ + static_cast<std::int64_t>(c));
        m_.tet_tags.push_back(tag);
      } else {
        m_.triangles.push_back({{v[0], v[1], v[2]}, tag});
      }
    }
    if (static_cast<std::uint64_t>(prev) != conn.size())
      fail(*ca, pn + ": the offsets end at " + std::to_string(prev) + " but connectivity has " +
                    std::to_string(conn.size()) + " values");
    cells_before_ += nc;
  }

  std::string name_;
  Xml xml_;
  Mesh m_;
  bool big_ = false, zlib_ = false, appended_raw_ = false;
  std::size_t header_size_ = 4;
  const XmlNode* appended_node_ = nullptr;
  std::string_view appended_;
  std::int64_t cells_before_ = 0;
};

}  // namespace

Mesh read_vtu(std::string_view text, const std::string& name) { return VtuReader(text, name).run(); }

}  // namespace tensorhap::mesh
