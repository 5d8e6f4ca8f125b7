// Vega FEM .veg reader: *VERTICES ("n 3 0 0", then "index x y z"), *ELEMENTS / TET ("m 4 0", then
// "index v1 v2 v3 v4"); *MATERIAL, *REGION, *SET and the like are skipped. Vertices are numbered from 1 (Vega
// also takes 0 when the first vertex says so); elements reference vertices by that number. Fields may be
// separated by blanks or commas; '#' starts a comment; keywords are matched without regard to case.
#include <cmath>
#include <type_traits>

#include "tensorhap/mesh/io.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace {

using detail::Cursor;
using detail::Fields;
using detail::quote;

using detail::int_field;

bool is_keyword(const Fields& f) { return !f.text().empty() && f.text().front() == '*'; }

}  // namespace

Mesh read_vega(std::string_view text, const std::string& name) {
  Cursor c(text, name, '#', /*comma_is_space=*/true);
  Mesh m;
  m.source = name;
  m.format = "vega";
  bool have_vertices = false, have_elements = false;
  std::int64_t first = 1;
  Fields f;
  bool pending = false;  // f holds a keyword line not yet handled
  for (;;) {
    if (!pending && !c.next_line(f)) break;
    pending = false;
    const std::string_view kw = f.next();
    if (kw.empty() || kw.front() != '*') {
      if (!have_vertices) c.fail("expected *VERTICES, got " + quote(f.text()));
      continue;  // the body of a section we skip (*MATERIAL, *SET, ...)
    }
    if (detail::iequals(kw, "*INCLUDE")) c.fail("*INCLUDE is not supported: paste the included file in");
    if (detail::iequals(kw, "*VERTICES")) {
      if (have_vertices) c.fail("a second *VERTICES section");
      have_vertices = true;
      Fields h;
      if (!c.next_line(h)) c.fail("file ended after *VERTICES: expected 'count 3 0 0'");
      const std::int64_t n = int_field(c, h, "the number of vertices");
      if (n <= 0 || n > detail::kMaxCount) c.fail("bad number of vertices " + std::to_string(n));
      m.nodes.reserve(detail::capped(n, c.remaining(), 8));
      m.node_ids.reserve(m.nodes.capacity());
      for (std::int64_t i = 0; i < n; ++i) {
        if (!c.next_line(f))
          c.fail("file ended inside *VERTICES: expected " + std::to_string(n) + " vertices, got " + std::to_string(i));
        if (is_keyword(f))
          c.fail(std::string(f.next()) + " after " + std::to_string(i) + " of the " + std::to_string(n) +
                 " vertices *VERTICES declares");
        const std::int64_t id = int_field(c, f, "a vertex index");
        if (i == 0) {
          if (id != 0 && id != 1) c.fail("the first vertex has index " + std::to_string(id) + "; Vega starts at 1");
          first = id;
        } else if (id != first + i) {
          c.fail("vertex " + std::to_string(i) + " has index " + std::to_string(id) + ", expected " +
                 std::to_string(first + i) + " (Vega numbers vertices consecutively)");
        }
        auto node = [&] { return std::string("node " + std::to_string(i) + " (id " + std::to_string(id) + ")"); };
        const Eigen::Vector3d x = detail::read_xyz(c, f, node());
        if (const std::string_view extra = f.next(); !extra.empty())
          c.fail(node() + ": unexpected field " + quote(extra) + " after the 3 coordinates");
        m.nodes.push_back(x);
        m.node_ids.push_back(id);
      }
    } else if (detail::iequals(kw, "*ELEMENTS")) {
      if (!have_vertices) c.fail("*ELEMENTS before *VERTICES");
      if (have_elements) c.fail("a second *ELEMENTS section");
      have_elements = true;
      Fields t;
      if (!c.next_line(t)) c.fail("file ended after *ELEMENTS: expected the element type (TET)");
      const std::string_view type = t.next();
      if (detail::iequals(type, "CUBIC")) c.fail("CUBIC (hexahedral) Vega meshes are not supported: only TET");
      if (!detail::iequals(type, "TET")) c.fail("unknown element type " + quote(type) + ": expected TET");
      Fields h;
      if (!c.next_line(h)) c.fail("file ended after TET: expected 'count 4 0'");
      const std::int64_t n = int_field(c, h, "the number of elements");
      if (n < 0 || n > detail::kMaxCount) c.fail("bad number of elements " + std::to_string(n));
      if (const std::string_view per = h.next(); !per.empty()) {
        std::int64_t k = 0;
        if (!detail::parse_int(per, k) || k != 4) c.fail("TET elements have 4 vertices, the header says " + quote(per));
      }
      m.tets.reserve(detail::capped(n, c.remaining(), 10));
      const auto np = static_cast<std::int64_t>(m.nodes.size());
      for (std::int64_t e = 0; e < n; ++e) {
        if (!c.next_line(f))
          c.fail("file ended inside *ELEMENTS: expected " + std::to_string(n) + " elements, got " + std::to_string(e));
        if (is_keyword(f))
          c.fail(std::string(f.next()) + " after " + std::to_string(e) + " of the " + std::to_string(n) +
                 " elements *ELEMENTS declares");
        const std::int64_t id = int_field(c, f, "an element index");
        auto who = [&] { return std::string("element " + std::to_string(e) + " (id " + std::to_string(id) + ")"); };
        std::array<std::uint32_t, 4> v{};
        for (auto& x : v) {
          const std::int64_t r = int_field(c, f, [&] { return "the 4 vertices of " + who(); });
          if (r < first || r - first >= np)
            c.fail(who() + " references vertex " + std::to_string(r) + ", but the vertices are numbered " +
                   std::to_string(first) + ".." + std::to_string(first + np - 1));
          x = static_cast<std::uint32_t>(r - first);
        }
        if (const std::string_view extra = f.next(); !extra.empty())
          c.fail(who() + ": unexpected field " + quote(extra) + " after its 4 vertices");
        m.tets.push_back(v);
        m.tet_ids.push_back(id);
        m.tet_tags.push_back(0);
      }
    }
    // Any other keyword (*MATERIAL, *REGION, *SET, *SOLVER, ...): its lines are skipped by the loop.
    if (have_vertices && !pending) {
      // After a counted section the next line must be a keyword (or the end): more data means a wrong count.
      if (detail::iequals(kw, "*VERTICES") || detail::iequals(kw, "*ELEMENTS")) {
        if (c.next_line(f)) {
          if (!is_keyword(f))
            c.fail("more lines than the " + std::string(detail::iequals(kw, "*VERTICES") ? "vertices" : "elements") +
                   " the header declares: " + quote(f.text()));
          pending = true;
        }
      }
    }
  }
  if (!have_vertices) c.fail_at(0, "no *VERTICES section: not a Vega .veg file");
  if (!have_elements) c.fail_at(0, "no *ELEMENTS section");
  if (m.tets.empty()) c.fail_at(0, "no tetrahedra in *ELEMENTS");
  return m;
}

}  // namespace tensorhap::mesh
