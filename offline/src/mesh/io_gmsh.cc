// Gmsh MSH reader: v1 ($NOD/$ELM) and v2.x ASCII ($MeshFormat, $PhysicalNames, $Nodes, $Elements).
// Binary MSH and MSH 4 are refused with a message saying how to convert. Records are read line by line: Gmsh
// writes one node or element per line, and a line with the wrong number of fields is the clearest sign of a
// corrupt or hand-edited file.
#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

#include "tensorhap/mesh/io.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace {

using detail::Cursor;
using detail::Fields;
using detail::quote;

// Nodes per element for the Gmsh element types we know; 0 = unknown type.
int nodes_of_type(std::int64_t t) {
  static constexpr int kNodes[] = {0, 2,  3,  4,  4, 8,  6,  5,  3,  6,  9, 10, 27, 18, 14, 1,
                                   8, 20, 15, 13, 9, 10, 12, 15, 15, 21, 4, 5,  6,  20, 35, 56};
  if (t >= 1 && t <= 31) return kNodes[t];
  if (t == 92) return 64;
  if (t == 93) return 125;
  return 0;
}

constexpr std::int64_t kTet = 4, kTriangle = 2, kTet10 = 11;
bool is_high_order_tet(std::int64_t t) { return t == kTet10 || t == 29 || t == 30 || t == 31; }

// File node id -> 0-based position. Dense table when the ids are nearly contiguous (the usual case), hash map
// otherwise.
class IdMap {
 public:
  static constexpr std::uint32_t kNone = 0xffffffffu;

  // False (with the two positions) when an id appears twice.
  bool build(const std::vector<std::int64_t>& ids, std::size_t& first, std::size_t& second) {
    if (ids.empty()) return true;
    const auto [mn, mx] = std::minmax_element(ids.begin(), ids.end());
    base_ = *mn;
    const std::uint64_t range = static_cast<std::uint64_t>(*mx) - static_cast<std::uint64_t>(*mn);
    dense_ = range <= 2 * static_cast<std::uint64_t>(ids.size()) + 1024;
    if (dense_) {
      table_.assign(static_cast<std::size_t>(range) + 1, kNone);
      for (std::size_t i = 0; i < ids.size(); ++i) {
        std::uint32_t& slot = table_[static_cast<std::uint64_t>(ids[i]) - static_cast<std::uint64_t>(base_)];
        if (slot != kNone) {
          first = slot, second = i;
          return false;
        }
        slot = static_cast<std::uint32_t>(i);
      }
    } else {
      map_.reserve(ids.size());
      for (std::size_t i = 0; i < ids.size(); ++i) {
        const auto [it, inserted] = map_.emplace(ids[i], static_cast<std::uint32_t>(i));
        if (!inserted) {
          first = it->second, second = i;
          return false;
        }
      }
    }
    return true;
  }

  std::uint32_t find(std::int64_t id) const {
    if (dense_) {
      const std::uint64_t off = static_cast<std::uint64_t>(id) - static_cast<std::uint64_t>(base_);
      return off < table_.size() ? table_[off] : kNone;
    }
    const auto it = map_.find(id);
    return it == map_.end() ? kNone : it->second;
  }

 private:
  bool dense_ = true;
  std::int64_t base_ = 0;
  std::vector<std::uint32_t> table_;
  std::unordered_map<std::int64_t, std::uint32_t> map_;
};

class GmshReader {
 public:
  GmshReader(std::string_view text, const std::string& name) : cur_(text, name) {}

  Mesh run() {
    Fields f;
    while (cur_.next_line(f)) {
      const std::string_view head = f.next();
      if (head.empty() || head.front() != '$')
        cur_.fail("expected a section such as $MeshFormat, $Nodes or $Elements, got " + quote(head));
      if (!f.next().empty()) cur_.fail("unexpected text after " + std::string(head));
      if (detail::iequals(head, "$MeshFormat")) {
        read_format();
      } else if (detail::iequals(head, "$NOD") || detail::iequals(head, "$Nodes")) {
        read_nodes(head);
      } else if (detail::iequals(head, "$ELM") || detail::iequals(head, "$Elements")) {
        read_elements(head, detail::iequals(head, "$ELM"));
      } else if (detail::iequals(head, "$PhysicalNames")) {
        read_physical_names();
      } else if (detail::iequals(head, "$ParametricNodes")) {
        cur_.fail("$ParametricNodes is not supported: re-save the mesh with gmsh -save -format msh22");
      } else {
        skip_section(head);  // $Comments, $NodeData, $ElementData, $Periodic, ...: nothing we need
      }
    }
    if (!have_nodes_) cur_.fail_at(0, "no $Nodes (or $NOD) section: not a Gmsh mesh");
    if (!have_elements_) cur_.fail_at(0, "no $Elements (or $ELM) section");
    if (m_.tets.empty())
      cur_.fail_at(0, "no tetrahedra (element type 4) among the " + std::to_string(num_elements_) + " elements");
    m_.format = have_format_ ? "gmsh-v2.2" : "gmsh-v1";
    m_.source = cur_.name();
    return std::move(m_);
  }

 private:
  // Reads the section's end line ("$EndNodes") after `count` records.
  void expect_end(std::string_view head, std::int64_t count, const char* what) {
    const std::string end = end_name(head);
    Fields f;
    if (!cur_.next_line(f)) cur_.fail("file ended before " + end);
    const std::string_view t = f.next();
    if (!detail::iequals(t, end))
      cur_.fail("expected " + end + " after " + std::to_string(count) + " " + what + ", got " + quote(f.text()));
  }

  // "$Nodes" -> "$EndNodes", "$NOD" -> "$ENDNOD" (v1 sections are upper case).
  static std::string end_name(std::string_view head) {
    const std::string body(head.substr(1));
    const bool upper = std::none_of(body.begin(), body.end(), [](char c) { return c >= 'a' && c <= 'z'; });
    return (upper ? "$END" : "$End") + body;
  }

  // A record line of a counted section; fails clearly when the file or the section ends early.
  Fields record(std::string_view head, std::int64_t i, std::int64_t count, const char* what) {
    Fields f;
    if (!cur_.next_line(f))
      cur_.fail("file ended inside " + std::string(head) + ": expected " + std::to_string(count) + " " + what +
                ", got " + std::to_string(i));
    const std::string_view t = f.text();
    if (!t.empty() && t.front() == '$')
      cur_.fail(std::string(head) + " ended (" + std::string(t.substr(0, 40)) + ") after " + std::to_string(i) +
                " of " + std::to_string(count) + " " + what);
    return f;
  }

  std::int64_t count_line(std::string_view head, const char* what) {
    Fields f;
    if (!cur_.next_line(f)) cur_.fail("file ended after " + std::string(head) + ": expected the number of " + what);
    const std::string_view t = f.next();
    std::int64_t n = 0;
    if (!detail::parse_int(t, n) || n < 0)
      cur_.fail("expected the number of " + std::string(what) + " after " + std::string(head) + ", got " +
                quote(f.text()));
    if (!f.next().empty())
      cur_.fail("expected only the number of " + std::string(what) + " after " + std::string(head) + ", got " +
                quote(f.text()) + " (MSH 4 files are not supported: re-save with gmsh -save -format msh22)");
    if (n > detail::kMaxCount) cur_.fail("too many " + std::string(what) + ": " + std::to_string(n));
    return n;
  }

  void read_format() {
    Fields f;
    if (!cur_.next_line(f)) cur_.fail("file ended inside $MeshFormat");
    const std::string_view ver = f.next(), type = f.next(), size = f.next();
    double v = 0;
    std::int64_t ft = 0, ds = 0;
    if (!detail::parse_real(ver, v) || !detail::parse_int(type, ft) || !detail::parse_int(size, ds))
      cur_.fail("expected 'version file-type data-size' in $MeshFormat, got " + quote(f.text()));
    if (!std::isfinite(v)) cur_.fail("bad MSH version " + quote(ver) + " in $MeshFormat");
    if (v >= 3)
      cur_.fail("MSH version " + std::string(ver) +
                " is not supported (only v1 and v2 ASCII): re-save with gmsh -save -format msh22");
    if (v < 2) cur_.fail("MSH version " + std::string(ver) + " in $MeshFormat is not a known Gmsh version");
    if (ft != 0)
      cur_.fail("binary MSH is not supported: re-save as ASCII with gmsh -save -format msh22 (without -bin)");
    have_format_ = true;
    expect_end("$MeshFormat", 1, "line");
  }

  void read_physical_names() {
    const std::int64_t n = count_line("$PhysicalNames", "physical names");
    for (std::int64_t i = 0; i < n; ++i) {
      Fields f = record("$PhysicalNames", i, n, "physical names");
      std::int64_t dim = 0, tag = 0;
      if (!detail::parse_int(f.next(), dim) || !detail::parse_int(f.next(), tag) || !detail::fits_i32(tag))
        cur_.fail("expected 'dimension tag \"name\"' in $PhysicalNames, got " + quote(f.text()));
      std::string_view nm = f.rest();
      if (nm.size() >= 2 && nm.front() == '"' && nm.back() == '"') nm = nm.substr(1, nm.size() - 2);
      // Volume names win over surface names when both use the same number.
      const auto t = static_cast<std::int32_t>(tag);
      if (dim == 3 || (dim == 2 && !m_.tag_names.count(t))) m_.tag_names[t] = std::string(nm);
    }
    expect_end("$PhysicalNames", n, "physical names");
  }

  void read_nodes(std::string_view head) {
    if (have_nodes_) cur_.fail("a second " + std::string(head) + " section");
    have_nodes_ = true;
    nodes_head_ = head;
    const std::int64_t n = count_line(head, "nodes");
    const std::size_t reserve = detail::capped(n, cur_.remaining(), 8);
    m_.nodes.reserve(reserve);
    m_.node_ids.reserve(reserve);
    std::vector<std::size_t> lines;
    lines.reserve(reserve);
    for (std::int64_t i = 0; i < n; ++i) {
      Fields f = record(head, i, n, "nodes");
      std::int64_t id = 0;
      const std::string_view tid = f.next();
      if (!detail::parse_int(tid, id))
        cur_.fail("node " + std::to_string(i) + ": expected a node id, got " + quote(tid));
      Eigen::Vector3d x;
      for (int k = 0; k < 3; ++k) {
        const std::string_view t = f.next();
        if (t.empty())
          cur_.fail("node " + std::to_string(i) + " (id " + std::to_string(id) + ") has " + std::to_string(k) +
                    " coordinates, expected 3");
        if (!detail::parse_real(t, x[k]))
          cur_.fail("node " + std::to_string(i) + " (id " + std::to_string(id) + "): expected a coordinate, got " +
                    quote(t));
        if (!std::isfinite(x[k]))
          cur_.fail("node " + std::to_string(i) + " (id " + std::to_string(id) + ") has a non-finite coordinate " +
                    quote(t));
      }
      if (const std::string_view extra = f.next(); !extra.empty())
        cur_.fail("node " + std::to_string(i) + " (id " + std::to_string(id) + "): unexpected field " + quote(extra) +
                  " after the 3 coordinates");
      m_.nodes.push_back(x);
      m_.node_ids.push_back(id);
      lines.push_back(f.line());
    }
    expect_end(head, n, "nodes");
    std::size_t a = 0, b = 0;
    if (!ids_.build(m_.node_ids, a, b))
      cur_.fail_at(lines[b], "node " + std::to_string(b) + " has id " + std::to_string(m_.node_ids[b]) +
                                 ", already used by node " + std::to_string(a) + " (line " + std::to_string(lines[a]) +
                                 ")");
  }

  void read_elements(std::string_view head, bool v1) {
    if (have_elements_) cur_.fail("a second " + std::string(head) + " section");
    if (!have_nodes_) cur_.fail(std::string(head) + " before the node section: Gmsh writes $Nodes first");
    have_elements_ = true;
    const std::int64_t n = count_line(head, "elements");
    num_elements_ = n;
    m_.tets.reserve(detail::capped(n, cur_.remaining(), 12));
    std::int64_t nodes[128];
    for (std::int64_t i = 0; i < n; ++i) {
      Fields f = record(head, i, n, "elements");
      std::int64_t id = 0, type = 0, phys = 0;
      const std::string_view tid = f.next();
      if (!detail::parse_int(tid, id))
        cur_.fail("element " + std::to_string(i) + " of " + std::string(head) + ": expected an element id, got " +
                  quote(tid));
      auto el = [&] { return std::string("element id " + std::to_string(id)); };
      auto field = [&](const char* what) {
        const std::string_view t = f.next();
        std::int64_t v = 0;
        if (t.empty()) cur_.fail(el() + ": line ends before its " + what);
        if (!detail::parse_int(t, v)) cur_.fail(el() + ": expected " + what + ", got " + quote(t));
        return v;
      };
      type = field("element type");
      const int nn = nodes_of_type(type);
      if (type == kTet10)
        cur_.fail(el() + ": second-order tets are not supported (element type 11); mesh with order 1");
      if (is_high_order_tet(type))
        cur_.fail(el() + ": higher-order tets are not supported (element type " + std::to_string(type) + ")");
      if (nn == 0) cur_.fail(el() + ": unknown Gmsh element type " + std::to_string(type));
      if (v1) {
        phys = field("physical region");
        field("elementary region");
        const std::int64_t listed = field("number of nodes");
        if (listed != nn)
          cur_.fail(el() + " of type " + std::to_string(type) + " lists " + std::to_string(listed) +
                    " nodes; that type has " + std::to_string(nn));
      } else {
        const std::int64_t ntags = field("number of tags");
        if (ntags < 0 || ntags > 64) cur_.fail(el() + ": bad number of tags " + std::to_string(ntags));
        for (std::int64_t k = 0; k < ntags; ++k) {
          const std::int64_t t = field("tags");
          if (k == 0) phys = t;
        }
      }
      for (int k = 0; k < nn; ++k) nodes[k] = field("nodes");
      if (const std::string_view extra = f.next(); !extra.empty())
        cur_.fail(el() + " (type " + std::to_string(type) + "): unexpected field " + quote(extra) + " after its " +
                  std::to_string(nn) + " nodes");
      if (type != kTet && type != kTriangle) continue;  // points, lines, quads, hexes...: not part of the model
      if (!detail::fits_i32(phys)) cur_.fail(el() + ": physical tag " + std::to_string(phys) + " does not fit 32 bits");
      auto who = [&] {
        return std::string(type == kTet
                               ? "element " + std::to_string(m_.tets.size()) + " (id " + std::to_string(id) + ")"
                               : "triangle " + std::to_string(m_.triangles.size()) + " (element id " +
                                     std::to_string(id) + ")");
      };
      std::uint32_t v[4] = {0, 0, 0, 0};
      for (int k = 0; k < nn; ++k) {
        v[k] = ids_.find(nodes[k]);
        if (v[k] == IdMap::kNone)
          cur_.fail(who() + " references node id " + std::to_string(nodes[k]) + ", which is not in " + nodes_head_);
      }
      if (type == kTet) {
        m_.tets.push_back({v[0], v[1], v[2], v[3]});
        m_.tet_ids.push_back(id);
        m_.tet_tags.push_back(static_cast<std::int32_t>(phys));
      } else {
        m_.triangles.push_back({{v[0], v[1], v[2]}, static_cast<std::int32_t>(phys)});
      }
    }
    expect_end(head, n, "elements");
  }

  void skip_section(std::string_view head) {
    const std::string end = end_name(head);
    const std::size_t start = cur_.line();
    Fields f;
    while (cur_.next_line(f))
      if (detail::iequals(f.next(), end)) return;
    cur_.fail("file ended inside " + std::string(head) + " (line " + std::to_string(start) + "): no " + end);
  }

  Cursor cur_;
  Mesh m_;
  IdMap ids_;
  std::string nodes_head_;
  bool have_format_ = false, have_nodes_ = false, have_elements_ = false;
  std::int64_t num_elements_ = 0;
};

}  // namespace

Mesh read_gmsh(std::string_view text, const std::string& name) { return GmshReader(text, name).run(); }

}  // namespace tensorhap::mesh
