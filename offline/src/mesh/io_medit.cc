// MEDIT / INRIA .mesh (ASCII) reader: MeshVersionFormatted, Dimension 3, Vertices (x y z ref), Tetrahedra
// (4 vertices + ref -> tet tag), Triangles (3 vertices + ref -> boundary tag), End. Other sections (Edges,
// Corners, Ridges, normals, ...) are skipped by their known record size; an unknown keyword is an error because
// its size cannot be known. Free format: records may wrap lines. '#' starts a comment; keywords ignore case.
#include <cmath>
#include <vector>

#include "tensorhap/mesh/io.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace {

using detail::Cursor;
using detail::iequals;
using detail::quote;

struct Skipped {
  const char* name;
  int fields;  // numbers per record
};

// Sections we do not need, with the numbers in each record (vertex indices, then a ref where there is one).
constexpr Skipped kSkipped[] = {
    {"Edges", 3},
    {"Quadrilaterals", 5},
    {"Hexahedra", 9},
    {"Prisms", 7},
    {"Pyramids", 6},
    {"Corners", 1},
    {"RequiredVertices", 1},
    {"Ridges", 1},
    {"RequiredEdges", 1},
    {"RequiredTriangles", 1},
    {"RequiredQuadrilaterals", 1},
    {"RequiredTetrahedra", 1},
    {"RequiredHexahedra", 1},
    {"Normals", 3},
    {"Tangents", 3},
    {"NormalAtVertices", 2},
    {"NormalAtTriangleVertices", 3},
    {"NormalAtQuadrilateralVertices", 3},
    {"TangentAtVertices", 2},
    {"TangentAtEdgeVertices", 3},
    {"EdgesP2", 4},
    {"TrianglesP2", 7},
    {"QuadrilateralsQ2", 10},
    {"HexahedraQ2", 28},
    {"SubDomainFromMesh", 4},
};

class MeditReader {
 public:
  MeditReader(std::string_view text, const std::string& name) : cur_(text, name, '#') {}

  Mesh run() {
    const std::string_view head = cur_.next();
    if (!iequals(head, "MeshVersionFormatted")) {
      if (iequals(head, "MeshVersionUnformatted"))
        cur_.fail("binary MEDIT is not supported: convert to ASCII .mesh (MeshVersionFormatted)");
      cur_.fail("not a MEDIT .mesh file: expected MeshVersionFormatted, got " + quote(head));
    }
    const std::int64_t version = integer("the mesh version");
    if (version < 1 || version > 4) cur_.fail("unknown MeshVersionFormatted " + std::to_string(version));
    bool ended = false;
    for (std::string_view kw = cur_.next(); !kw.empty(); kw = cur_.next()) {
      if (iequals(kw, "End")) {
        ended = true;
        break;
      }
      if (iequals(kw, "Dimension")) {
        const std::int64_t d = integer("the dimension");
        if (d != 3) cur_.fail("Dimension " + std::to_string(d) + " is not supported: a tet mesh needs 3");
        have_dimension_ = true;
      } else if (iequals(kw, "Vertices")) {
        vertices();
      } else if (iequals(kw, "Tetrahedra")) {
        elements(4, "Tetrahedra");
      } else if (iequals(kw, "Triangles")) {
        elements(3, "Triangles");
      } else if (iequals(kw, "TetrahedraP2")) {
        cur_.fail("second-order tets are not supported (TetrahedraP2)");
      } else if (iequals(kw, "Identifier") || iequals(kw, "Geometry")) {
        while (cur_.more_on_line()) cur_.next();  // a file name or free text
      } else {
        skip(kw);
      }
    }
    if (!ended) cur_.fail("file ended without End: truncated?");
    if (!have_vertices_) cur_.fail_at(0, "no Vertices section");
    if (m_.tets.empty()) cur_.fail_at(0, "no Tetrahedra");
    m_.source = cur_.name();
    m_.format = "medit";
    return std::move(m_);
  }

 private:
  std::int64_t integer(const std::string& what) {
    const std::string_view t = cur_.next();
    std::int64_t v = 0;
    if (t.empty()) cur_.fail("file ended while reading " + what);
    if (!detail::parse_int(t, v)) cur_.fail("expected " + what + ", got " + quote(t));
    return v;
  }

  std::int64_t count(std::string_view kw) {
    const std::int64_t n = integer("the number of " + std::string(kw));
    if (n < 0 || n > detail::kMaxCount) cur_.fail("bad number of " + std::string(kw) + ": " + std::to_string(n));
    return n;
  }

  [[noreturn]] void ended(std::string_view kw, std::int64_t n, std::int64_t i) {
    cur_.fail("file ended inside " + std::string(kw) + ": expected " + std::to_string(n) + ", got " +
              std::to_string(i));
  }

  void vertices() {
    if (!have_dimension_) cur_.fail("Vertices before Dimension");
    if (have_vertices_) cur_.fail("a second Vertices section");
    have_vertices_ = true;
    const std::int64_t n = count("Vertices");
    m_.nodes.reserve(detail::capped(n, cur_.remaining(), 8));
    m_.node_ids.reserve(m_.nodes.capacity());
    for (std::int64_t i = 0; i < n; ++i) {
      auto node = [&] { return std::string("node " + std::to_string(i) + " (id " + std::to_string(i + 1) + ")"); };
      Eigen::Vector3d x;
      for (int k = 0; k < 4; ++k) {
        const std::string_view t = cur_.next();
        if (t.empty()) ended("Vertices", n, i);
        double v = 0;
        if (k < 3 ? !detail::parse_real(t, v) : !detail::parse_real(t, v) || v != std::floor(v))
          cur_.fail(node() + ": expected " + (k < 3 ? "a coordinate" : "its integer ref") + ", got " + quote(t));
        if (!std::isfinite(v)) cur_.fail(node() + " has a non-finite coordinate " + quote(t));
        if (k < 3) x[k] = v;
      }
      m_.nodes.push_back(x);
      m_.node_ids.push_back(i + 1);
    }
  }

  void elements(int nv, std::string_view kw) {
    if (!have_vertices_) cur_.fail(std::string(kw) + " before Vertices");
    const std::int64_t n = count(kw);
    const auto np = static_cast<std::int64_t>(m_.nodes.size());
    const bool tets = nv == 4;
    if (tets) m_.tets.reserve(m_.tets.size() + detail::capped(n, cur_.remaining(), 10));
    for (std::int64_t i = 0; i < n; ++i) {
      auto who = [&] {
        return std::string(tets ? "element " + std::to_string(m_.tets.size()) + " (id " +
                                      std::to_string(m_.tets.size() + 1) + ")"
                                : "triangle " + std::to_string(m_.triangles.size()) + " (id " +
                                      std::to_string(m_.triangles.size() + 1) + ")");
      };
      std::uint32_t v[4] = {0, 0, 0, 0};
      for (int k = 0; k < nv; ++k) {
        const std::string_view t = cur_.next();
        std::int64_t r = 0;
        if (t.empty()) ended(kw, n, i);
        if (!detail::parse_int(t, r)) cur_.fail(who() + ": expected a vertex number, got " + quote(t));
        if (r < 1 || r > np)
          cur_.fail(who() + " references vertex " + std::to_string(r) + ", but there are " + std::to_string(np) +
                    " vertices (numbered from 1)");
        v[k] = static_cast<std::uint32_t>(r - 1);
      }
      const std::string_view t = cur_.next();
      std::int64_t ref = 0;
      if (t.empty()) ended(kw, n, i);
      if (!detail::parse_int(t, ref) || !detail::fits_i32(ref))
        cur_.fail(who() + ": expected its ref (a 32-bit integer), got " + quote(t));
      if (tets) {
        m_.tets.push_back({v[0], v[1], v[2], v[3]});
        m_.tet_ids.push_back(static_cast<std::int64_t>(m_.tets.size()));
        m_.tet_tags.push_back(static_cast<std::int32_t>(ref));
      } else {
        m_.triangles.push_back({{v[0], v[1], v[2]}, static_cast<std::int32_t>(ref)});
      }
    }
  }

  void skip(std::string_view kw) {
    for (const Skipped& s : kSkipped) {
      if (!iequals(kw, s.name)) continue;
      const std::int64_t n = count(kw);
      for (std::int64_t i = 0; i < n; ++i)
        for (int k = 0; k < s.fields; ++k) {
          const std::string_view t = cur_.next();
          double v = 0;
          if (t.empty()) ended(kw, n, i);
          if (!detail::parse_real(t, v))
            cur_.fail(std::string(kw) + " " + std::to_string(i + 1) + ": expected a number, got " + quote(t));
        }
      return;
    }
    cur_.fail("unknown MEDIT keyword " + quote(kw));
  }

  Cursor cur_;
  Mesh m_;
  bool have_dimension_ = false, have_vertices_ = false;
};

}  // namespace

Mesh read_medit(std::string_view text, const std::string& name) { return MeditReader(text, name).run(); }

}  // namespace tensorhap::mesh
