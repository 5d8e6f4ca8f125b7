#include "tensorhap/mesh/check.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <initializer_list>
#include <limits>
#include <numbers>
#include <numeric>
#include <tuple>
#include <utility>

#include "tensorhap/mesh/surface.h"

namespace tensorhap::mesh {
namespace {

using Tet = std::array<std::uint32_t, 4>;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kEdges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};

std::string num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

// Gathers the lines of one kind of fault: names the first max_listed, counts the rest. Lines are built lazily so
// that a million inverted tets cost no strings.
class Lister {
 public:
  Lister(std::vector<std::string>& out, std::size_t max_listed, std::string what)
      : out_(out), max_(max_listed), what_(std::move(what)) {}
  Lister(const Lister&) = delete;
  Lister& operator=(const Lister&) = delete;
  ~Lister() { finish(); }

  template <class Make>
  void add(Make&& make) {
    if (count_++ < max_) out_.push_back(make());
  }
  std::size_t count() const { return count_; }
  void finish() {
    if (!finished_ && count_ > max_) out_.push_back("... and " + std::to_string(count_ - max_) + " more " + what_);
    finished_ = true;
  }

 private:
  std::vector<std::string>& out_;
  std::size_t max_;
  std::string what_;
  std::size_t count_ = 0;
  bool finished_ = false;
};

class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), std::uint32_t{0}); }
  std::uint32_t find(std::uint32_t x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];  // path halving
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<std::uint32_t> parent_;
};

bool in_range(const Tet& t, std::size_t n) {
  return std::all_of(t.begin(), t.end(), [n](std::uint32_t v) { return v < n; });
}

bool has_repeat(const Tet& t) {
  for (const auto& ed : kEdges)
    if (t[ed[0]] == t[ed[1]]) return true;
  return false;
}

double volume_of(const Mesh& m, const Tet& t) {
  const Eigen::Vector3d& p0 = m.nodes[t[0]];
  return (m.nodes[t[1]] - p0).dot((m.nodes[t[2]] - p0).cross(m.nodes[t[3]] - p0)) / 6.0;
}

double mean_edge_of(const Mesh& m, const Tet& t) {
  double s = 0;
  for (const auto& ed : kEdges) s += (m.nodes[t[ed[0]]] - m.nodes[t[ed[1]]]).norm();
  return s / 6.0;
}

// The one zero-volume rule shared by check_mesh and fix_orientation, so they never disagree on a tet.
bool is_zero_volume(double v, double mean_edge, const CheckOptions& opt) {
  return std::abs(v) < opt.zero_volume_rel * mean_edge * mean_edge * mean_edge;
}

std::string node_list(const Mesh& m, std::initializer_list<std::uint32_t> vs) {
  std::string s = "(";
  for (std::uint32_t v : vs) {
    if (s.size() > 1) s += ", ";
    s += m.node_name(v);
  }
  return s + ")";
}

struct FaceRec {
  std::array<std::uint32_t, 3> key;  // sorted node positions
  std::uint32_t tet;
  std::uint8_t local;
  auto operator<=>(const FaceRec&) const = default;
};

struct EdgeRec {
  std::uint32_t a, b;   // a < b
  std::uint32_t face;   // index into the boundary faces
  std::uint8_t ca, cb;  // corners of a and b in that face
  bool operator<(const EdgeRec& o) const { return std::tie(a, b, face) < std::tie(o.a, o.b, o.face); }
};

}  // namespace

double signed_volume(const Mesh& m, std::size_t e) {
  if (e >= m.tets.size() || !in_range(m.tets[e], m.nodes.size())) return kNaN;
  return volume_of(m, m.tets[e]);
}

CheckReport check_mesh(const Mesh& m, const CheckOptions& opt) {
  CheckReport r;
  const std::size_t n = m.num_nodes(), nt = m.num_tets();
  auto& err = r.errors;
  auto& warn = r.warnings;
  const std::size_t max_listed = opt.max_listed;

  if (nt == 0) err.push_back("the mesh has no elements (tetrahedra)");
  // Face and node records hold 32-bit positions; Mesh::tets already limits nodes to that.
  if (nt >= std::numeric_limits<std::uint32_t>::max()) {
    err.push_back("the mesh has " + std::to_string(nt) + " elements, more than this tool handles");
    return r;
  }
  auto sizes = [&](std::size_t got, std::size_t want, const char* what, const char* per) {
    if (got != 0 && got != want)
      err.push_back(std::string(what) + " has " + std::to_string(got) + " entries for " + std::to_string(want) + " " +
                    per);
  };
  sizes(m.node_ids.size(), n, "node_ids", "nodes");
  sizes(m.tet_ids.size(), nt, "tet_ids", "elements");
  sizes(m.tet_tags.size(), nt, "tet_tags", "elements");

  std::vector<char> finite(n, 1);
  {
    Lister l(err, max_listed, "nodes with non-finite coordinates");
    for (std::size_t i = 0; i < n; ++i)
      if (!m.nodes[i].allFinite()) {
        finite[i] = 0;
        l.add([&] { return m.node_name(i) + " has a non-finite coordinate"; });
      }
    r.nonfinite_nodes = l.count();
  }

  // Tets that fail on their indices drop out of everything after their own error.
  std::vector<char> usable(nt, 1);
  r.orphan.assign(n, true);
  {
    Lister l(err, max_listed, "elements referencing nodes out of range");
    for (std::size_t e = 0; e < nt; ++e) {
      const Tet& t = m.tets[e];
      for (std::uint32_t v : t)
        if (v < n) r.orphan[v] = false;
      if (in_range(t, n)) continue;
      usable[e] = 0;
      l.add([&] {
        const std::uint32_t bad = *std::find_if(t.begin(), t.end(), [n](std::uint32_t v) { return v >= n; });
        return m.tet_name(e) + " references node " + std::to_string(bad) + ", out of range (the mesh has " +
               std::to_string(n) + " nodes)";
      });
    }
    r.out_of_range = l.count();
  }
  std::size_t repeated = 0, duplicates = 0;
  {
    Lister l(err, max_listed, "elements with a repeated node");
    for (std::size_t e = 0; e < nt; ++e) {
      if (!usable[e] || !has_repeat(m.tets[e])) continue;
      usable[e] = 0;
      l.add([&] {
        Tet s = m.tets[e];
        std::sort(s.begin(), s.end());
        const std::uint32_t v = *std::adjacent_find(s.begin(), s.end());
        return m.tet_name(e) + " uses " + m.node_name(v) + " more than once";
      });
    }
    repeated = l.count();
  }
  {
    // Same node set: sort the sorted node quadruples; the lowest index of a run is kept, the others are errors.
    std::vector<std::pair<Tet, std::uint32_t>> keys;
    keys.reserve(nt);
    for (std::size_t e = 0; e < nt; ++e) {
      if (!usable[e]) continue;
      Tet s = m.tets[e];
      std::sort(s.begin(), s.end());
      keys.emplace_back(s, static_cast<std::uint32_t>(e));
    }
    std::sort(keys.begin(), keys.end());
    Lister l(err, max_listed, "duplicate elements");
    std::size_t first = 0;  // start of the current run of equal node sets
    for (std::size_t i = 1; i < keys.size(); ++i) {
      if (keys[i].first != keys[i - 1].first) {
        first = i;
        continue;
      }
      const std::uint32_t e = keys[i].second, e0 = keys[first].second;
      usable[e] = 0;
      l.add([&] { return m.tet_name(e) + " has the same nodes as " + m.tet_name(e0); });
    }
    duplicates = l.count();
  }
  r.duplicate_tets = repeated + duplicates;

  // Volumes and quality.
  {
    QualityStats& q = r.quality;
    // Own line lists, so each kind stays together and the inverted summary can go first: callers that show only
    // the first error then show the summary.
    std::vector<std::string> inv_lines, zero_lines;
    Lister inv(inv_lines, max_listed, "inverted elements");
    Lister zero(zero_lines, max_listed, "zero-volume elements");
    bool any_volume = false, any_shape = false;
    double aspect_sum = 0, vol_sum = 0, vol_comp = 0;
    std::size_t aspect_n = 0;
    const double sliver_rad = opt.sliver_dihedral_deg * std::numbers::pi / 180.0;
    for (std::size_t e = 0; e < nt; ++e) {
      if (!usable[e]) continue;
      const Tet& t = m.tets[e];
      if (!std::all_of(t.begin(), t.end(), [&](std::uint32_t v) { return finite[v] != 0; })) continue;
      Eigen::Vector3d p[4];
      for (int i = 0; i < 4; ++i) p[i] = m.nodes[t[i]];
      double len_min = std::numeric_limits<double>::infinity(), len_max = 0, len_sum = 0;
      for (const auto& ed : kEdges) {
        const double len = (p[ed[0]] - p[ed[1]]).norm();
        len_min = std::min(len_min, len);
        len_max = std::max(len_max, len);
        len_sum += len;
      }
      const double v = (p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0])) / 6.0;
      if (!any_volume) {
        q.min_volume = q.max_volume = v;
        q.min_edge = len_min;
        q.max_edge = len_max;
        any_volume = true;
      }
      q.min_volume = std::min(q.min_volume, v);
      q.max_volume = std::max(q.max_volume, v);
      // Neumaier summation: a million tiny volumes summed naively lose ~1e-11 relative, which would show in
      // the divergence-theorem cross-check against the surface.
      {
        const double sum = vol_sum + v;
        vol_comp += std::abs(vol_sum) >= std::abs(v) ? (vol_sum - sum) + v : (v - sum) + vol_sum;
        vol_sum = sum;
      }
      q.min_edge = std::min(q.min_edge, len_min);
      q.max_edge = std::max(q.max_edge, len_max);

      if (is_zero_volume(v, len_sum / 6.0, opt)) {
        zero.add([&] { return m.tet_name(e) + " has zero volume (signed volume " + num(v) + ")"; });
        continue;  // angles and aspect ratio mean nothing for a flat tet
      }
      if (v < 0) {
        inv.add([&] { return m.tet_name(e) + " is inverted (signed volume " + num(v) + ")"; });
      } else {
        ++r.positive;
      }

      // Face normals with the kTetFaces winding: all outward or, for an inverted tet, all inward; the angles
      // between them do not depend on which.
      Eigen::Vector3d nf[4];
      double area = 0;
      for (int k = 0; k < 4; ++k) {
        const auto& f = kTetFaces[k];
        nf[k] = (p[f[1]] - p[f[0]]).cross(p[f[2]] - p[f[0]]);
        area += 0.5 * nf[k].norm();
      }
      double dmin = std::numbers::pi, dmax = 0;
      for (int k = 0; k < 4; ++k)
        for (int l2 = k + 1; l2 < 4; ++l2) {
          // atan2 keeps small angles accurate where acos of a dot product would not.
          const double between = std::atan2(nf[k].cross(nf[l2]).norm(), nf[k].dot(nf[l2]));
          const double dihedral = std::numbers::pi - between;
          dmin = std::min(dmin, dihedral);
          dmax = std::max(dmax, dihedral);
        }
      const double inradius = 3.0 * std::abs(v) / area;
      const double aspect = len_max / (2.0 * std::sqrt(6.0) * inradius);
      if (!any_shape || dmin < q.min_dihedral_deg) {
        q.min_dihedral_deg = dmin;
        q.min_dihedral_element = e;
      }
      if (!any_shape || dmax > q.max_dihedral_deg) q.max_dihedral_deg = dmax;
      if (!any_shape || aspect > q.max_aspect_ratio) {
        q.max_aspect_ratio = aspect;
        q.max_aspect_element = e;
      }
      any_shape = true;
      aspect_sum += aspect;
      ++aspect_n;
      if (dmin < sliver_rad) ++q.slivers;
    }
    q.total_volume = vol_sum + vol_comp;
    q.min_dihedral_deg *= 180.0 / std::numbers::pi;
    q.max_dihedral_deg *= 180.0 / std::numbers::pi;
    if (aspect_n > 0) q.mean_aspect_ratio = aspect_sum / static_cast<double>(aspect_n);
    inv.finish();
    zero.finish();
    r.inverted = inv.count();
    r.zero_volume = zero.count();
    if (r.inverted > 0) {
      const std::string why = r.positive == 0 ? "all of them: the file uses the opposite vertex order"
                                              : "mixed orientation: " + std::to_string(r.positive) + " are positive";
      err.push_back(std::to_string(r.inverted) + " of " + std::to_string(nt) + " elements are inverted (" + why + ")");
    }
    err.insert(err.end(), inv_lines.begin(), inv_lines.end());
    err.insert(err.end(), zero_lines.begin(), zero_lines.end());
    if (q.slivers > 0)
      warn.push_back(std::to_string(q.slivers) + " sliver element" + (q.slivers == 1 ? "" : "s") +
                     " (min dihedral angle below " + num(opt.sliver_dihedral_deg) + " deg); worst " +
                     m.tet_name(q.min_dihedral_element) + " with " + num(q.min_dihedral_deg) + " deg");
  }

  {
    std::size_t k = 0;
    for (bool o : r.orphan) k += o;
    r.orphan_nodes = k;
    if (k > 0) {
      std::string s =
          std::to_string(k) + " orphan node" + (k == 1 ? "" : "s") + " (used by no element; left out of the model):";
      std::size_t listed = 0;
      for (std::size_t i = 0; i < n && listed < max_listed; ++i)
        if (r.orphan[i]) s += (listed++ ? ", " : " ") + m.node_name(i);
      if (k > listed) s += ", ... and " + std::to_string(k - listed) + " more";
      warn.push_back(std::move(s));
    }
  }

  // Faces: sorted node triples, so each face's tets sit side by side.
  std::vector<FaceRec> faces;
  {
    std::size_t used = 0;
    for (char u : usable) used += u;
    faces.reserve(4 * used);
  }
  for (std::size_t e = 0; e < nt; ++e) {
    if (!usable[e]) continue;
    const Tet& t = m.tets[e];
    for (std::uint8_t k = 0; k < 4; ++k) {
      std::array<std::uint32_t, 3> key{t[kTetFaces[k][0]], t[kTetFaces[k][1]], t[kTetFaces[k][2]]};
      std::sort(key.begin(), key.end());
      faces.push_back({key, static_cast<std::uint32_t>(e), k});
    }
  }
  std::sort(faces.begin(), faces.end());

  DisjointSets tet_sets(nt);
  std::vector<std::array<std::uint32_t, 3>> boundary;
  std::vector<std::uint32_t> boundary_tet;
  {
    Lister l(err, max_listed, "faces shared by more than two elements");
    for (std::size_t i = 0; i < faces.size();) {
      std::size_t j = i + 1;
      while (j < faces.size() && faces[j].key == faces[i].key) ++j;
      for (std::size_t k = i + 1; k < j; ++k) tet_sets.unite(faces[i].tet, faces[k].tet);
      if (j - i == 1) {
        boundary.push_back(faces[i].key);
        boundary_tet.push_back(faces[i].tet);
      } else if (j - i > 2) {
        l.add([&] {
          const auto& f = faces[i].key;
          std::string s = "non-manifold face " + node_list(m, {f[0], f[1], f[2]}) + " is shared by " +
                          std::to_string(j - i) + " elements:";
          for (std::size_t k = i; k < j && k - i < max_listed; ++k)
            s += (k > i ? ", " : " ") + m.tet_name(faces[k].tet);
          if (j - i > max_listed) s += ", ...";
          return s;
        });
      }
      i = j;
    }
    r.nonmanifold_faces = l.count();
  }
  r.boundary_faces = boundary.size();
  {
    std::vector<std::uint32_t> roots;
    for (std::size_t e = 0; e < nt; ++e)
      if (usable[e]) roots.push_back(tet_sets.find(static_cast<std::uint32_t>(e)));
    std::sort(roots.begin(), roots.end());
    r.bodies = static_cast<std::size_t>(std::unique(roots.begin(), roots.end()) - roots.begin());
  }
  faces = {};  // release before the edge pass: the face list is the largest allocation here

  // Boundary edges: each must be in exactly two boundary faces for a closed 2-manifold.
  const std::size_t nb = boundary.size();
  std::vector<EdgeRec> edges;
  edges.reserve(3 * nb);
  for (std::size_t f = 0; f < nb; ++f) {
    const auto& b = boundary[f];  // sorted, so b[0] < b[1] < b[2]
    const auto fi = static_cast<std::uint32_t>(f);
    edges.push_back({b[0], b[1], fi, 0, 1});
    edges.push_back({b[0], b[2], fi, 0, 2});
    edges.push_back({b[1], b[2], fi, 1, 2});
  }
  std::sort(edges.begin(), edges.end());
  DisjointSets face_sets(nb);
  DisjointSets corner_sets(3 * nb);  // (face, corner) pairs joined around a node across manifold edges
  {
    Lister open(err, max_listed, "open boundary edges");
    Lister nonmanifold(err, max_listed, "non-manifold boundary edges");
    for (std::size_t i = 0; i < edges.size();) {
      std::size_t j = i + 1;
      while (j < edges.size() && edges[j].a == edges[i].a && edges[j].b == edges[i].b) ++j;
      for (std::size_t k = i + 1; k < j; ++k) face_sets.unite(edges[i].face, edges[k].face);
      const EdgeRec& x = edges[i];
      if (j - i == 2) {
        const EdgeRec& y = edges[i + 1];
        corner_sets.unite(3 * x.face + x.ca, 3 * y.face + y.ca);
        corner_sets.unite(3 * x.face + x.cb, 3 * y.face + y.cb);
      } else if (j - i == 1) {
        open.add([&] {
          return "open boundary: edge " + node_list(m, {x.a, x.b}) + " is in only one boundary face (of " +
                 m.tet_name(boundary_tet[x.face]) + ")";
        });
      } else {
        nonmanifold.add([&] {
          return "non-manifold boundary edge " + node_list(m, {x.a, x.b}) + ": in " + std::to_string(j - i) +
                 " boundary faces";
        });
      }
      i = j;
    }
    r.nonmanifold_edges = open.count() + nonmanifold.count();
  }
  edges = {};

  {
    std::vector<std::uint32_t> roots(nb);
    for (std::size_t f = 0; f < nb; ++f) roots[f] = face_sets.find(static_cast<std::uint32_t>(f));
    std::sort(roots.begin(), roots.end());
    r.boundary_components = static_cast<std::size_t>(std::unique(roots.begin(), roots.end()) - roots.begin());
  }
  if (r.boundary_components > 1) {
    std::string s = "boundary has " + std::to_string(r.boundary_components) + " connected components (" +
                    std::to_string(r.bodies) + (r.bodies == 1 ? " body" : " separate bodies");
    if (r.boundary_components > r.bodies) {
      const std::size_t inner = r.boundary_components - r.bodies;
      s += "; " + std::to_string(inner) + (inner == 1 ? " cavity or inner shell" : " cavities or inner shells");
    }
    warn.push_back(s + ")");
  }

  // Pinched nodes: around a manifold boundary node the corners of its faces form one fan. Only meaningful when
  // every boundary edge is manifold; otherwise the edge errors already say it.
  if (r.nonmanifold_edges == 0 && r.nonmanifold_faces == 0 && nb > 0) {
    std::vector<std::pair<std::uint32_t, std::uint32_t>> node_fan;
    node_fan.reserve(3 * nb);
    for (std::size_t f = 0; f < nb; ++f)
      for (std::uint32_t c = 0; c < 3; ++c)
        node_fan.emplace_back(boundary[f][c], corner_sets.find(static_cast<std::uint32_t>(3 * f + c)));
    std::sort(node_fan.begin(), node_fan.end());
    node_fan.erase(std::unique(node_fan.begin(), node_fan.end()), node_fan.end());
    std::vector<std::uint32_t> pinched;
    for (std::size_t i = 1; i < node_fan.size(); ++i)
      if (node_fan[i].first == node_fan[i - 1].first && (pinched.empty() || pinched.back() != node_fan[i].first))
        pinched.push_back(node_fan[i].first);
    r.pinched_nodes = pinched.size();
    if (!pinched.empty()) {
      std::string s = "boundary is pinched at " + std::to_string(pinched.size()) + " node" +
                      (pinched.size() == 1 ? "" : "s") + " (separate parts of the surface touch only there):";
      for (std::size_t i = 0; i < pinched.size() && i < max_listed; ++i)
        s += (i ? ", " : " ") + m.node_name(pinched[i]);
      if (pinched.size() > max_listed) s += ", ... and " + std::to_string(pinched.size() - max_listed) + " more";
      warn.push_back(std::move(s));
    }
  }
  return r;
}

std::string OrientationFix::warning() const {
  if (!mixed()) return {};
  return "mixed orientation: " + std::to_string(flipped) + " of " + std::to_string(total) + " elements flipped";
}

OrientationFix fix_orientation_detailed(Mesh& m, const CheckOptions& opt) {
  OrientationFix r;
  r.total = m.num_tets();
  const std::size_t n = m.num_nodes();
  for (Tet& t : m.tets) {
    if (!in_range(t, n) || has_repeat(t)) {
      ++r.untouched;
      continue;
    }
    const double v = volume_of(m, t);
    if (!std::isfinite(v) || is_zero_volume(v, mean_edge_of(m, t), opt)) {
      ++r.untouched;
    } else if (v < 0) {
      std::swap(t[2], t[3]);
      ++r.flipped;
    } else {
      ++r.positive;
    }
  }
  return r;
}

std::size_t fix_orientation(Mesh& m, const CheckOptions& opt) { return fix_orientation_detailed(m, opt).flipped; }

}  // namespace tensorhap::mesh
