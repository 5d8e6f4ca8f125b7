// The contact solver's setup and its non-real-time helpers; the tick itself is step.cc. The units it is made of:
// broad_phase (which surface is near a tool), narrow_phase (does a tool intersect a triangle), geometry (closest
// points, the tool's core), blocks (the compliance among the force-carrying nodes and against the nodes near the
// tools), inverse (the system's explicit inverse and its rank updates), kernels (the dense products).
#include "tensorhap/rt/contact.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <stdexcept>
#include <string>

#include "scratch.h"
#include "step.h"

namespace tensorhap::rt {
namespace detail {

Scratch::Scratch(const ContactModel& model)
    : slots(model), near(model), broad(model), left_tick(model.num_stored(), 0u), node_point(model.num_stored(), -1) {}

void Scratch::assign(const Scratch& o) {
  slots.assign(o.slots);
  near.assign(o.near);
  inv.assign(o.inv);
  broad.assign(o.broad);
  pw = o.pw;
  row_point = o.row_point, row_k = o.row_k, a = o.a, b = o.b;
  rhs = o.rhs, eps = o.eps, lam = o.lam, res = o.res, delta = o.delta, out = o.out;
  fs = o.fs, us = o.us, fs_eval = o.fs_eval;
  f_tool = o.f_tool, proxy_tip = o.proxy_tip, travel = o.travel, last_proxy = o.last_proxy, have_last = o.have_last;
  active_ticks = o.active_ticks, frame_ax = o.frame_ax, frame_e1 = o.frame_e1, have_frame = o.have_frame;
  frame_at = o.frame_at, frame_list = o.frame_list;
  sample_left = o.sample_left;
  phi = o.phi, tick = o.tick, list_stamp = o.list_stamp;
  left_tick = o.left_tick, node_point = o.node_point;
  last_contraction = o.last_contraction, refresh_due = o.refresh_due;
}

}  // namespace detail

namespace {

using V3 = Eigen::Vector3d;
using M3 = Eigen::Matrix3d;
using detail::PointWork;
using detail::Scratch;

constexpr double kSampleSpacing = 0.5;  // footprint samples when the median touchable edge exceeds this many radii

}  // namespace

void ContactConfig::validate() const {
  auto bad = [](const std::string& what) { throw std::invalid_argument("contact." + what); };
  if (!(mu >= 0) || !std::isfinite(mu)) bad("mu must be finite and >= 0, got " + std::to_string(mu));
  if (!(sticky_mu > 0) || !std::isfinite(sticky_mu))
    bad("sticky_mu must be finite and > 0, got " + std::to_string(sticky_mu));
  if (max_points < 0 || max_points > kMaxPoints)
    bad("max_points must be in 0.." + std::to_string(kMaxPoints) + " (0: sized from the scene), got " +
        std::to_string(max_points));
  if (max_iterations < 1 || max_iterations > 100)
    bad("max_iterations must be in 1..100, got " + std::to_string(max_iterations));
  if (!(regularization >= 0 && regularization < 1e-2))
    bad("regularization must be in [0, 1e-2), got " + std::to_string(regularization));
  if (!(face_compliance >= 0 && face_compliance < 0.5))
    bad("face_compliance must be in [0, 0.5), got " + std::to_string(face_compliance));
  if (entry_ticks < 0 || entry_ticks > 1000) bad("entry_ticks must be in 0..1000, got " + std::to_string(entry_ticks));
  if (!(budget_us > 0) || !std::isfinite(budget_us) || budget_us > 1e6)
    bad("budget_us must be in (0, 1e6], got " + std::to_string(budget_us));
}

ContactState::ContactState(const ContactModel& model)
    : scratch(std::make_unique<detail::Scratch>(model)), model_(model) {}
ContactState::~ContactState() = default;

ContactState::ContactState(const ContactState& o) : ContactState(o.model_) { *this = o; }

ContactState& ContactState::operator=(const ContactState& o) {
  if (this == &o) return *this;
  status = o.status, iterations = o.iterations, tools = o.tools, points = o.points, num_points = o.num_points;
  min_pivot_ratio = o.min_pivot_ratio, work = o.work, unheld_inside = o.unheld_inside;
  num_near = o.num_near, num_slots = o.num_slots;
  refreshes = o.refreshes, rank_updates = o.rank_updates, refine_steps = o.refine_steps;
  evaluations = o.evaluations, evaluations_skipped = o.evaluations_skipped;
  scratch->assign(*o.scratch);
  return *this;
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
    if (!(t.coupling_N_per_m >= 0) || !std::isfinite(t.coupling_N_per_m))
      throw std::invalid_argument(where + "coupling_N_per_m must be finite and >= 0, got " +
                                  std::to_string(t.coupling_N_per_m));
    tools_[i] = t;
  }
  num_tools_ = static_cast<int>(tools.size());
  if (config_.max_points == 0) config_.max_points = points_cap_for(model, tools);
  // Footprint samples where the touchable surface is coarse next to the tool: its typical (median) edge longer than
  // the samples' spacing (half a radius), so that nodes alone would leave the tool room to sink between them or to
  // slip off a single node.
  const double edge = median_touchable_edge(model);
  for (int t = 0; t < num_tools_; ++t)
    samples_on_[static_cast<std::size_t>(t)] =
        config_.footprint_samples && edge > kSampleSpacing * tools_[static_cast<std::size_t>(t)].radius_m;
}

void ContactSolver::reset(ContactState* s) noexcept {
  Scratch& w = *s->scratch;
  for (int p = 0; p < s->num_points; ++p) {
    const ContactPoint& pt = s->points[static_cast<std::size_t>(p)];
    if (!pt.face) w.node_point[pt.node[0]] = -1;
  }
  s->num_points = 0;
  w.slots.clear();
  w.near.clear();
  w.broad.clear();
  w.inv.n = 0;
  for (auto& f : w.f_tool) f.setZero();
  w.have_last.fill(false);
  w.refresh_due = false;
  w.last_contraction = 0;
  for (auto& t : s->tools) t = ToolResult{};
  s->status = kContactOk;
}

void ContactSolver::step(std::span<const ToolPose> poses, ContactState* s) const noexcept {
  detail::run_step(detail::StepInputs{model_, config_, tools_, samples_on_, num_tools_}, poses, s);
}

Eigen::Vector3d ContactSolver::displacement(const ContactState& s, std::uint32_t k) const noexcept {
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

Eigen::Matrix3d ContactSolver::tangent_stiffness(const ContactState& s, int t) const noexcept {
  // dF_t/dx_hand: the right-hand side moves with the hand by a_r per metre; lambda by A^-1 of that (one refinement
  // step against the exact operator is not needed: the inverse is refreshed whenever it drifts).
  const Scratch& w = *s.scratch;
  const int n = w.inv.n;
  M3 k = M3::Zero();
  if (n == 0) return k;
  double r[kMaxRows], l[kMaxRows];
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < n; ++i) {
      const int p = w.row_point[static_cast<std::size_t>(i)];
      r[i] = s.points[static_cast<std::size_t>(p)].tool == t ? w.a[static_cast<std::size_t>(i)](j) : 0.0;
    }
    w.inv.apply(r, l);
    V3 df = V3::Zero();
    for (int i = 0; i < n; ++i) {
      const int p = w.row_point[static_cast<std::size_t>(i)];
      if (s.points[static_cast<std::size_t>(p)].tool == t) df += l[i] * w.b[static_cast<std::size_t>(i)];
    }
    k.col(j) = df;
  }
  return k;
}

namespace detail {

const char* check_invariants(const ContactState& s, const ContactModel& m) noexcept {
  const Scratch& w = *s.scratch;
  int refs[kMaxSlots] = {};
  int rows = 0;
  for (int p = 0; p < s.num_points; ++p) {
    const ContactPoint& pt = s.points[static_cast<std::size_t>(p)];
    const PointWork& pw = w.pw[static_cast<std::size_t>(p)];
    for (int i = 0; i < pt.num_nodes; ++i) {
      if (pt.slot[i] < 0 || pt.slot[i] >= w.slots.num) return "a point refers to a slot not in use";
      if (w.slots.node[static_cast<std::size_t>(pt.slot[i])] != pt.node[i]) return "a point's slot holds another node";
      ++refs[pt.slot[i]];
    }
    if (!pt.face && w.node_point[pt.node[0]] != p) return "node_point does not name a node point";
    if (pw.nrows != (pw.fade > 0 ? 0 : pw.held ? 3 : 1)) return "a point has the wrong number of rows";
    for (int i = 0; i < pw.nrows; ++i) {
      const auto r = static_cast<std::size_t>(pw.row[i]);
      if (pw.row[i] < 0 || pw.row[i] >= w.inv.n) return "a point's row is outside the inverse";
      if (w.row_point[r] != p || w.row_k[r] != i) return "a row does not name its point";
    }
    rows += pw.nrows;
  }
  if (rows != w.inv.n) return "the inverse has rows no point owns";
  for (int sl = 0; sl < w.slots.num; ++sl) {
    if (refs[sl] != w.slots.refs[static_cast<std::size_t>(sl)]) return "a slot's reference count is wrong";
    if (w.slots.of_node(w.slots.node[static_cast<std::size_t>(sl)]) != sl) return "of_node does not name its slot";
  }
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
    const int p = w.node_point[k];
    if (p >= s.num_points) return "node_point names a point not in use";
    if (p >= 0 && (s.points[static_cast<std::size_t>(p)].face || s.points[static_cast<std::size_t>(p)].node[0] != k))
      return "node_point names another point";
  }
  return "";
}

}  // namespace detail

double median_touchable_edge(const ContactModel& model) {
  std::vector<double> e;
  for (std::size_t t = 0; t < model.num_triangles(); ++t) {
    const bank::Triangle& tr = model.triangle(static_cast<std::uint32_t>(t));
    bool touchable = true;
    for (std::uint32_t v : tr.v) touchable = touchable && model.candidate(v) >= 0;
    if (touchable) e.push_back(model.triangle_size(static_cast<std::uint32_t>(t)));
  }
  if (e.empty()) return 0;
  std::nth_element(e.begin(), e.begin() + static_cast<std::ptrdiff_t>(e.size() / 2), e.end());
  return e[e.size() / 2];
}

int points_cap_for(const ContactModel& model, std::span<const ToolSpec> tools) {
  // The area per touchable node: twice the mean area of the triangles whose nodes are all touchable (each
  // triangle has 3 nodes, each node about 6 triangles); the finest quarter of them, so that a tool on the finest
  // part of the surface fits.
  std::vector<double> areas;
  for (std::size_t t = 0; t < model.num_triangles(); ++t) {
    const bank::Triangle& tr = model.triangle(static_cast<std::uint32_t>(t));
    bool touchable = true;
    for (std::uint32_t v : tr.v) touchable = touchable && model.candidate(v) >= 0;
    if (!touchable) continue;
    const V3 a = model.rest(tr.v[0]), b = model.rest(tr.v[1]), c = model.rest(tr.v[2]);
    areas.push_back(0.5 * (b - a).cross(c - a).norm());
  }
  if (areas.empty()) return kMaxPoints;
  std::sort(areas.begin(), areas.end());
  double fine = 0;
  const std::size_t q = std::max<std::size_t>(1, areas.size() / 4);
  for (std::size_t i = 0; i < q; ++i) fine += areas[i];
  const double per_node = 2 * fine / static_cast<double>(q);
  double need = 0;
  for (const ToolSpec& t : tools) {
    const double r = t.radius_m;
    // A sphere can be wrapped whole by a deep press; a capsule touches with its tip and a half-cylinder along the
    // shaft lying in the surface.
    const double area = t.shape == ToolShape::kCapsule ? 2 * M_PI * r * r + M_PI * r * t.length_m : 4 * M_PI * r * r;
    need += std::ceil(1.25 * area / per_node) + 2;
  }
  return static_cast<int>(std::clamp(need, 4.0, static_cast<double>(kMaxPoints)));
}

}  // namespace tensorhap::rt
