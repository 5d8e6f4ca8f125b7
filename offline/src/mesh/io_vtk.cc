// Legacy VTK reader: ASCII DATASET UNSTRUCTURED_GRID, with the classic CELLS layout ("n i0 i1 ...", versions
// up to 4.2) and the 5.1 layout (OFFSETS and CONNECTIVITY arrays). Keeps tets (cell type 10) and triangles
// (type 5, as boundary tags); region tags come from a CELL_DATA array named like "tag"/"region"/"CellEntityIds".
// The format is free-form (values may wrap lines anywhere), so it is read token by token.
#include <cmath>
#include <type_traits>
#include <vector>

#include "tensorhap/mesh/io.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace {

using detail::Cursor;
using detail::iequals;
using detail::quote;

constexpr std::int64_t kVtkTriangle = 5, kVtkTetra = 10;

// Cell types VTK defines (0..81 with gaps); anything else is corruption.
bool known_cell_type(std::int64_t t) {
  return (t >= 0 && t <= 16) || (t >= 21 && t <= 37) || t == 41 || t == 42 || (t >= 51 && t <= 56) ||
         (t >= 60 && t <= 81);
}
bool high_order_tet(std::int64_t t) { return t == 24 || t == 71 || t == 78; }  // quadratic, Lagrange, Bezier

bool known_data_type(std::string_view t) {
  for (const char* k :
       {"bit",          "unsigned_char", "char",         "unsigned_short", "short",       "unsigned_int",
        "int",          "unsigned_long", "long",         "float",          "double",      "vtkIdType",
        "vtktypeint64", "vtktypeuint64", "vtktypeint32", "vtktypeuint32",  "vtktypeint8", "vtktypeuint8",
        "vtktypeint16", "vtktypeuint16", "string",       "utf8_string",    "variant"})
    if (iequals(t, k)) return true;
  return false;
}

class VtkReader {
 public:
  VtkReader(std::string_view text, const std::string& name) : cur_(text, name) {}

  Mesh run() {
    header();
    for (;;) {
      const std::string_view kw = cur_.next();
      if (kw.empty()) break;
      if (iequals(kw, "DATASET")) {
        const std::string_view t = cur_.next();
        if (!iequals(t, "UNSTRUCTURED_GRID"))
          cur_.fail("DATASET " + quote(t) + " is not supported: only UNSTRUCTURED_GRID holds a tet mesh");
        have_dataset_ = true;
      } else if (!have_dataset_) {
        cur_.fail("expected DATASET UNSTRUCTURED_GRID, got " + quote(kw));
      } else if (iequals(kw, "POINTS")) {
        points();
      } else if (iequals(kw, "CELLS")) {
        cells();
      } else if (iequals(kw, "CELL_TYPES")) {
        cell_types();
      } else if (iequals(kw, "CELL_DATA")) {
        context_ = Context::kCell;
        context_count_ = count("CELL_DATA");
        if (have_cells_ && context_count_ != num_cells_)
          cur_.fail("CELL_DATA " + std::to_string(context_count_) + " does not match the " +
                    std::to_string(num_cells_) + " cells");
      } else if (iequals(kw, "POINT_DATA")) {
        context_ = Context::kPoint;
        context_count_ = count("POINT_DATA");
      } else if (iequals(kw, "FIELD")) {
        field();
      } else if (iequals(kw, "METADATA")) {
        skip_metadata();
      } else if (context_ != Context::kNone && attribute(kw)) {
      } else {
        cur_.fail("unknown keyword " + quote(kw));
      }
    }
    if (!have_dataset_) cur_.fail("no DATASET UNSTRUCTURED_GRID");
    if (m_.nodes.empty() && !have_points_) cur_.fail("no POINTS section");
    if (!have_cells_) cur_.fail("no CELLS section");
    if (!have_types_) cur_.fail("no CELL_TYPES section");
    if (!cell_tags_.empty()) {
      if (cell_tags_.size() != static_cast<std::size_t>(num_cells_))
        cur_.fail("the tag array has " + std::to_string(cell_tags_.size()) + " values for " +
                  std::to_string(num_cells_) + " cells");
      for (std::size_t e = 0; e < m_.tets.size(); ++e) m_.tet_tags[e] = cell_tags_[m_.tet_ids[e]];
      for (std::size_t t = 0; t < m_.triangles.size(); ++t) m_.triangles[t].tag = cell_tags_[tri_cells_[t]];
    }
    if (m_.tets.empty()) cur_.fail("no tetrahedra (cell type 10) among the " + std::to_string(num_cells_) + " cells");
    m_.format = "vtk";
    m_.source = cur_.name();
    return std::move(m_);
  }

 private:
  enum class Context { kNone, kPoint, kCell };

  void header() {
    std::string_view l;
    if (!cur_.raw_line(l) || !detail::istarts_with(detail::trim(l), "# vtk DataFile Version"))
      cur_.fail_at(1, "not a legacy VTK file: the first line must be '# vtk DataFile Version x.y'");
    if (!cur_.raw_line(l)) cur_.fail("file ended after the header line (expected a title line)");
    if (!cur_.raw_line(l)) cur_.fail("file ended after the title line (expected ASCII or BINARY)");
    const std::string_view fmt = detail::trim(l);
    if (iequals(fmt, "BINARY"))
      cur_.fail("binary legacy VTK is not supported: save it as ASCII, or as .vtu (XML, binary allowed)");
    if (!iequals(fmt, "ASCII")) cur_.fail("expected ASCII or BINARY on line 3, got " + quote(fmt));
  }

  // `what` names the value in messages: a string, or a callable made into one only when the value is bad.
  template <class What>
  std::int64_t integer(const What& what) {
    const std::string_view t = cur_.next();
    std::int64_t v = 0;
    if (!t.empty() && detail::parse_int(t, v)) return v;
    std::string w;
    if constexpr (std::is_invocable_v<What>) {
      w = what();
    } else {
      w = what;
    }
    if (t.empty()) cur_.fail("file ended while reading " + w);
    cur_.fail("expected " + w + ", got " + quote(t));
  }

  std::int64_t count(const char* kw) {
    const std::int64_t n = integer(std::string("the count after ") + kw);
    if (n < 0 || n > detail::kMaxCount) cur_.fail(std::string("bad count after ") + kw + ": " + std::to_string(n));
    return n;
  }

  void data_type(const char* kw) {
    const std::string_view t = cur_.next();
    if (!known_data_type(t)) cur_.fail(std::string("unknown data type ") + quote(t) + " after " + kw);
  }

  void points() {
    if (have_points_) cur_.fail("a second POINTS section");
    have_points_ = true;
    const std::int64_t n = count("POINTS");
    data_type("POINTS");
    const std::size_t reserve = detail::capped(n, cur_.remaining(), 6);
    m_.nodes.reserve(reserve);
    m_.node_ids.reserve(reserve);
    for (std::int64_t i = 0; i < n; ++i) {
      Eigen::Vector3d x;
      for (int k = 0; k < 3; ++k) {
        const std::string_view t = cur_.next();
        if (t.empty())
          cur_.fail("file ended inside POINTS: expected " + std::to_string(n) + " points, got " + std::to_string(i));
        if (!detail::parse_real(t, x[k]))
          cur_.fail("point " + std::to_string(i) + ": expected a coordinate, got " + quote(t));
        if (!std::isfinite(x[k])) cur_.fail("point " + std::to_string(i) + " has a non-finite coordinate " + quote(t));
      }
      m_.nodes.push_back(x);
      m_.node_ids.push_back(i);
    }
  }

  void cells() {
    if (have_cells_) cur_.fail("a second CELLS section");
    if (!have_points_) cur_.fail("CELLS before POINTS is not supported");
    have_cells_ = true;
    const std::int64_t a = count("CELLS"), b = count("CELLS");
    if (iequals(cur_.peek(), "OFFSETS")) {
      cells_51(a, b);
      return;
    }
    // Classic layout: each cell is "npts i0 ... i(npts-1)", b values in all.
    num_cells_ = a;
    offsets_.reserve(detail::capped(a, cur_.remaining(), 4) + 1);
    conn_.reserve(detail::capped(b, cur_.remaining(), 2));
    cell_lines_.reserve(detail::capped(a, cur_.remaining(), 4));
    offsets_.push_back(0);
    std::int64_t used = 0;
    for (std::int64_t c = 0; c < a; ++c) {
      const std::string_view t = cur_.next();
      std::int64_t npts = 0;
      if (t.empty())
        cur_.fail("file ended inside CELLS: expected " + std::to_string(a) + " cells, got " + std::to_string(c));
      if (!detail::parse_int(t, npts) || npts < 0)
        cur_.fail("cell " + std::to_string(c) + ": expected its number of points, got " + quote(t));
      cell_lines_.push_back(cur_.line());
      if (npts >= b - used)
        cur_.fail("cell " + std::to_string(c) + " has " + std::to_string(npts) + " points, more than the " +
                  std::to_string(b) + " values CELLS declares");
      used += 1 + npts;
      for (std::int64_t k = 0; k < npts; ++k) {
        const std::string_view v = cur_.next();
        std::int64_t p = 0;
        if (v.empty()) cur_.fail("file ended inside CELLS, in cell " + std::to_string(c));
        if (!detail::parse_int(v, p))
          cur_.fail("cell " + std::to_string(c) + ": expected a point index, got " + quote(v));
        conn_.push_back(p);
      }
      offsets_.push_back(static_cast<std::int64_t>(conn_.size()));
    }
    if (used != b)
      cur_.fail("CELLS declares " + std::to_string(b) + " values but its " + std::to_string(a) + " cells hold " +
                std::to_string(used));
  }

  // VTK 5.1: "CELLS nOffsets nConn", "OFFSETS type" + nOffsets values, "CONNECTIVITY type" + nConn values.
  void cells_51(std::int64_t noff, std::int64_t nconn) {
    if (noff == 0 && nconn != 0) cur_.fail("CELLS 0 offsets but " + std::to_string(nconn) + " connectivity values");
    num_cells_ = noff > 0 ? noff - 1 : 0;
    cur_.next();  // OFFSETS
    data_type("OFFSETS");
    offsets_.reserve(detail::capped(noff, cur_.remaining(), 2));
    for (std::int64_t i = 0; i < noff; ++i) {
      const std::int64_t o = integer([&] { return "offset " + std::to_string(i) + " of " + std::to_string(noff); });
      if (i == 0 && o != 0) cur_.fail("the first offset must be 0, got " + std::to_string(o));
      if (i > 0 && o < offsets_.back())
        cur_.fail("offset " + std::to_string(i) + " (" + std::to_string(o) + ") is smaller than the one before");
      if (o > nconn)
        cur_.fail("offset " + std::to_string(i) + " (" + std::to_string(o) + ") is past the " + std::to_string(nconn) +
                  " connectivity values");
      offsets_.push_back(o);
    }
    if (noff > 0 && offsets_.back() != nconn)
      cur_.fail("the last offset is " + std::to_string(offsets_.back()) + ", expected " + std::to_string(nconn));
    if (!iequals(cur_.next(), "CONNECTIVITY")) cur_.fail("expected CONNECTIVITY after the OFFSETS values");
    data_type("CONNECTIVITY");
    conn_.reserve(detail::capped(nconn, cur_.remaining(), 2));
    cell_lines_.reserve(offsets_.size());
    std::size_t c = 0;
    for (std::int64_t i = 0; i < nconn; ++i) {
      const std::int64_t p =
          integer([&] { return "connectivity value " + std::to_string(i) + " of " + std::to_string(nconn); });
      while (c < static_cast<std::size_t>(num_cells_) && offsets_[c] == i) {  // the line where each cell starts
        cell_lines_.push_back(cur_.line());
        ++c;
      }
      conn_.push_back(p);
    }
    while (cell_lines_.size() < static_cast<std::size_t>(num_cells_)) cell_lines_.push_back(cur_.line());
  }

  void cell_types() {
    if (have_types_) cur_.fail("a second CELL_TYPES section");
    if (!have_cells_) cur_.fail("CELL_TYPES before CELLS is not supported");
    have_types_ = true;
    const std::int64_t n = count("CELL_TYPES");
    if (n != num_cells_)
      cur_.fail("CELL_TYPES " + std::to_string(n) + " does not match the " + std::to_string(num_cells_) + " cells");
    const std::size_t np = m_.nodes.size();
    for (std::int64_t c = 0; c < n; ++c) {
      const std::string_view t = cur_.next();
      std::int64_t type = 0;
      if (t.empty())
        cur_.fail("file ended inside CELL_TYPES: expected " + std::to_string(n) + " types, got " + std::to_string(c));
      if (!detail::parse_int(t, type))
        cur_.fail("cell " + std::to_string(c) + ": expected a cell type, got " + quote(t));
      auto cell = [&] { return std::string("cell " + std::to_string(c)); };
      if (high_order_tet(type))
        cur_.fail(cell() + ": second-order (and higher) tets are not supported (VTK cell type " + std::to_string(type) +
                  ")");
      if (!known_cell_type(type)) cur_.fail(cell() + ": unknown VTK cell type " + std::to_string(type));
      if (type != kVtkTetra && type != kVtkTriangle) continue;
      const std::size_t b = static_cast<std::size_t>(offsets_[static_cast<std::size_t>(c)]);
      const std::size_t e = static_cast<std::size_t>(offsets_[static_cast<std::size_t>(c) + 1]);
      const std::size_t want = type == kVtkTetra ? 4 : 3;
      const char* kind = type == kVtkTetra ? "tetra" : "triangle";
      if (e - b != want)
        cur_.fail(cell() + " has type " + std::to_string(type) + " (" + kind + ") but " + std::to_string(e - b) +
                  " points");
      std::uint32_t v[4] = {0, 0, 0, 0};
      for (std::size_t k = 0; k < want; ++k) {
        const std::int64_t p = conn_[b + k];
        if (p < 0 || static_cast<std::uint64_t>(p) >= np)
          cur_.fail_at(cell_lines_[static_cast<std::size_t>(c)], cell() + " (" + kind + ") references point " +
                                                                     std::to_string(p) + ", but POINTS has " +
                                                                     std::to_string(np));
        v[k] = static_cast<std::uint32_t>(p);
      }
      if (type == kVtkTetra) {
        m_.tets.push_back({v[0], v[1], v[2], v[3]});
        m_.tet_ids.push_back(c);
        m_.tet_tags.push_back(0);
      } else {
        m_.triangles.push_back({{v[0], v[1], v[2]}, 0});
        tri_cells_.push_back(static_cast<std::size_t>(c));
      }
    }
    // The connectivity is no longer needed; free it before any data arrays are read.
    std::vector<std::int64_t>().swap(conn_);
  }

  // Skips or reads n values; reads them as region tags when `tags` is set.
  void values(std::int64_t n, const std::string& what, bool tags) {
    if (tags) cell_tags_.reserve(detail::capped(n, cur_.remaining(), 2));
    for (std::int64_t i = 0; i < n; ++i) {
      const std::string_view t = cur_.next();
      if (t.empty())
        cur_.fail("file ended inside " + what + ": expected " + std::to_string(n) + " values, got " +
                  std::to_string(i));
      if (!tags) continue;
      double v = 0;
      if (!detail::parse_real(t, v) || v != std::floor(v) || v < INT32_MIN || v > INT32_MAX)
        cur_.fail(what + ": cell " + std::to_string(i) + " has tag " + quote(t) + ", not a 32-bit integer");
      cell_tags_.push_back(static_cast<std::int32_t>(v));
    }
  }

  // n * k with a clear error instead of overflow.
  std::int64_t times(std::int64_t n, std::int64_t k, const std::string& what) {
    if (k < 0 || k > 1000000 || (k > 0 && n > detail::kMaxCount * 16 / k))
      cur_.fail(what + ": bad number of components " + std::to_string(k));
    return n * k;
  }

  bool wants_tags(std::string_view name, std::int64_t components) const {
    return context_ == Context::kCell && cell_tags_.empty() && components == 1 && detail::is_tag_name(name);
  }

  // One attribute of POINT_DATA/CELL_DATA; false if kw is not an attribute keyword.
  bool attribute(std::string_view kw) {
    const std::int64_t n = context_count_;
    const std::string k(kw);
    if (iequals(kw, "SCALARS")) {
      const std::string_view name = cur_.next();
      data_type("SCALARS");
      std::int64_t comps = 1;
      if (cur_.more_on_line()) comps = integer("the number of components of SCALARS " + std::string(name));
      if (iequals(cur_.peek(), "LOOKUP_TABLE")) {
        cur_.next();
        cur_.next();
      }
      values(times(n, comps, k), "SCALARS " + std::string(name), wants_tags(name, comps));
    } else if (iequals(kw, "COLOR_SCALARS")) {
      cur_.next();
      values(times(n, integer("the number of values of COLOR_SCALARS"), k), k, false);
    } else if (iequals(kw, "LOOKUP_TABLE")) {
      cur_.next();
      values(times(integer("the size of LOOKUP_TABLE"), 4, k), k, false);
    } else if (iequals(kw, "VECTORS") || iequals(kw, "NORMALS")) {
      cur_.next();
      data_type(k.c_str());
      values(times(n, 3, k), k, false);
    } else if (iequals(kw, "TEXTURE_COORDINATES")) {
      cur_.next();
      const std::int64_t dim = integer("the dimension of TEXTURE_COORDINATES");
      data_type(k.c_str());
      values(times(n, dim, k), k, false);
    } else if (iequals(kw, "TENSORS") || iequals(kw, "TENSORS6")) {
      cur_.next();
      data_type(k.c_str());
      values(times(n, iequals(kw, "TENSORS") ? 9 : 6, k), k, false);
    } else if (iequals(kw, "GLOBAL_IDS") || iequals(kw, "PEDIGREE_IDS")) {
      cur_.next();
      data_type(k.c_str());
      values(n, k, false);
    } else {
      return false;
    }
    return true;
  }

  // "FIELD name n", then n arrays "name components tuples type" + values.
  void field() {
    cur_.next();
    const std::int64_t arrays = integer("the number of FIELD arrays");
    if (arrays < 0) cur_.fail("bad number of FIELD arrays " + std::to_string(arrays));
    for (std::int64_t a = 0; a < arrays; ++a) {
      if (iequals(cur_.peek(), "METADATA")) {
        cur_.next();
        skip_metadata();
      }
      const std::string_view name = cur_.next();
      if (name.empty()) cur_.fail("file ended inside FIELD: expected " + std::to_string(arrays) + " arrays");
      const std::int64_t comps = integer("the number of components of field array " + std::string(name));
      const std::int64_t tuples = integer("the number of tuples of field array " + std::string(name));
      if (tuples < 0) cur_.fail("field array " + std::string(name) + ": bad number of tuples");
      data_type("a FIELD array");
      const bool tags = wants_tags(name, comps) && tuples == context_count_;
      values(times(tuples, comps, "field array " + std::string(name)), "field array " + std::string(name), tags);
    }
  }

  // VTK 5.1 writes METADATA blocks (component names, information keys) that end at a blank line.
  void skip_metadata() {
    std::string_view l;
    cur_.raw_line(l);  // rest of the METADATA line
    while (cur_.raw_line(l))
      if (detail::trim(l).empty()) return;
  }

  Cursor cur_;
  Mesh m_;
  bool have_dataset_ = false, have_points_ = false, have_cells_ = false, have_types_ = false;
  std::int64_t num_cells_ = 0;
  std::vector<std::int64_t> offsets_, conn_;
  std::vector<std::size_t> cell_lines_;  // line where each cell starts, for messages
  std::vector<std::size_t> tri_cells_;   // cell index of each triangle
  std::vector<std::int32_t> cell_tags_;
  Context context_ = Context::kNone;
  std::int64_t context_count_ = 0;
};

}  // namespace

Mesh read_vtk_legacy(std::string_view text, const std::string& name) { return VtkReader(text, name).run(); }

}  // namespace tensorhap::mesh
