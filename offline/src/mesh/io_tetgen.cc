// TetGen reader: x.node, x.ele and optionally x.face (boundary markers become triangle tags). TetGen numbers
// nodes from 0 or 1, whichever the first node of x.node uses, and references them by that number; the first
// attribute of x.ele (the region attribute written by tetgen -A) becomes the tet tag when every tet has an
// integral one. '#' starts a comment; blank lines are ignored.
#include <cmath>
#include <type_traits>
#include <vector>

#include "tensorhap/mesh/io.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace {

using detail::Cursor;
using detail::Fields;
using detail::quote;

std::string strip_extension(const std::string& name) {
  for (const char* e : {".node", ".ele", ".face"}) {
    const std::string_view ext(e);
    if (name.size() > ext.size() && detail::iequals(std::string_view(name).substr(name.size() - ext.size()), ext))
      return name.substr(0, name.size() - ext.size());
  }
  return name;
}

using detail::int_field;

// The header line: up to `max` integers, missing ones keep their defaults.
void header(Cursor& c, const char* what, std::int64_t* v, int max) {
  Fields f;
  if (!c.next_line(f)) c.fail_at(0, std::string("empty file: expected the header line (") + what + ")");
  for (int k = 0; k < max; ++k) {
    const std::string_view t = f.next();
    if (t.empty()) {
      if (k == 0) c.fail(std::string("expected ") + what);
      return;
    }
    if (!detail::parse_int(t, v[k]) || v[k] < 0)
      c.fail(std::string("expected the header (") + what + "), got " + quote(f.text()));
  }
  if (const std::string_view extra = f.next(); !extra.empty())
    c.fail(std::string("unexpected field ") + quote(extra) + " in the header (" + what + ")");
  if (v[0] > detail::kMaxCount) c.fail("count too large: " + std::to_string(v[0]));
}

Fields record(Cursor& c, std::int64_t i, std::int64_t n, const char* what) {
  Fields f;
  if (!c.next_line(f)) c.fail("file ended: expected " + std::to_string(n) + " " + what + ", got " + std::to_string(i));
  return f;
}

void no_more(Cursor& c, std::int64_t n, const char* what) {
  Fields f;
  if (c.next_line(f)) c.fail("more lines than the " + std::to_string(n) + " " + what + " the header declares");
}

}  // namespace

Mesh read_tetgen(std::string_view node_text, std::string_view ele_text, std::string_view face_text,
                 const std::string& name) {
  const std::string base = strip_extension(name);
  Mesh m;
  m.source = name;
  m.format = "tetgen";

  // .node: "<#points> <dim=3> <#attributes> <#markers 0|1>", then "<id> x y z [attributes] [marker]".
  Cursor nc(node_text, base + ".node", '#');
  std::int64_t nh[4] = {0, 3, 0, 0};
  header(nc, "#points dimension #attributes #markers", nh, 4);
  if (nh[1] != 3) nc.fail("dimension " + std::to_string(nh[1]) + " is not supported: a tet mesh needs 3");
  if (nh[3] > 1) nc.fail("the number of boundary markers must be 0 or 1, got " + std::to_string(nh[3]));
  if (nh[0] == 0) nc.fail("the mesh has no nodes");
  const std::int64_t np = nh[0], nattr = nh[2], nmark = nh[3];
  if (nattr > 1000000) nc.fail("too many attributes: " + std::to_string(nattr));
  m.nodes.reserve(detail::capped(np, nc.remaining(), 8));
  m.node_ids.reserve(m.nodes.capacity());
  std::int64_t first = 0;
  for (std::int64_t i = 0; i < np; ++i) {
    Fields f = record(nc, i, np, "nodes");
    const std::int64_t id = int_field(nc, f, "a node number");
    if (i == 0) {
      if (id != 0 && id != 1) nc.fail("the first node is numbered " + std::to_string(id) + "; TetGen starts at 0 or 1");
      first = id;
    } else if (id != first + i) {
      nc.fail("node " + std::to_string(i) + " is numbered " + std::to_string(id) + ", expected " +
              std::to_string(first + i) + " (TetGen numbers nodes consecutively)");
    }
    auto node = [&] { return std::string("node " + std::to_string(i) + " (id " + std::to_string(id) + ")"); };
    const Eigen::Vector3d x = detail::read_xyz(nc, f, node());
    for (std::int64_t k = 0; k < nattr + nmark; ++k) {
      const std::string_view t = f.next();
      double a = 0;
      if (t.empty())
        nc.fail(node() + ": line ends before its " + std::to_string(nattr) + " attributes and " +
                std::to_string(nmark) + " markers");
      if (!detail::parse_real(t, a)) nc.fail(node() + ": expected a number, got " + quote(t));
    }
    if (const std::string_view extra = f.next(); !extra.empty())
      nc.fail(node() + ": unexpected field " + quote(extra) + " (the header declares " + std::to_string(nattr) +
              " attributes and " + std::to_string(nmark) + " markers)");
    m.nodes.push_back(x);
    m.node_ids.push_back(id);
  }
  no_more(nc, np, "nodes");

  auto node_ref = [&](Cursor& c, Fields& f, const auto& who) {
    const std::int64_t id = int_field(c, f, "a node number");
    if (id < first || id - first >= np)
      c.fail(who() + " references node " + std::to_string(id) + ", which is not in " + base + ".node (nodes " +
             std::to_string(first) + ".." + std::to_string(first + np - 1) + ")");
    return static_cast<std::uint32_t>(id - first);
  };

  // .ele: "<#tets> <nodes per tet (4)> <#attributes>", then "<id> n1 n2 n3 n4 [attributes]".
  Cursor ec(ele_text, base + ".ele", '#');
  std::int64_t eh[3] = {0, 4, 0};
  header(ec, "#tetrahedra nodes-per-tet #attributes", eh, 3);
  if (eh[1] == 10) ec.fail("second-order tets are not supported (10 nodes per tet; remesh without -o2)");
  if (eh[1] != 4) ec.fail(std::to_string(eh[1]) + " nodes per tetrahedron: expected 4");
  if (eh[2] > 1000000) ec.fail("too many attributes: " + std::to_string(eh[2]));
  const std::int64_t nt = eh[0], tattr = eh[2];
  m.tets.reserve(detail::capped(nt, ec.remaining(), 10));
  std::vector<double> region;
  bool integral = tattr > 0;
  for (std::int64_t e = 0; e < nt; ++e) {
    Fields f = record(ec, e, nt, "tetrahedra");
    const std::int64_t id = int_field(ec, f, "a tetrahedron number");
    auto who = [&] { return std::string("element " + std::to_string(e) + " (id " + std::to_string(id) + ")"); };
    std::array<std::uint32_t, 4> v{};
    for (auto& x : v) x = node_ref(ec, f, who);
    for (std::int64_t k = 0; k < tattr; ++k) {
      const std::string_view t = f.next();
      double a = 0;
      if (t.empty()) ec.fail(who() + ": line ends before its " + std::to_string(tattr) + " attributes");
      if (!detail::parse_real(t, a)) ec.fail(who() + ": expected an attribute, got " + quote(t));
      if (k == 0) {
        integral = integral && a == std::floor(a) && a >= INT32_MIN && a <= INT32_MAX;
        region.push_back(a);
      }
    }
    if (const std::string_view extra = f.next(); !extra.empty())
      ec.fail(who() + ": unexpected field " + quote(extra) + " (the header declares " + std::to_string(tattr) +
              " attributes)");
    m.tets.push_back(v);
    m.tet_ids.push_back(id);
  }
  no_more(ec, nt, "tetrahedra");
  m.tet_tags.assign(m.tets.size(), 0);
  if (integral)
    for (std::size_t e = 0; e < m.tets.size(); ++e) m.tet_tags[e] = static_cast<std::int32_t>(region[e]);
  if (m.tets.empty()) ec.fail_at(0, "no tetrahedra");

  // .face: "<#faces> <#markers 0|1>", then "<id> n1 n2 n3 [marker]" (tetgen -nn adds two more columns).
  Cursor fc(face_text, base + ".face", '#');
  if (fc.at_end()) return m;
  std::int64_t fh[2] = {0, 0};
  header(fc, "#faces #markers", fh, 2);
  if (fh[1] > 1) fc.fail("the number of boundary markers must be 0 or 1, got " + std::to_string(fh[1]));
  const std::int64_t nf = fh[0];
  m.triangles.reserve(detail::capped(nf, fc.remaining(), 8));
  for (std::int64_t i = 0; i < nf; ++i) {
    Fields f = record(fc, i, nf, "faces");
    const std::int64_t id = int_field(fc, f, "a face number");
    auto who = [&] { return std::string("face " + std::to_string(i) + " (id " + std::to_string(id) + ")"); };
    TaggedTriangle t;
    for (auto& x : t.v) x = node_ref(fc, f, who);
    if (fh[1] == 1) {
      const std::int64_t mark = int_field(fc, f, [&] { return "the boundary marker of " + who(); });
      if (!detail::fits_i32(mark)) fc.fail(who() + ": boundary marker " + std::to_string(mark) + " beyond 32 bits");
      t.tag = static_cast<std::int32_t>(mark);
    }
    m.triangles.push_back(t);
  }
  no_more(fc, nf, "faces");
  return m;
}

}  // namespace tensorhap::mesh
