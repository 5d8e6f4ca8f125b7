#include "tensorhap/rt/contact.h"

#include <ccd/ccd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "dense.h"
#include "geometry.h"

namespace tensorhap::rt {
namespace {

using V3 = Eigen::Vector3d;
using M3 = Eigen::Matrix3d;
constexpr int kLd = kMaxRows;

struct Core {
  V3 a, b;  // the tool's core segment (a == b: sphere)
  double r;
  V3 d = V3::Zero();  // b - a
  double inv_dd = 0;  // 1 / |b - a|^2, 0 for a sphere
  /// Squared distance from x to the core segment (the hot test of the near-node loops: kept inline).
  double dist2(const V3& x) const noexcept {
    const V3 ax = x - a;
    const double t = std::clamp(ax.dot(d) * inv_dd, 0.0, 1.0);
    return (ax - t * d).squaredNorm();
  }
};

Core core_of(const ToolSpec& t, const ToolPose& p) noexcept {
  Core c{p.tip_m, p.tip_m, t.radius_m};
  if (t.shape == ToolShape::kCapsule) {
    c.b = p.tip_m + t.length_m * t.axis;
    c.d = c.b - c.a;
    c.inv_dd = 1 / c.d.squaredNorm();
  }
  return c;
}

// Where the tool surface is relative to surface point x with outward organ normal `out`: `n` is the direction the
// tool pushes the organ (from the core towards x; -out when the core has passed x's tangent plane), `depth` how far
// x is inside the tool along n (> 0: inside), q the closest core point.
void probe(const Core& c, const V3& x, const V3& out, V3* n, double* depth, V3* q) noexcept {
  *q = detail::closest_on_segment(c.a, c.b, x);
  const V3 d = x - *q;
  const double dist = d.norm();
  if (dist > 1e-9 * c.r && d.dot(out) < 0) {
    *n = d / dist;
    *depth = c.r - dist;
  } else {
    *n = -out;
    *depth = c.r + d.dot(out);
  }
}

// libccd support functions: a capsule (sphere when a == b) and a triangle.
struct CcdCapsule {
  V3 a, b;
  double r;
};
struct CcdTriangle {
  V3 v[3];
};
void support_capsule(const void* obj, const ccd_vec3_t* dir, ccd_vec3_t* out) {
  const auto* c = static_cast<const CcdCapsule*>(obj);
  const V3 d(dir->v[0], dir->v[1], dir->v[2]);
  const double len = d.norm();
  const V3 u = len > 0 ? V3(d / len) : V3::UnitZ();
  const V3 p = (c->b - c->a).dot(u) > 0 ? c->b : c->a;
  const V3 s = p + c->r * u;
  ccdVec3Set(out, s.x(), s.y(), s.z());
}
void support_triangle(const void* obj, const ccd_vec3_t* dir, ccd_vec3_t* out) {
  const auto* t = static_cast<const CcdTriangle*>(obj);
  const V3 d(dir->v[0], dir->v[1], dir->v[2]);
  int best = 0;
  for (int i = 1; i < 3; ++i)
    if (t->v[i].dot(d) > t->v[best].dot(d)) best = i;
  ccdVec3Set(out, t->v[best].x(), t->v[best].y(), t->v[best].z());
}
void center_capsule(const void* obj, ccd_vec3_t* out) {
  const auto* c = static_cast<const CcdCapsule*>(obj);
  const V3 m = 0.5 * (c->a + c->b);
  ccdVec3Set(out, m.x(), m.y(), m.z());
}
void center_triangle(const void* obj, ccd_vec3_t* out) {
  const auto* t = static_cast<const CcdTriangle*>(obj);
  const V3 m = (t->v[0] + t->v[1] + t->v[2]) / 3;
  ccdVec3Set(out, m.x(), m.y(), m.z());
}

// The narrow phase: does the tool intersect the (deformed) triangle? libccd's MPR, which works for any convex
// tool; the closest point it then needs is computed exactly by detail::closest_segment_triangle.
bool intersects(const Core& c, const V3* tri) noexcept {
  ccd_t ccd;
  CCD_INIT(&ccd);
  ccd.support1 = support_capsule;
  ccd.support2 = support_triangle;
  ccd.center1 = center_capsule;
  ccd.center2 = center_triangle;
  ccd.max_iterations = 100;
  ccd.mpr_tolerance = 1e-12 * c.r;
  const CcdCapsule cap{c.a, c.b, c.r};
  const CcdTriangle t{{tri[0], tri[1], tri[2]}};
  return ccdMPRIntersect(&cap, &t, &ccd) != 0;
}

double* cache_at(ContactState* s, int a, int b) noexcept {
  return s->cache.data() + 9 * (static_cast<std::size_t>(a) * kMaxSlots + static_cast<std::size_t>(b));
}
const double* cache_at(const ContactState& s, int a, int b) noexcept {
  return s.cache.data() + 9 * (static_cast<std::size_t>(a) * kMaxSlots + static_cast<std::size_t>(b));
}

}  // namespace

void ContactConfig::validate() const {
  auto bad = [](const std::string& what) { throw std::invalid_argument("contact." + what); };
  if (!(mu >= 0) || !std::isfinite(mu)) bad("mu must be finite and >= 0, got " + std::to_string(mu));
  if (max_points < 1 || max_points > kMaxPoints)
    bad("max_points must be in 1.." + std::to_string(kMaxPoints) + ", got " + std::to_string(max_points));
  if (max_iterations < 1 || max_iterations > 100)
    bad("max_iterations must be in 1..100, got " + std::to_string(max_iterations));
  if (!(regularization >= 0 && regularization < 1e-2))
    bad("regularization must be in [0, 1e-2), got " + std::to_string(regularization));
}

ContactState::ContactState(const ContactModel& model)
    : slot_index(static_cast<std::size_t>(kMaxSlots) * model.num_stored(), -1),
      cache(9 * static_cast<std::size_t>(kMaxSlots) * kMaxSlots, 0.0),
      w_mat(static_cast<std::size_t>(kMaxRows) * kMaxRows, 0.0),
      rhs(kMaxRows, 0.0),
      lambda(kMaxRows, 0.0),
      piv(kMaxRows, 0),
      node_qmark(model.num_stored(), 0u),
      node_mark(model.num_stored(), 0),
      node_near(model.num_stored(), -1),
      node_point(model.num_stored(), -1),
      node_hint_stamp(model.num_stored(), 0u),
      node_u(model.num_stored(), Eigen::Vector3d::Zero()) {
  for (auto& f : slot_force_last) f.setZero();
  slot_indexed.fill(-1);
  query_radius.fill(-1.0);
  last_tip.fill(Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
}

ContactSolver::ContactSolver(const ContactModel& model, const ContactConfig& config, std::span<const ToolSpec> tools)
    : model_(model), config_(config) {
  config_.validate();
  if (tools.empty() || tools.size() > static_cast<std::size_t>(kMaxTools))
    throw std::invalid_argument("contact: between 1 and " + std::to_string(kMaxTools) + " tools, got " +
                                std::to_string(tools.size()));
  for (std::size_t i = 0; i < tools.size(); ++i) {
    const ToolSpec& t = tools[i];
    const std::string where = "tool " + std::to_string(i) + ": ";
    if (!(t.radius_m > 0) || !std::isfinite(t.radius_m))
      throw std::invalid_argument(where + "radius_m must be finite and > 0, got " + std::to_string(t.radius_m));
    if (t.shape == ToolShape::kCapsule) {
      if (!(t.length_m > 0) || !std::isfinite(t.length_m))
        throw std::invalid_argument(where + "capsule length_m must be finite and > 0, got " +
                                    std::to_string(t.length_m));
      if (!(std::fabs(t.axis.norm() - 1) < 1e-6))
        throw std::invalid_argument(where + "capsule axis must be a unit vector");
    }
    tools_[i] = t;
  }
  num_tools_ = static_cast<int>(tools.size());
}

void ContactSolver::reset(ContactState* s) noexcept {
  for (int p = 0; p < s->num_points; ++p) {
    const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
    if (!pt.tip && pt.num_nodes == 1) s->node_point[pt.node[0]] = -1;
  }
  s->num_points = 0;
  for (auto& sl : s->slots) sl.refs = 0;
  s->query_radius.fill(-1.0);
  for (auto& n : s->num_near_tri) n = 0;
  for (auto& n : s->num_tool_nodes) n = 0;
  s->tip_memo.fill(false);
  s->u_valid = false;
  s->hint_floor = s->stamp;
  s->fact_points = 0;
  s->fact_symmetric = false;
  for (auto& t : s->tools) t = ToolResult{};
  s->status = kContactOk;
}

Eigen::Vector3d ContactSolver::displacement(const ContactState& s, std::uint32_t k) const noexcept {
  // Node forces per slot, then u_k = sum_slot C(k, slot) f_slot.
  V3 u = V3::Zero();
  for (int p = 0; p < s.num_points; ++p) {
    const ContactPoint& pt = s.points[static_cast<std::size_t>(p)];
    for (int i = 0; i < pt.num_nodes; ++i) {
      M3 c;
      const auto cand = static_cast<std::uint32_t>(model_.candidate(pt.node[i]));
      if (model_.block(k, cand, &c)) u += c * (pt.w[i] * pt.force_N);
    }
  }
  return u;
}

namespace {

// The per-tick algorithm, with the solver's pieces as members so that they share the state without a long
// argument list. Lives on the stack for one step() (a handful of pointers).
class Step {
 public:
  Step(const ContactModel& m, const ContactConfig& cfg, const std::array<ToolSpec, kMaxTools>& tools, int num_tools,
       std::span<const ToolPose> poses, ContactState* s)
      : m_(m),
        cfg_(cfg),
        tools_(tools),
        nt_(std::min<int>(num_tools, static_cast<int>(poses.size()))),
        poses_(poses),
        s_(s) {}

  void run() noexcept {
    s_->status = kContactOk;
    s_->min_pivot_ratio = 1;
    keep_points_ = std::min(s_->fact_points, s_->num_points);
    factored_symmetric_ = s_->fact_symmetric;
    eps_ = s_->fact_eps;
    for (int t = 0; t < kMaxTools; ++t) cores_[t] = t < nt_ ? core_of(tools_[t], poses_[t]) : Core{};
    drop_inactive_tools();
    gather_near();
    eval_near_from_last();
    if (cfg_.tip_points) {
      const int before = s_->num_near_nodes;
      for (int t = 0; t < nt_; ++t)
        if (poses_[static_cast<std::size_t>(t)].active) update_tip(t);
      eval_near(before);  // the nodes new tip points brought in
    }
    // The active set, by single least-index flips after a first batch of additions (Murty's principal pivoting:
    // for the symmetric positive definite systems of the sticky and frictionless laws it cannot cycle, which the
    // greedy "drop the most pulling point" rule can, between near-duplicate constraints).
    int it = 0;
    bool converged = false;
    add_points(/*all=*/true);
    for (; it < cfg_.max_iterations; ++it) {
      if (!solve_points()) break;
      eval_near();
      if (flip_least_violation()) continue;
      if (cfg_.law == ContactLaw::kCoulomb && start_slipping()) continue;
      converged = true;
      break;
    }
    if (!converged) s_->status |= kNotConverged;
    s_->iterations = it;
    finish();
    s_->fact_points = keep_points_;
    s_->fact_symmetric = factored_symmetric_;
    s_->fact_eps = eps_;
  }

 private:
  // ---- points and slots
  int alloc_slot(std::uint32_t node) noexcept {
    const auto cand = static_cast<std::uint32_t>(m_.candidate(node));
    int free_slot = -1;
    for (int a = 0; a < kMaxSlots; ++a) {
      auto& sl = s_->slots[static_cast<std::size_t>(a)];
      if (sl.refs > 0 && sl.node == node) return ++sl.refs, a;
      if (sl.refs == 0 && (free_slot < 0 || s_->slot_indexed[static_cast<std::size_t>(a)] == cand)) free_slot = a;
    }
    if (free_slot < 0) return -1;
    auto& sl = s_->slots[static_cast<std::size_t>(free_slot)];
    sl.node = node;
    sl.candidate = cand;
    sl.refs = 1;
    index_slot(free_slot, cand);
    // Compliance between the new node and every node in use: C(a, b) = C_{node a, candidate b}; the transpose
    // gives C(b, a) exactly, so the system stays symmetric whatever the bank's rounding.
    const bank::Candidate& cd = m_.bank().candidates()[sl.candidate];
    std::copy(cd.c_nn, cd.c_nn + 9, cache_at(s_, free_slot, free_slot));
    for (int b = 0; b < kMaxSlots; ++b) {
      const auto& other = s_->slots[static_cast<std::size_t>(b)];
      if (b == free_slot || other.refs == 0) continue;
      M3 c;
      slot_block(b, node, &c);
      double* ab = cache_at(s_, free_slot, b);
      double* ba = cache_at(s_, b, free_slot);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) ab[3 * i + j] = c(i, j), ba[3 * j + i] = c(i, j);
    }
    return free_slot;
  }

  // Points slot a's block index at candidate c's blocks (clearing the previous candidate's entries first).
  void index_slot(int a, std::uint32_t c) noexcept {
    std::int64_t& have = s_->slot_indexed[static_cast<std::size_t>(a)];
    if (have == static_cast<std::int64_t>(c)) return;
    std::int32_t* idx = s_->slot_index.data() + static_cast<std::size_t>(a) * m_.num_stored();
    const auto bn = m_.bank().block_node();
    if (have >= 0) {
      const bank::Candidate& old = m_.bank().candidates()[static_cast<std::size_t>(have)];
      for (std::uint64_t b = old.first_block; b < old.first_block + old.num_blocks; ++b) idx[bn[b]] = -1;
    }
    const bank::Candidate& cd = m_.bank().candidates()[c];
    for (std::uint64_t b = cd.first_block; b < cd.first_block + cd.num_blocks; ++b)
      idx[bn[b]] = static_cast<std::int32_t>(b);
    have = c;
  }

  // C(k, slot a's candidate) into out; false (and zero) when pruned. O(1).
  bool slot_block(int a, std::uint32_t k, M3* out) const noexcept {
    const std::int32_t b = s_->slot_index[static_cast<std::size_t>(a) * m_.num_stored() + k];
    if (b < 0) {
      out->setZero();
      return false;
    }
    double m[9];
    m_.bank().block(static_cast<std::uint64_t>(b), m);
    *out = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(m);
    return true;
  }

  void release_point(int p) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    for (int i = 0; i < pt.num_nodes; ++i)
      if (pt.slot[i] >= 0) --s_->slots[static_cast<std::size_t>(pt.slot[i])].refs;
    if (!pt.tip) s_->node_point[pt.node[0]] = -1;
    // The points after p move down one, in order: the rows (and the factor rows) of the points before p stay valid.
    const int n = --s_->num_points;
    for (int q = p; q < n; ++q) {
      ContactPoint& moved = s_->points[static_cast<std::size_t>(q)];
      moved = s_->points[static_cast<std::size_t>(q + 1)];
      if (!moved.tip) s_->node_point[moved.node[0]] = q;
    }
    keep_points_ = std::min(keep_points_, p);
  }

  // Adds a point; false when the cap or the slots bind.
  bool add_point(const ContactPoint& proto) noexcept {
    if (s_->num_points >= cfg_.max_points) return s_->status |= kCapReached, false;
    ContactPoint pt = proto;
    for (int i = 0; i < pt.num_nodes; ++i) {
      pt.slot[i] = static_cast<std::int16_t>(alloc_slot(pt.node[i]));
      if (pt.slot[i] < 0) {
        for (int j = 0; j < i; ++j) --s_->slots[static_cast<std::size_t>(pt.slot[j])].refs;
        s_->status |= kCapReached;
        return false;
      }
    }
    const int p = s_->num_points++;
    s_->points[static_cast<std::size_t>(p)] = pt;
    if (!pt.tip) s_->node_point[pt.node[0]] = p;
    return true;
  }

  // A tool lifted off: its points go, and the surface springs back by more than the filter's per-tick margin, so
  // the positions evaluated before are not used to skip nodes this tick.
  void drop_inactive_tools() noexcept {
    for (int p = s_->num_points - 1; p >= 0; --p) {
      const int t = s_->points[static_cast<std::size_t>(p)].tool;
      if (t >= nt_ || !poses_[static_cast<std::size_t>(t)].active) {
        release_point(p);
        s_->hint_floor = s_->stamp;
      }
    }
  }

  // ---- geometry
  // This tick's near nodes: every point's nodes, then per tool the touchable nodes of the triangles near it (rest
  // positions, the search widened by how far the surface has moved) that could be inside it.
  void gather_near() noexcept {
    ++s_->stamp;
    if (s_->stamp == 0) {  // wrapped: clear the marks once every 2^32 ticks
      std::fill(s_->node_mark.begin(), s_->node_mark.end(), 0u);
      std::fill(s_->node_hint_stamp.begin(), s_->node_hint_stamp.end(), 0u);
      s_->stamp = 1;
      s_->hint_floor = 0;
    }
    s_->num_near_nodes = 0;
    // Nodes of existing points first, whatever the search finds (a sticky point can be dragged far): there are at
    // most kMaxSlots of them, so they always fit, and every point's node has a displacement below.
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      for (int i = 0; i < pt.num_nodes; ++i) mark_near(pt.node[i]);
    }
    double moved = 0;
    for (int p = 0; p < s_->num_points; ++p)
      moved = std::max(moved, s_->points[static_cast<std::size_t>(p)].disp_m.norm());
    for (int t = 0; t < nt_; ++t) {
      const auto ti = static_cast<std::size_t>(t);
      s_->num_tool_eval[ti] = 0;
      if (!poses_[ti].active) {
        s_->num_near_tri[ti] = 0;
        s_->num_tool_nodes[ti] = 0;
        s_->query_radius[ti] = -1;
        continue;
      }
      const Core& c = cores_[t];
      // The surface near the tool is displaced by up to about the points' largest displacement, and the tool moved
      // since the last tick: widen the search around the rest geometry by both.
      const V3& last = s_->last_tip[ti];
      const double travel = last.allFinite() ? (c.a - last).norm() : 0.0;
      s_->last_tip[ti] = c.a;
      const double radius = c.r * 1.02 + 1.25 * moved + 1e-4 * m_.length_scale_m();
      // Reuse the last query while this tick's capsule lies inside it (a "Verlet list"); otherwise query again
      // with a skin of half a radius (at most 1 mm) so that the next ticks can reuse it.
      double& qr = s_->query_radius[ti];
      const double drift = std::max((c.a - s_->query_a[ti]).norm(), (c.b - s_->query_b[ti]).norm());
      if (!(qr >= 0 && drift + radius <= qr)) query(t, radius + std::min(0.5 * c.r, 1e-3));
      // Only touchable nodes that could be inside the tool need their displacement: those whose last evaluated
      // position is within the radius plus the tool's travel and a margin, and, for a node not evaluated last tick,
      // whose rest position is within the radius plus the search's conservative bound on how far it has moved.
      const double unknown = 1.25 * moved + travel + 1e-4 * m_.length_scale_m();
      const std::uint32_t* nodes = s_->tool_node.data() + ti * kMaxNearNodes;
      std::int32_t* eval = s_->tool_eval.data() + ti * kMaxNearNodes;
      int ne = 0;
      const int nn = s_->num_tool_nodes[ti];
      for (int i = 0; i < nn; ++i) {
        const std::uint32_t v = nodes[i];
        // Evaluated last tick: where it was then (rest + u), within a margin for how far it can have moved since.
        // Otherwise its rest position, within the search's conservative bound. (Older positions with a margin per
        // tick were tried: NearNodeFilterMissesNoNodeInside found nodes inside a Coulomb tool that they skipped.)
        const bool fresh = evaluated_last_tick(v) && s_->node_hint_stamp[v] > s_->hint_floor;
        const double reach = c.r + (fresh ? 2 * travel + 0.05 * c.r : unknown);
        if (c.dist2(fresh ? V3(m_.rest(v) + s_->node_u[v]) : m_.rest(v)) >= reach * reach) continue;
        const int e = mark_near(v);
        if (e >= 0) eval[ne++] = e;
      }
      s_->num_tool_eval[ti] = ne;
    }
  }

  // Node k's displacement was evaluated at the end of the last tick (node_u[k] holds it).
  bool evaluated_last_tick(std::uint32_t k) const noexcept { return s_->node_hint_stamp[k] == s_->stamp - 1; }

  // A new broad-phase query for tool t with radius qr: its triangles, and their touchable nodes, each once.
  void query(int t, double qr) noexcept {
    const auto ti = static_cast<std::size_t>(t);
    const Core& c = cores_[t];
    s_->query_radius[ti] = qr;
    s_->query_a[ti] = c.a;
    s_->query_b[ti] = c.b;
    std::span<std::uint32_t> out(s_->tool_tri.data() + ti * kMaxNearTriangles, kMaxNearTriangles);
    std::size_t n = m_.triangles_near(c.a, c.b, qr, out);
    if (n > out.size()) {
      s_->status |= kNearTruncated;
      n = out.size();
      s_->query_radius[ti] = -1;  // truncated: never reuse it
    }
    s_->num_near_tri[ti] = static_cast<int>(n);
    if (++s_->qstamp == 0) {
      std::fill(s_->node_qmark.begin(), s_->node_qmark.end(), 0u);
      s_->qstamp = 1;
    }
    std::uint32_t* nodes = s_->tool_node.data() + ti * kMaxNearNodes;
    int nn = 0;
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t v : m_.triangle(out[i]).v) {
        if (s_->node_qmark[v] == s_->qstamp || m_.candidate(v) < 0) continue;
        s_->node_qmark[v] = s_->qstamp;
        if (nn >= kMaxNearNodes) {
          s_->status |= kNearTruncated;
          s_->query_radius[ti] = -1;
          break;
        }
        nodes[nn++] = v;
      }
    s_->num_tool_nodes[ti] = nn;
  }

  // Index of node v in this tick's near list, adding it; -1 when the list is full.
  int mark_near(std::uint32_t v) noexcept {
    if (s_->node_mark[v] == s_->stamp) return s_->node_near[v];
    if (s_->num_near_nodes >= kMaxNearNodes) {
      s_->status |= kNearTruncated;
      return -1;
    }
    s_->node_mark[v] = s_->stamp;
    s_->node_near[v] = s_->num_near_nodes;
    s_->near_node[static_cast<std::size_t>(s_->num_near_nodes)] = v;
    return s_->num_near_nodes++;
  }
  // u of every near node under the current point forces (from near index `first` on: the others keep theirs).
  void eval_near(int first = 0) noexcept {
    slot_forces();
    full_eval_ = first == 0;
    const int nn = s_->num_near_nodes;
    for (int i = first; i < nn; ++i) s_->near_disp[static_cast<std::size_t>(i)].setZero();
    accumulate(first, nn - first, nullptr, slot_force_, /*only_fresh=*/false);
  }

  // The tick's first evaluation, incrementally: a node evaluated at the end of the last tick starts from its u
  // then and adds C * (change of each slot's force) -- only the slots whose force changed (a moving tip's, a released
  // point's), not all of them; the others are summed in full. Exact: the same sums, regrouped.
  void eval_near_from_last() noexcept {
    if (!s_->u_valid) return eval_near();
    slot_forces();
    V3 delta[kMaxSlots];
    for (int a = 0; a < kMaxSlots; ++a) {
      const auto ai = static_cast<std::size_t>(a);
      delta[a] = slot_force_[a] - s_->slot_force_last[ai];
      // A slot whose node changed since cannot be regrouped (its block index row is the new node's).
      if (delta[a].squaredNorm() != 0 && s_->slots[ai].node != s_->slot_node_last[ai]) return eval_near();
    }
    full_eval_ = true;
    const int nn = s_->num_near_nodes;
    int stale = 0;
    for (int i = 0; i < nn; ++i) {
      const std::uint32_t k = s_->near_node[static_cast<std::size_t>(i)];
      if (evaluated_last_tick(k)) {
        s_->near_disp[static_cast<std::size_t>(i)] = s_->node_u[k];
      } else {
        s_->near_disp[static_cast<std::size_t>(i)].setZero();
        stale_[stale++] = i;
      }
    }
    accumulate(0, nn, nullptr, delta, /*only_fresh=*/true);
    accumulate(0, stale, stale_, slot_force_, /*only_fresh=*/false);
  }

  void slot_forces() noexcept {
    for (int a = 0; a < kMaxSlots; ++a) slot_force_[a].setZero();
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      for (int i = 0; i < pt.num_nodes; ++i) slot_force_[pt.slot[i]] += pt.w[i] * pt.force_N;
    }
  }

  // near_disp[i] += sum over slots of C(near_node[i], slot) f_slot, for i = list[j] (list null: i = first + j),
  // j < n, over the slots with a nonzero f; only_fresh: only nodes evaluated last tick.
  void accumulate(int first, int n, const int* list, const V3* f, bool only_fresh) noexcept {
    if (n <= 0) return;
    if (m_.bank().precision() == bank::Precision::kFloat32)
      accumulate_near(m_.bank().blocks_f32().data(), first, n, list, f, only_fresh);
    else
      accumulate_near(m_.bank().blocks_f64().data(), first, n, list, f, only_fresh);
  }

  // Reads the bank's blocks in place, node major: each node's u is summed in registers over the slots that carry
  // a force, and a pruned block reads a zero block instead of branching (two thirds of the blocks are pruned, so a
  // branch would mispredict). The slot's own node uses the float64 C_nn the solve used.
  template <typename T>
  void accumulate_near(const T* blocks, int first, int n, const int* list, const V3* force, bool only_fresh) noexcept {
    static constexpr T kZero[9] = {};
    const std::size_t ns = m_.num_stored();
    int na = 0;
    int slot[kMaxSlots];
    const std::int32_t* idx[kMaxSlots];
    for (int a = 0; a < kMaxSlots; ++a) {
      if (force[a].squaredNorm() == 0) continue;
      slot[na] = a;
      idx[na++] = s_->slot_index.data() + static_cast<std::size_t>(a) * ns;
    }
    if (na == 0) return;
    for (int j = 0; j < n; ++j) {
      const int i = list ? list[j] : first + j;
      const std::uint32_t k = s_->near_node[static_cast<std::size_t>(i)];
      if (only_fresh && !evaluated_last_tick(k)) continue;
      double u0 = 0, u1 = 0, u2 = 0;
      for (int q = 0; q < na; ++q) {
        const int a = slot[q];
        const V3& f = force[a];
        if (k == s_->slots[static_cast<std::size_t>(a)].node) {
          const V3 c = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(cache_at(*s_, a, a)) * f;
          u0 += c.x(), u1 += c.y(), u2 += c.z();
          continue;
        }
        const std::int32_t b = idx[q][k];
        const T* m = b >= 0 ? blocks + 9 * static_cast<std::size_t>(b) : kZero;
        const double f0 = f.x(), f1 = f.y(), f2 = f.z();
        u0 += static_cast<double>(m[0]) * f0 + static_cast<double>(m[1]) * f1 + static_cast<double>(m[2]) * f2;
        u1 += static_cast<double>(m[3]) * f0 + static_cast<double>(m[4]) * f1 + static_cast<double>(m[5]) * f2;
        u2 += static_cast<double>(m[6]) * f0 + static_cast<double>(m[7]) * f1 + static_cast<double>(m[8]) * f2;
      }
      s_->near_disp[static_cast<std::size_t>(i)] += V3(u0, u1, u2);
    }
  }

  V3 deformed(std::uint32_t k) const noexcept {
    return m_.rest(k) + s_->near_disp[static_cast<std::size_t>(s_->node_near[k])];
  }

  // Touchable near nodes inside a tool that are not points yet. all: adds every one of them (the first batch);
  // otherwise only reports the lowest node index (UINT32_MAX: none) and its tool, for the least-index rule.
  std::uint32_t add_points(bool all, int* tool_out = nullptr) noexcept {
    std::uint32_t lowest = UINT32_MAX;
    for (int t = 0; t < nt_; ++t) {
      const auto ti = static_cast<std::size_t>(t);
      if (!poses_[ti].active) continue;
      const Core& c = cores_[t];
      const double inside2 = c.r * c.r * (1 - 2e-9);
      const std::int32_t* eval = s_->tool_eval.data() + ti * kMaxNearNodes;
      const int ne = s_->num_tool_eval[ti];
      for (int j = 0; j < ne; ++j) {
        const auto e = static_cast<std::size_t>(eval[j]);
        const std::uint32_t v = s_->near_node[e];
        if (s_->node_point[v] >= 0 || (!all && v >= lowest)) continue;
        if (c.dist2(m_.rest(v) + s_->near_disp[e]) >= inside2) continue;
        if (!all) {
          lowest = v;
          if (tool_out) *tool_out = t;
          continue;
        }
        add_node_point(t, v);
      }
    }
    return lowest;
  }

  bool add_node_point(int t, std::uint32_t v) noexcept {
    const Core& c = cores_[t];
    V3 n, q;
    double depth;
    probe(c, deformed(v), m_.normal(v), &n, &depth, &q);
    ContactPoint pt;
    pt.tool = static_cast<std::int8_t>(t);
    pt.num_nodes = 1;
    pt.node[0] = v;
    pt.w[0] = 1;
    pt.normal = n;
    pt.anchor = (q + c.r * n) - c.a;
    return add_point(pt);
  }

  // One least-index flip: the violation with the lowest key (node points and free nodes by node index, tip points
  // after every node) is removed (a pulling point) or added (a free node inside a tool). False when none.
  bool flip_least_violation() noexcept {
    double fmax = 0;
    for (int p = 0; p < s_->num_points; ++p)
      fmax = std::max(fmax, s_->points[static_cast<std::size_t>(p)].force_N.norm());
    const double tol = 1e-9 * fmax;
    std::uint64_t best = UINT64_MAX;
    int remove = -1;
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      if (pt.force_N.dot(pt.normal) >= -tol) continue;
      const std::uint64_t key = pt.tip ? m_.num_stored() + static_cast<std::uint64_t>(pt.tool) : pt.node[0];
      if (key < best) best = key, remove = p;
    }
    int tool = -1;
    const std::uint32_t add = add_points(false, &tool);
    if (add != UINT32_MAX && add < best) return add_node_point(tool, add);
    if (remove < 0) return false;
    release_point(remove);
    return true;
  }

  int tip_of(int t) const noexcept {
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      if (pt.tip && pt.tool == t) return p;
    }
    return -1;
  }

  // The rest-surface triangle closest to tool t's core among those it intersects, with the closest point's weights;
  // -1 when none. Exact segment-triangle distances pick it (d^2 < r^2 is the intersection test of a sphere or a
  // capsule); libccd's MPR confirms the winner, and a triangle it rejects is passed over (a tie at the rim).
  int closest_touched(int t, const std::uint32_t* tris, int ntri, double best_w[3]) const noexcept {
    const Core& c = cores_[t];
    int rejected[4] = {-1, -1, -1, -1};
    for (int round = 0; round < 4; ++round) {
      double best = c.r * c.r;
      int best_tri = -1;
      for (int i = 0; i < ntri; ++i) {
        const int ti = static_cast<int>(tris[i]);
        // Cull by the triangle's bounding sphere first: the exact closest points cost several times more.
        const double reach = std::sqrt(best) + m_.triangle_radius(tris[i]);
        if (c.dist2(m_.triangle_center(tris[i])) >= reach * reach) continue;
        if (std::find(rejected, rejected + round, ti) != rejected + round) continue;
        const bank::Triangle& tr = m_.triangle(tris[i]);
        const V3 x[3] = {m_.rest(tr.v[0]), m_.rest(tr.v[1]), m_.rest(tr.v[2])};
        V3 q;
        double w[3];
        const double d2 = detail::closest_segment_triangle(c.a, c.b, x, &q, w);
        if (d2 >= best) continue;
        best = d2, best_tri = ti;
        std::copy(w, w + 3, best_w);
      }
      if (best_tri < 0) return -1;
      const bank::Triangle& tr = m_.triangle(static_cast<std::uint32_t>(best_tri));
      const V3 x[3] = {m_.rest(tr.v[0]), m_.rest(tr.v[1]), m_.rest(tr.v[2])};
      if (intersects(c, x)) return best_tri;
      rejected[round] = best_tri;
    }
    return -1;
  }

  // The tool's tip point: the closest point of the rest surface to the tool's core, over the triangles that the
  // narrow phase says intersect the tool. On the rest surface it depends on the tool pose only, so it moves
  // continuously with the tool (across edges the weights agree) and cannot feed back on the deformation it causes.
  // Near a vertex it duplicates that vertex's node point; the regularized solve splits the force between the two
  // and the active set drops whichever would pull.
  void update_tip(int t) noexcept {
    const auto ti = static_cast<std::size_t>(t);
    const Core& c = cores_[t];
    const std::uint32_t* tris = s_->tool_tri.data() + ti * kMaxNearTriangles;
    const int ntri = s_->num_near_tri[ti];
    const int existing = tip_of(t);
    const bool sticky = cfg_.law != ContactLaw::kFrictionless;
    // The touched material point stays the same while it sticks. A Coulomb tip that slipped last tick moves on to
    // the material point that is now under the tool: the one whose rest position is the tool's deepest point
    // minus the displacement there (not the rest-closest point, which the friction has dragged ahead).
    const bool slid = existing >= 0 && s_->points[static_cast<std::size_t>(existing)].slid;
    if (existing >= 0 && sticky && !slid) return;
    int best_tri = -1;
    double best_w[3] = {0, 0, 0};
    if (s_->tip_memo[ti] && s_->tip_a[ti] == c.a && s_->tip_b[ti] == c.b) {  // same pose: same rest triangle
      best_tri = s_->tip_tri[ti];
      std::copy(s_->tip_w[ti].begin(), s_->tip_w[ti].end(), best_w);
    } else {
      best_tri = closest_touched(t, tris, ntri, best_w);
      s_->tip_memo[ti] = true;
      s_->tip_a[ti] = c.a;
      s_->tip_b[ti] = c.b;
      s_->tip_tri[ti] = best_tri;
      std::copy(best_w, best_w + 3, s_->tip_w[ti].begin());
    }
    V3 deepest = V3::Zero();
    if (slid && best_tri >= 0) {
      const bank::Triangle& tr0 = m_.triangle(static_cast<std::uint32_t>(best_tri));
      V3 x0 = V3::Zero();
      for (int i = 0; i < 3; ++i) x0 += best_w[i] * m_.rest(tr0.v[i]);
      V3 n0, q0;
      double depth0;
      probe(c, x0, m_.triangle_normal(static_cast<std::uint32_t>(best_tri)), &n0, &depth0, &q0);
      deepest = q0 + c.r * n0;
      const V3 z = deepest - s_->points[static_cast<std::size_t>(existing)].disp_m;
      double bz = std::numeric_limits<double>::infinity();
      for (int i = 0; i < ntri; ++i) {
        const bank::Triangle& tr = m_.triangle(tris[i]);
        const V3 x[3] = {m_.rest(tr.v[0]), m_.rest(tr.v[1]), m_.rest(tr.v[2])};
        V3 q;
        double w[3];
        const double d2 = detail::closest_segment_triangle(z, z, x, &q, w);
        if (d2 >= bz) continue;
        bz = d2, best_tri = static_cast<int>(tris[i]);
        std::copy(w, w + 3, best_w);
      }
    }
    bool keep = best_tri >= 0;
    const bank::Triangle* tr = keep ? &m_.triangle(static_cast<std::uint32_t>(best_tri)) : nullptr;
    if (keep)
      for (std::uint32_t v : tr->v) keep = keep && m_.candidate(v) >= 0;
    if (!keep) {
      if (existing >= 0) release_point(existing);
      return;
    }
    for (std::uint32_t v : tr->v) {  // a new tip's nodes are evaluated from now on
      const bool had = s_->node_mark[v] == s_->stamp;
      const int e = mark_near(v);
      if (e < 0) {  // no room left to evaluate it (kNearTruncated is set): no tip this tick
        if (existing >= 0) release_point(existing);
        return;
      }
      if (!had && s_->num_tool_eval[ti] < kMaxNearNodes)
        s_->tool_eval[ti * kMaxNearNodes + static_cast<std::size_t>(s_->num_tool_eval[ti]++)] = e;
    }
    ContactPoint pt;
    pt.tool = static_cast<std::int8_t>(t);
    pt.tip = true;
    pt.num_nodes = 3;
    V3 x = V3::Zero();
    for (int i = 0; i < 3; ++i) pt.node[i] = tr->v[i], pt.w[i] = best_w[i], x += best_w[i] * m_.rest(tr->v[i]);
    V3 n, q;
    double depth;
    probe(c, x, m_.triangle_normal(static_cast<std::uint32_t>(best_tri)), &n, &depth, &q);
    pt.normal = n;
    pt.anchor = (q + c.r * n) - c.a;
    if (slid) pt.anchor = deepest - c.a;
    if (existing >= 0) {  // frictionless, or a slipped Coulomb tip: the tip point moves over the surface
      ContactPoint& e = s_->points[static_cast<std::size_t>(existing)];
      bool same = true;
      for (int i = 0; i < 3; ++i) same = same && e.node[i] == pt.node[i];
      if (same) {
        for (int i = 0; i < 3; ++i) e.w[i] = pt.w[i];
        if (slid) e.anchor = pt.anchor, e.slid = false;
        keep_points_ = std::min(keep_points_, existing);  // its rows changed
        return;
      }
      const V3 f = e.force_N;  // onto the next triangle: same point, other nodes; keep the force as a start
      release_point(existing);
      pt.force_N = f;
    }
    add_point(pt);
  }

  // ---- the dense system
  // Rows of point p: sticky/stuck points constrain all three components, frictionless/slipping ones the normal.
  // Points before keep_points_ were in the last solve of this tick unchanged. A sticky (or stuck Coulomb) point's
  // rows are the three axes whatever the deformation, so its part of W and of the factor is kept as it was and
  // only its right-hand side is refreshed. A normal-only point re-linearizes its normal at the current deformation
  // every solve (freezing it for the tick was measured to let energy grow in the closed loop), so its rows, and
  // all after it, are new. *first_row gets the first row that is new.
  int build_rows(int* first_row) noexcept {
    int m = 0;
    *first_row = 0;
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const Core& c = cores_[pt.tool];
      V3 rest = V3::Zero(), x = V3::Zero(), out = V3::Zero();
      for (int i = 0; i < pt.num_nodes; ++i) {
        rest += pt.w[i] * m_.rest(pt.node[i]);
        x += pt.w[i] * deformed(pt.node[i]);
        out += pt.w[i] * m_.normal(pt.node[i]);
      }
      if (pt.tip) out = tri_normal_of(pt);
      const bool normal_only = cfg_.law == ContactLaw::kFrictionless || pt.slip;
      if (normal_only) keep_points_ = std::min(keep_points_, p);
      if (p < keep_points_) {
        V3 n, q;
        double depth;
        probe(c, x, out, &n, &depth, &q);
        pt.depth_m = depth;
        const V3 target = c.a + pt.anchor;
        for (int i = 0; i < 3; ++i) s_->rhs[static_cast<std::size_t>(m++)] = (target - rest)(i);
        *first_row = m;
        continue;
      }
      if (normal_only) {
        V3 n, q;
        double depth;
        probe(c, x, out, &n, &depth, &q);
        pt.normal = n;
        pt.depth_m = depth;
        s_->row_point[static_cast<std::size_t>(m)] = p;
        s_->row_a[static_cast<std::size_t>(m)] = n;
        if (pt.slip) {  // the tangential direction, kept orthogonal to this iteration's normal
          V3 t = pt.slip_dir - pt.slip_dir.dot(n) * n;
          const double tn = t.norm();
          s_->row_b[static_cast<std::size_t>(m)] = tn > 0 ? V3(n + (cfg_.mu / tn) * t) : n;
        } else {
          s_->row_b[static_cast<std::size_t>(m)] = n;
        }
        s_->rhs[static_cast<std::size_t>(m)] = n.dot(x - rest) + depth;
        ++m;
      } else {
        const V3 target = c.a + pt.anchor;
        V3 n, q;
        double depth;
        probe(c, x, out, &n, &depth, &q);
        pt.normal = (target - detail::closest_on_segment(c.a, c.b, target)).normalized();
        if (!pt.normal.allFinite()) pt.normal = n;
        pt.depth_m = depth;
        for (int i = 0; i < 3; ++i) {
          s_->row_point[static_cast<std::size_t>(m)] = p;
          s_->row_a[static_cast<std::size_t>(m)] = V3::Unit(i);
          s_->row_b[static_cast<std::size_t>(m)] = V3::Unit(i);
          s_->rhs[static_cast<std::size_t>(m)] = (target - rest)(i);
          ++m;
        }
      }
    }
    return m;
  }

  V3 tri_normal_of(const ContactPoint& pt) const noexcept {
    const V3 a = m_.rest(pt.node[0]), b = m_.rest(pt.node[1]), c = m_.rest(pt.node[2]);
    return (b - a).cross(c - a).normalized();
  }

  M3 point_compliance(const ContactPoint& p, const ContactPoint& q) const noexcept {
    using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
    if (p.num_nodes == 1 && q.num_nodes == 1)  // two node points (weights 1): the cached block itself
      return Eigen::Map<const RowMajor3>(cache_at(*s_, p.slot[0], q.slot[0]));
    M3 r = M3::Zero();
    for (int i = 0; i < p.num_nodes; ++i)
      for (int j = 0; j < q.num_nodes; ++j)
        r += (p.w[i] * q.w[j]) *
             Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(cache_at(*s_, p.slot[i], q.slot[j]));
    return r;
  }

  // Solves for the current rows; false when the factorization broke down.
  // Rows before first_row are those of the last solve, whose factor w holds (symmetric systems only): the factor
  // resumes at first_row. Otherwise (first solve of the tick, a slipping point) it is computed afresh.
  bool solve(int m, int first_row) noexcept {
    double* w = s_->w_mat.data();
    bool symmetric = true;
    for (int r = 0; r < m; ++r)
      symmetric = symmetric && s_->row_a[static_cast<std::size_t>(r)] == s_->row_b[static_cast<std::size_t>(r)];
    if (!symmetric || !factored_symmetric_) first_row = 0;
    // W_rs = a_r^T P(point_r, point_s) b_s, one point-pair compliance per block of rows; the lower triangle only
    // when the system is symmetric (the Cholesky factor reads nothing else).
    for (int r0 = first_row; r0 < m;) {
      const int pr = s_->row_point[static_cast<std::size_t>(r0)];
      int r1 = r0;
      while (r1 < m && s_->row_point[static_cast<std::size_t>(r1)] == pr) ++r1;
      for (int c0 = 0; c0 < (symmetric ? r1 : m);) {
        const int pc = s_->row_point[static_cast<std::size_t>(c0)];
        int c1 = c0;
        while (c1 < m && s_->row_point[static_cast<std::size_t>(c1)] == pc) ++c1;
        const M3 pcm =
            point_compliance(s_->points[static_cast<std::size_t>(pr)], s_->points[static_cast<std::size_t>(pc)]);
        for (int r = r0; r < r1; ++r) {
          const V3 a = pcm.transpose() * s_->row_a[static_cast<std::size_t>(r)];
          for (int c = c0; c < (symmetric && c0 == r0 ? r + 1 : c1); ++c)
            w[static_cast<std::ptrdiff_t>(r) * kLd + c] = a.dot(s_->row_b[static_cast<std::size_t>(c)]);
        }
        c0 = c1;
      }
      r0 = r1;
    }
    // The regularization is fixed by the first factorization of the tick (so that kept factor rows stay valid).
    if (first_row == 0) {
      double trace = 0;
      for (int r = 0; r < m; ++r) trace += w[static_cast<std::ptrdiff_t>(r) * kLd + r];
      eps_ = cfg_.regularization * trace / std::max(1, m);
    }
    for (int r = first_row; r < m; ++r) {
      w[static_cast<std::ptrdiff_t>(r) * kLd + r] += eps_;
      s_->row_ratio[static_cast<std::size_t>(r)] = w[static_cast<std::ptrdiff_t>(r) * kLd + r];  // diagonal, for now
    }
    for (int r = 0; r < m; ++r) s_->lambda[static_cast<std::size_t>(r)] = s_->rhs[static_cast<std::size_t>(r)];
    double ratio = 1;
    const bool ok = symmetric ? detail::cholesky_factor_from(w, m, kLd, first_row, &ratio)
                              : detail::lu_factor(w, m, kLd, s_->piv.data(), &ratio);
    factored_symmetric_ = ok && symmetric;
    s_->reused_rows += first_row;
    s_->factored_rows += m - first_row;
    if (!ok) return false;
    if (symmetric) {  // the whole factor's ratio, reused rows included (their row_ratio is from when they were made)
      for (int r = first_row; r < m; ++r) {
        const double l = w[static_cast<std::ptrdiff_t>(r) * kLd + r];
        double& rr = s_->row_ratio[static_cast<std::size_t>(r)];
        rr = rr > 0 ? l * l / rr : 1;
      }
      for (int r = 0; r < m; ++r) ratio = std::min(ratio, s_->row_ratio[static_cast<std::size_t>(r)]);
    }
    s_->min_pivot_ratio = std::min(s_->min_pivot_ratio, ratio);
    if (ratio < 1e-8) s_->status |= kIllConditioned;
    if (symmetric)
      detail::cholesky_solve(w, m, kLd, s_->lambda.data());
    else
      detail::lu_solve(w, m, kLd, s_->piv.data(), s_->lambda.data());
    for (int r = 0; r < m; ++r)
      if (!std::isfinite(s_->lambda[static_cast<std::size_t>(r)])) return false;
    return true;
  }

  // Solves the current points' system and sets their forces; false (forces zero, kSolveFailed) on a breakdown.
  bool solve_points() noexcept {
    if (s_->num_points == 0) return true;
    int first_row = 0;
    const int m = build_rows(&first_row);
    const bool ok = solve(m, first_row);
    keep_points_ = ok ? s_->num_points : 0;
    for (int p = 0; p < s_->num_points; ++p) s_->points[static_cast<std::size_t>(p)].force_N.setZero();
    if (!ok) {
      s_->status |= kSolveFailed;
      return false;
    }
    for (int r = 0; r < m; ++r)
      s_->points[static_cast<std::size_t>(s_->row_point[static_cast<std::size_t>(r)])].force_N +=
          s_->lambda[static_cast<std::size_t>(r)] * s_->row_b[static_cast<std::size_t>(r)];
    return true;
  }

  // The stuck point farthest outside its friction cone starts slipping along its tangential force; false when
  // every stuck point is inside its cone. One at a time: letting every violating point slip at once was measured
  // to leave nodes 1 mm inside the tool (NearNodeFilterMissesNoNodeInside), the worst first does not.
  bool start_slipping() noexcept {
    int worst = -1;
    double worst_excess = 0;
    V3 dir = V3::Zero();
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      if (pt.slip) continue;
      const double fn = pt.force_N.dot(pt.normal);
      const V3 ft = pt.force_N - fn * pt.normal;
      const double excess = ft.norm() - cfg_.mu * fn;
      if (excess > worst_excess) worst_excess = excess, worst = p, dir = ft.normalized();
    }
    if (worst < 0) return false;
    ContactPoint& pt = s_->points[static_cast<std::size_t>(worst)];
    pt.slip = true;
    pt.slip_dir = dir;
    keep_points_ = std::min(keep_points_, worst);
    return true;
  }

  void finish() noexcept {
    for (int t = 0; t < kMaxTools; ++t) s_->tools[static_cast<std::size_t>(t)] = ToolResult{};
    // near_disp is current: the loop's last action was eval_near() after the last solve. Keep each node's u for the
    // next tick's filter (where it was) and incremental evaluation (the sum to start from).
    for (int i = 0; i < s_->num_near_nodes; ++i) {
      const std::uint32_t k = s_->near_node[static_cast<std::size_t>(i)];
      s_->node_hint_stamp[k] = s_->stamp;
      s_->node_u[k] = s_->near_disp[static_cast<std::size_t>(i)];
    }
    // The next tick may start from these only when they are one evaluation under slot_force_ (not after a failed
    // solve that zeroed the forces, nor a partial evaluation).
    s_->u_valid = full_eval_ && !(s_->status & kSolveFailed);
    for (int a = 0; a < kMaxSlots; ++a) {
      s_->slot_force_last[static_cast<std::size_t>(a)] = slot_force_[a];
      s_->slot_node_last[static_cast<std::size_t>(a)] = s_->slots[static_cast<std::size_t>(a)].node;
    }
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      V3 u = V3::Zero();
      for (int i = 0; i < pt.num_nodes; ++i)
        u += pt.w[i] * s_->near_disp[static_cast<std::size_t>(s_->node_near[pt.node[i]])];
      pt.disp_m = u;
      double h = 0;  // the point's local element size: the smallest of its nodes'
      for (int i = 0; i < pt.num_nodes; ++i)
        if (const double e = m_.local_edge_m(pt.node[i]); pt.w[i] > 0 && e > 0 && (h == 0 || e < h)) h = e;
      if (h > 0 && u.norm() > kLinearDispLimit * h) s_->status |= kOutsideLinear;
      ToolResult& tr = s_->tools[static_cast<std::size_t>(pt.tool)];
      tr.force_N -= pt.force_N;
      ++tr.num_points;
      tr.indentation_m = std::max(tr.indentation_m, u.norm());
      if (pt.slip) {  // re-anchor where it slid to, and try to stick there next tick
        const Core& c = cores_[pt.tool];
        V3 rest = V3::Zero();
        for (int i = 0; i < pt.num_nodes; ++i) rest += pt.w[i] * m_.rest(pt.node[i]);
        pt.anchor = rest + u - c.a;
        pt.slip = false;
        pt.slid = true;
        keep_points_ = std::min(keep_points_, p);  // stuck again next tick: other rows
      }
    }
  }

  const ContactModel& m_;
  const ContactConfig& cfg_;
  const std::array<ToolSpec, kMaxTools>& tools_;
  int nt_;
  std::span<const ToolPose> poses_;
  ContactState* s_;
  Core cores_[kMaxTools]{};
  V3 slot_force_[kMaxSlots];
  int stale_[kMaxNearNodes];
  bool full_eval_ = false;
  int keep_points_ = 0;              // leading points unchanged since the last solve (ContactState::fact_points)
  bool factored_symmetric_ = false;  // w holds a Cholesky factor of the last solve's rows
  double eps_ = 0;                   // the diagonal shift of that factor
};

}  // namespace

void ContactSolver::step(std::span<const ToolPose> poses, ContactState* s) const noexcept {
  Step(model_, config_, tools_, num_tools_, poses, s).run();
}

}  // namespace tensorhap::rt
