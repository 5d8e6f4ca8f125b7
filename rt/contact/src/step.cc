#include "step.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include "kernels.h"
#include "narrow_phase.h"
#include "scratch.h"

namespace tensorhap::rt::detail {
namespace {

using M3 = Eigen::Matrix3d;

constexpr int kMaxRefineSteps = 6;        // per solve before the inverse is rebuilt from the exact system
constexpr double kRefreshRatio = 0.05;    // refinement contraction above which the inverse is refreshed after the tick
constexpr double kSampleMinDepth = 0.01;  // a sample joins once the surface is this many radii inside the tool
constexpr double kEnterDepth = 0.1;       // deeper than this many radii, a node not seen outside does not join
constexpr double kReseatDepth = 0.5;      // a held sample does not move onto material deeper than this many radii
constexpr int kGeometryPasses = 3;     // frictionless rows re-linearized on the curved tool at most this often a tick
constexpr double kGeomPassTol = 1e-3;  // ... after the first, only for rows this many radii off the tool
constexpr double kEntryRate = 0.01;    // a point's entry shrinks by at most this many radii a tick
constexpr double kGeomTol = 1e-4;      // a one-row point this many radii off the curved tool is re-linearized
constexpr double kConeTol = 1e-6;      // a held point beyond its cone by this fraction of the largest force slides
constexpr int kNewtonPoints = 16;      // cone violators solved together (more: one at a time)
constexpr double kSlipPerTick = 0.05;  // a held point slides at most this many tool radii a tick
constexpr double kDirTol = 1e-3;       // a one-row direction that moved this much is re-linearized
constexpr double kBlockReadWork = 20;  // work units of one bank block read (measured: docs/benchmarks.md)

// The footprint sample: one ray, through the tool's centre along its axis. (More rays over-constrain a coarse
// triangle: three held points already fix its nine degrees of freedom, and a fourth makes the system singular.)
constexpr int kSamples = 1;
constexpr double kSampleOffset[kSamples][2] = {{0, 0}};
constexpr double kReseat = 2e-3;  // a held sample that slid this many radii off its ray moves onto the ray's point
constexpr double kFrameTurn =
    0.2 * 3.14159265358979 / 180;  // the sample axis turns at most this much a tick (rad)  // a held sample that slid
                                   // this many radii off the centre moves to the centre's point

class Step {
 public:
  Step(const StepInputs& in, std::span<const ToolPose> poses, ContactState* s)
      : m_(in.model),
        cfg_(in.config),
        tools_(in.tools),
        samples_on_(in.samples_on),
        nt_(std::min<int>(in.num_tools, static_cast<int>(poses.size()))),
        poses_(poses),
        s_(s),
        w_(*s->scratch),
        budget_(in.config.budget_us * kWorkPerUs),
        mu_(in.config.law == ContactLaw::kCoulomb  ? in.config.mu
            : in.config.law == ContactLaw::kSticky ? in.config.sticky_mu
                                                   : 0.0),
        held_law_(in.config.law != ContactLaw::kFrictionless) {}

  void run() noexcept {
    s_->status = kContactOk;
    s_->iterations = 0;
    ++w_.tick;
    for (int t = 0; t < kMaxTools; ++t) {
      const auto ti = static_cast<std::size_t>(t);
      ck_[t] = 0;
      if (t >= nt_) continue;
      const ToolSpec& spec = tools_[ti];
      hand_[t] = make_core(poses_[ti].tip_m, spec.radius_m, spec.shape == ToolShape::kCapsule ? spec.length_m : 0.0,
                           spec.axis);
      ck_[t] = spec.coupling_N_per_m > 0 ? 1 / spec.coupling_N_per_m : 0.0;
    }
    drop_inactive_tools();
    bool arrived = false;
    for (int t = 0; t < nt_; ++t) {
      proxy_[t] = cur_[t] = proxy_core(t);
      if (active(t)) arrived |= ++w_.active_ticks[static_cast<std::size_t>(t)] == 1;
    }
    // A tool that (re)appears is where no near node's bound knew it: every near node is looked at again.
    if (arrived)
      for (int e = 0; e < w_.near.num; ++e)
        w_.near.slack[static_cast<std::size_t>(e)] = -std::numeric_limits<double>::infinity();
    broad_phase();
    update_frames();
    linearize();
    passes();
    if (!failed_) maintain_inverse();
    finish();
  }

 private:
  // ======== tools
  bool active(int t) const noexcept { return t < nt_ && poses_[static_cast<std::size_t>(t)].active; }

  // The tool in the scene: the hand's pose less what the coupling spring takes up at the current force.
  Core proxy_core(int t) const noexcept {
    Core c = hand_[t];
    const V3 shift = -ck_[t] * w_.f_tool[static_cast<std::size_t>(t)];
    c.a += shift, c.b += shift;
    return c;
  }

  // The proxies at this pass's forces, and the tools' cumulative travel (the near-node bound needs it).
  void current_proxies() noexcept {
    for (int t = 0; t < nt_; ++t) {
      const auto ti = static_cast<std::size_t>(t);
      cur_[t] = proxy_core(t);
      if (w_.have_last[ti]) w_.travel[ti] += (cur_[t].a - w_.last_proxy[ti]).norm();
      w_.last_proxy[ti] = cur_[t].a;
      w_.have_last[ti] = active(t);
    }
  }

  void drop_inactive_tools() noexcept {
    for (int p = s_->num_points - 1; p >= 0; --p)
      if (!active(s_->points[static_cast<std::size_t>(p)].tool)) remove_point(p);
    for (int t = 0; t < kMaxTools; ++t)
      if (!active(t)) {
        w_.broad.drop(t);
        w_.f_tool[static_cast<std::size_t>(t)].setZero();
        w_.have_last[static_cast<std::size_t>(t)] = false;
        w_.have_frame[static_cast<std::size_t>(t)] = false;
        w_.active_ticks[static_cast<std::size_t>(t)] = 0;
      }
  }

  // ======== slots, points, rows
  int add_slot_ref(std::uint32_t v) noexcept {
    const int before = w_.slots.num;
    const int s = w_.slots.acquire(v, &reads_);
    if (s < 0) return s;
    ++w_.slots.refs[static_cast<std::size_t>(s)];
    if (w_.slots.num > before) {
      // A new slot: no force yet, and its displacement is what the slots' current forces give it (its row of C_SS),
      // so that a point placed on it this pass (a sample on its triangle) sees where it really is.
      const auto si = static_cast<std::size_t>(3 * s);
      constexpr int ld = Slots::kLd;
      for (int k = 0; k < 3; ++k) {
        w_.fs[si + k] = w_.fs_eval[si + k] = 0;
        double u = 0;
        const double* row = w_.slots.css + (3 * s + k) * ld;
        for (int j = 0; j < 3 * s; ++j) u += row[j] * w_.fs[static_cast<std::size_t>(j)];
        w_.us[si + k] = u;
      }
      work_ += 9.0 * s;
    }
    return s;
  }

  // Drops one reference to slot s; when it was the last, the slot is freed and the last slot moves into its place:
  // returns that slot's old index (every point's slot indices are updated; callers remap their own copies), or -1.
  int drop_slot_ref(int s) noexcept {
    if (--w_.slots.refs[static_cast<std::size_t>(s)] > 0) return -1;
    // Its force goes to zero: that change counts in the near-node bound like any other.
    const auto si = static_cast<std::size_t>(s);
    w_.phi +=
        1.01 * w_.slots.sqrt_norm[si] * V3(w_.fs_eval[3 * si], w_.fs_eval[3 * si + 1], w_.fs_eval[3 * si + 2]).norm();
    const int from = w_.slots.release(s);
    if (from == s) return -1;
    w_.near.slot_moved(from, s, w_.slots);
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      for (int i = 0; i < pt.num_nodes; ++i)
        if (pt.slot[i] == from) pt.slot[i] = static_cast<std::int16_t>(s);
    }
    for (int i = 0; i < 3; ++i) {
      w_.fs[static_cast<std::size_t>(3 * s + i)] = w_.fs[static_cast<std::size_t>(3 * from + i)];
      w_.us[static_cast<std::size_t>(3 * s + i)] = w_.us[static_cast<std::size_t>(3 * from + i)];
      w_.fs_eval[static_cast<std::size_t>(3 * s + i)] = w_.fs_eval[static_cast<std::size_t>(3 * from + i)];
    }
    return from;
  }

  // P(p, q) = sum_ij w_pi w_qj C(slot_pi, slot_qj): the compliance between two points.
  M3 point_compliance(const ContactPoint& p, const ContactPoint& q) const noexcept {
    M3 r = M3::Zero();
    const double* css = w_.slots.css;
    constexpr int ld = Slots::kLd;
    for (int i = 0; i < p.num_nodes; ++i)
      for (int j = 0; j < q.num_nodes; ++j) {
        const double wij = p.w[i] * q.w[j];
        if (wij == 0) continue;
        const double* blk = css + (3 * p.slot[i]) * ld + 3 * q.slot[j];
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) r(a, b) += wij * blk[a * ld + b];
      }
    return r;
  }

  // The rows point p has now: directions a (constraint) and b (force), right-hand sides, own compliance.
  //   held (sticky, coulomb): the three axes; the point is at the tool's (hand's) tip plus its anchor;
  //   one row (frictionless): along its push direction n, beyond where it was linearized by the tool's depth there
  //   (with the hand's pose: the coupling's share is in the matrix), less what is left of its entry.
  int point_rows(int p, V3* a, V3* b, double* rhs, double* eps) const noexcept {
    const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    V3 rest = V3::Zero();
    for (int i = 0; i < pt.num_nodes; ++i) rest += pt.w[i] * m_.rest(pt.node[i]);
    const M3 self = point_compliance(pt, pt);
    const double rel = cfg_.regularization + (pt.face ? cfg_.face_compliance : 0);
    if (pw.held) {
      const V3 target = hand_[pt.tool].a + pt.anchor - rest;
      for (int k = 0; k < 3; ++k) {
        a[k] = b[k] = V3::Unit(k);
        rhs[k] = target(k);
        eps[k] = rel * self(k, k);
      }
      return 3;
    }
    a[0] = b[0] = pt.normal;
    rhs[0] = pt.normal.dot(pw.x_lin - rest) + pw.exit_hand - pt.entry_m;
    eps[0] = rel * pt.normal.dot(self * pt.normal);
    return 1;
  }

  int fade_ticks() const noexcept { return 2 * std::max(1, cfg_.entry_ticks); }

  void set_rows(int p) noexcept {
    const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    V3 a[3], b[3];
    double rhs[3], eps[3];
    const int k = point_rows(p, a, b, rhs, eps);
    for (int i = 0; i < k; ++i) {
      const auto r = static_cast<std::size_t>(pw.row[i]);
      w_.a[r] = a[i], w_.b[r] = b[i], w_.rhs[r] = rhs[i], w_.eps[r] = eps[i];
    }
  }

  double entry(const M3& P, const V3& a, const V3& b, bool same_tool, int tool) const noexcept {
    double v = a.dot(P * b);
    if (same_tool) v += ck_[tool] * a.dot(b);
    return v;
  }

  // Appends point p's rows to the inverse (bordering). False when they repeat the others (nothing changes).
  bool append_rows(int p) noexcept {
    const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    V3 a[3], b[3];
    double rhs[3], eps[3];
    const int k = point_rows(p, a, b, rhs, eps);
    Inverse& inv = w_.inv;
    const int n = inv.n;
    if (n + k > kMaxRows) return false;
    constexpr int ld = Inverse::kLd;
    double* bc = inv.aux;           // column j of B (old rows x new columns) at bc + j * ld
    double* cr = inv.aux + 3 * ld;  // row i of C (new rows x old columns) at cr + i * ld
    for (int q = 0; q < s_->num_points; ++q) {
      const PointWork& qw = w_.pw[static_cast<std::size_t>(q)];
      if (q == p || qw.nrows == 0) continue;
      const ContactPoint& qt = s_->points[static_cast<std::size_t>(q)];
      const M3 P = point_compliance(qt, pt);  // rows of q, columns of p
      const bool same = qt.tool == pt.tool;
      for (int i = 0; i < qw.nrows; ++i) {
        const auto r = static_cast<std::size_t>(qw.row[i]);
        for (int j = 0; j < k; ++j) {
          bc[j * ld + qw.row[i]] = entry(P, w_.a[r], b[j], same, pt.tool);
          cr[j * ld + qw.row[i]] = entry(P.transpose(), a[j], w_.b[r], same, pt.tool);
        }
      }
    }
    const M3 Pself = point_compliance(pt, pt);
    double d[9];
    for (int i = 0; i < k; ++i)
      for (int j = 0; j < k; ++j) d[3 * i + j] = entry(Pself, a[i], b[j], true, pt.tool) + (i == j ? eps[i] : 0.0);
    work_ += 3.0 * n * n * k + 9.0 * s_->num_points;
    double info = 1;
    if (!inv.append(bc, cr, d, k, &info)) {
      s_->status |= kIllConditioned;
      return false;
    }
    ++s_->rank_updates;
    if (info < 1e-8) s_->status |= kIllConditioned;
    pw.info = info;
    pw.nrows = k;
    for (int i = 0; i < k; ++i) {
      const int r = n + i;
      pw.row[i] = r;
      const auto ri = static_cast<std::size_t>(r);
      w_.row_point[ri] = p, w_.row_k[ri] = i;
      w_.a[ri] = a[i], w_.b[ri] = b[i], w_.rhs[ri] = rhs[i], w_.eps[ri] = eps[i];
      w_.lam[ri] = pw.lam[i];
    }
    pw.a_m = a[0], pw.b_m = b[0], pw.eps_m = eps[0];
    for (int i = 0; i < 3; ++i) pw.w_m[i] = pt.w[i];
    return true;
  }

  void remove_rows(int p) noexcept {
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    if (pw.nrows == 0) return;
    int from[3], to[3];
    const int n = w_.inv.n;
    const int moved = w_.inv.remove(pw.row, pw.nrows, from, to);
    work_ += static_cast<double>(n) * n * pw.nrows;
    ++s_->rank_updates;
    for (int i = 0; i < moved; ++i) {
      const auto f = static_cast<std::size_t>(from[i]), t = static_cast<std::size_t>(to[i]);
      w_.row_point[t] = w_.row_point[f], w_.row_k[t] = w_.row_k[f];
      w_.a[t] = w_.a[f], w_.b[t] = w_.b[f], w_.rhs[t] = w_.rhs[f], w_.eps[t] = w_.eps[f], w_.lam[t] = w_.lam[f];
      w_.pw[static_cast<std::size_t>(w_.row_point[t])].row[w_.row_k[t]] = to[i];
    }
    pw.nrows = 0;
    pw.row[0] = pw.row[1] = pw.row[2] = -1;
  }

  // Point p's rows re-enter the inverse exactly (its directions, weights or compliance changed), keeping its
  // multipliers. O(rows^2). False (the point is removed) when they now repeat the others.
  bool resync(int p) noexcept {
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    for (int i = 0; i < pw.nrows; ++i) pw.lam[i] = w_.lam[static_cast<std::size_t>(pw.row[i])];
    remove_rows(p);
    if (append_rows(p)) return true;
    remove_point(p);
    return false;
  }

  // Whether point p's rows moved from what the inverse has for them: directions, weights, own compliance.
  bool drifted(int p) const noexcept {
    const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    if (pw.nrows == 0) return false;
    const auto r = static_cast<std::size_t>(pw.row[0]);
    double d = std::max((pw.a_m - w_.a[r]).norm(), (pw.b_m - w_.b[r]).norm());
    for (int i = 0; i < pt.num_nodes; ++i) d = std::max(d, std::fabs(pt.w[i] - pw.w_m[i]));
    if (d > kDirTol) return true;
    return std::fabs(w_.eps[r] - pw.eps_m) > 0.1 * std::fabs(pw.eps_m) + 1e-300;
  }

  // Removes point p: its rows, its slots; the last point moves into its place.
  void remove_point(int p) noexcept {
    remove_rows(p);
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    if (!pt.face) {
      w_.left_tick[pt.node[0]] = w_.tick;
      w_.node_point[pt.node[0]] = -1;
    } else if (const int k = w_.pw[static_cast<std::size_t>(p)].sample; k >= 0) {
      w_.sample_left[static_cast<std::size_t>(pt.tool)][static_cast<std::size_t>(k)] = w_.tick;
    }
    for (int i = 0; i < pt.num_nodes; ++i)
      if (pt.slot[i] >= 0) drop_slot_ref(pt.slot[i]);
    const int last = --s_->num_points;
    if (p != last) {
      s_->points[static_cast<std::size_t>(p)] = s_->points[static_cast<std::size_t>(last)];
      w_.pw[static_cast<std::size_t>(p)] = w_.pw[static_cast<std::size_t>(last)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      for (int i = 0; i < pw.nrows; ++i) w_.row_point[static_cast<std::size_t>(pw.row[i])] = p;
      const ContactPoint& moved = s_->points[static_cast<std::size_t>(p)];
      if (!moved.face) w_.node_point[moved.node[0]] = p;
    }
    changed_ = true;
  }

  // Adds a point (slots, rows); false when the cap, the slots or the rows bind, or it repeats the others.
  bool add_point(const ContactPoint& proto, const PointWork& work) noexcept {
    if (s_->num_points >= cfg_.max_points) return s_->status |= kCapReached, false;
    // Its slots' blocks (bank reads), its rows bordered onto the inverse: within what is left of the budget, or it
    // joins next tick.
    const double n = w_.inv.n;
    if (!afford(9.0 * n * n + 9.0 * s_->num_points + 3.0 * kBlockReadWork * w_.slots.num)) return false;
    const int p = s_->num_points++;  // counted first: slot moves below update its indices too
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    pt = proto;
    pt.slot[0] = pt.slot[1] = pt.slot[2] = -1;
    w_.pw[static_cast<std::size_t>(p)] = work;
    w_.pw[static_cast<std::size_t>(p)].nrows = 0;
    if (!pt.face) w_.node_point[pt.node[0]] = p;
    for (int i = 0; i < pt.num_nodes; ++i) {
      const int sl = add_slot_ref(pt.node[i]);
      if (sl < 0) {
        remove_point(p);
        s_->status |= kCapReached;
        return false;
      }
      pt.slot[i] = static_cast<std::int16_t>(sl);
    }
    if (!append_rows(p)) {
      remove_point(p);
      return false;
    }
    changed_ = true;
    return true;
  }

  // ======== geometry
  // The direction tool core c pushes a node point at x whose inward rest normal is `in`. Under the tool (within 45
  // degrees of `in` seen from the core) it is `in`: the tool acts as a height field over the surface, so a few
  // points holding a tool pressed deep cannot slip round it (a ball on a single node pressed past its radius would,
  // pushed radially) and the point's row stays as it is. Towards the tool's side it turns smoothly to the radial
  // direction, which it is from the tool's equator on (a dent's wall is pushed sideways, continuously as it comes in).
  static V3 push_dir(const Core& c, const V3& x, const V3& in) noexcept {
    const V3 dx = x - c.closest(x);
    const double dist = dx.norm();
    if (!(dist > 1e-9 * c.r)) return in;
    const V3 radial = dx / dist;
    const double cos_t = radial.dot(in);
    constexpr double kCos0 = 0.70710678118654752;
    if (cos_t >= kCos0) return in;
    const double s = std::clamp((kCos0 - cos_t) / kCos0, 0.0, 1.0);
    const double g = s * s * (3 - 2 * s);
    return (in + g * (radial - in)).normalized();
  }

  // The point of the tool's surface radially from the core through y, `inside` deeper (y itself at the core).
  static V3 on_surface(const Core& c, const V3& y, double inside) noexcept {
    const V3 q = c.closest(y);
    const V3 d = y - q;
    const double len = d.norm();
    return len > 1e-12 * c.r ? V3(q + (c.r - inside) * (d / len)) : y;
  }

  // A held point's cone axis: the tool's normal where it is held (radially from the core; at the core itself its
  // push direction). Held points do not slide round the tool freely, only as far as friction lets them.
  V3 held_normal(const Core& c, const ContactPoint& pt) const noexcept { return direction(pt, c.a + pt.anchor, c); }

  // Where held point pt's anchor goes when it is at y: onto the tool's surface along its push direction there (inside
  // by `inside`), or radially when the line along it does not meet the tool near y.
  V3 hold_at(const Core& c, const ContactPoint& pt, const V3& y, double inside) const noexcept {
    const V3 n = direction(pt, y, c);
    const double e = exit_along(c, y, n);
    if (std::isfinite(e) && std::fabs(e - inside) < 0.5 * c.r) return y + (e - inside) * n;
    return on_surface(c, y, inside);
  }

  // Point p's push direction where it is: a sample's is its tool's axis (a height field), a node's push_dir.
  V3 direction(const ContactPoint& pt, const V3& at, const Core& c) const noexcept {
    if (pt.face) return w_.frame_ax[static_cast<std::size_t>(pt.tool)];
    return push_dir(c, at, -m_.normal(pt.node[0]));
  }

  // The sample pattern's frame per tool: the axis is the inward rest normal interpolated (from its vertices'
  // normals) at the rest surface's point closest to the core, so it turns smoothly as the tool moves over the organ;
  // the in-plane direction is carried along (parallel transport), so the pattern does not spin.
  void update_frames() noexcept {
    for (int t = 0; t < nt_; ++t) {
      const auto ti = static_cast<std::size_t>(t);
      if (!active(t)) continue;  // every tool has a frame: the samples' axis, and the side it touches from (enters)
      const Core& c = proxy_[t];
      double best = std::numeric_limits<double>::infinity();
      V3 nrm = V3::Zero();
      // With a sample in, the axis is the rest normal at its material point: it moves only as the sample does
      // (friction let it slide, or frictionless it follows the tool), never under a tool that presses still.
      for (int p = 0; p < s_->num_points; ++p) {
        const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
        if (!pt.face || pt.tool != t) continue;
        for (int i = 0; i < pt.num_nodes; ++i) nrm += pt.w[i] * m_.normal(pt.node[i]);
        best = 0;
      }
      // Without one, the closest rest point: looked for again only once the tool has moved 2 % of its radius since
      // (or the surface near it was re-listed), so a still tool costs nothing here.
      if (best > 0 && w_.have_frame[ti] && (c.a - w_.frame_at[ti]).norm() < 0.02 * c.r &&
          w_.frame_list[ti] == w_.list_stamp)
        continue;
      if (best > 0) w_.frame_at[ti] = c.a, w_.frame_list[ti] = w_.list_stamp;
      const std::uint32_t* tris = w_.broad.triangles(t);
      for (int i = 0; i < w_.broad.num_triangles(t) && best > 0; ++i) {
        // Only the surface facing the way the frame has faced (a tool deep in a thin part also nears the far side).
        if (w_.have_frame[ti] && m_.triangle_normal(tris[i]).dot(w_.frame_ax[ti]) > 0) continue;
        const bank::Triangle& tr = m_.triangle(tris[i]);
        const V3 x[3] = {m_.rest(tr.v[0]), m_.rest(tr.v[1]), m_.rest(tr.v[2])};
        V3 q;
        double w[3];
        const double d2 = closest_segment_triangle(c.a, c.b, x, &q, w);
        if (d2 >= best) continue;
        best = d2;
        nrm = w[0] * m_.normal(tr.v[0]) + w[1] * m_.normal(tr.v[1]) + w[2] * m_.normal(tr.v[2]);
      }
      bool touching = false;
      for (int p = 0; p < s_->num_points && !touching; ++p)
        touching = s_->points[static_cast<std::size_t>(p)].tool == t;
      if (nrm.squaredNorm() > 1e-24) {
        // Out of contact the axis is where the surface is; in contact the closest rest point can jump (a core under a
        // convex edge is as close to both faces): the axis turns towards its new value by at most kFrameTurn a tick,
        // so the push direction stays continuous.
        const V3 target = -nrm.normalized();
        if (!w_.have_frame[ti] || !touching) {
          w_.frame_ax[ti] = target;
        } else {
          const V3& cur = w_.frame_ax[ti];
          const double ang = std::acos(std::clamp(cur.dot(target), -1.0, 1.0));
          if (ang <= kFrameTurn) {
            w_.frame_ax[ti] = target;
          } else {
            const V3 perp = (target - cur.dot(target) * cur).normalized();
            w_.frame_ax[ti] = (std::cos(kFrameTurn) * cur + std::sin(kFrameTurn) * perp).normalized();
          }
        }
      } else if (!w_.have_frame[ti]) {
        w_.frame_ax[ti] = -V3::UnitZ();  // nothing near: a placeholder, replaced when the surface is in reach
        continue;
      }
      const V3& ax = w_.frame_ax[ti];
      V3 e1 = w_.have_frame[ti] ? w_.frame_e1[ti] : V3(ax.unitOrthogonal());
      e1 -= e1.dot(ax) * ax;
      if (e1.squaredNorm() < 1e-12) e1 = ax.unitOrthogonal();
      w_.frame_e1[ti] = e1.normalized();
      w_.have_frame[ti] = true;
    }
  }

  // Sample k's ray origin for tool t (core c): the core point nearest the surface side, offset across the axis.
  V3 sample_origin(int t, const Core& c, int k) const noexcept {
    const auto ti = static_cast<std::size_t>(t);
    const V3& ax = w_.frame_ax[ti];
    const V3& e1 = w_.frame_e1[ti];
    const V3 e2 = ax.cross(e1);
    const V3 centre = c.closest(c.a + c.r * ax);
    return centre + c.r * (kSampleOffset[k][0] * e1 + kSampleOffset[k][1] * e2);
  }

  // Where sample k of tool t meets the deformed surface: the ray from its origin along the axis, against the
  // triangles near the tool (the first one it enters from outside, from one radius behind its origin on). Its
  // triangle, weights, deformed position and displacement; false: none.
  bool cast(int t, const Core& c, int k, int* tri_out, double* w_out, V3* x_out, V3* u_out) noexcept {
    const V3& ax = w_.frame_ax[static_cast<std::size_t>(t)];
    const V3 o = sample_origin(t, c, k);
    const std::uint32_t* tris = w_.broad.triangles(t);
    double best = std::numeric_limits<double>::infinity();
    bool found = false;
    for (int i = 0; i < w_.broad.num_triangles(t); ++i) {
      const std::uint32_t tri = tris[i];
      const V3 to = m_.triangle_center(tri) - o;  // cull: the rest bounding sphere, widened by the surface's motion
      if ((to - to.dot(ax) * ax).norm() > m_.triangle_radius(tri) + moved_) continue;
      const bank::Triangle& tr = m_.triangle(tri);
      bool ok = true;
      V3 x[3], u[3];
      for (int j = 0; j < 3 && ok; ++j) {
        ok = m_.candidate(tr.v[j]) >= 0;
        u[j] = node_u(tr.v[j], &ok);
        x[j] = m_.rest(tr.v[j]) + u[j];
      }
      if (!ok) continue;
      // Moeller-Trumbore; the ray must enter the surface from outside (against the triangle's outward normal).
      const V3 e01 = x[1] - x[0], e02 = x[2] - x[0];
      const V3 nrm = e01.cross(e02);
      if (nrm.dot(m_.triangle_normal(tri)) <= 0 || nrm.dot(ax) >= 0) continue;
      const V3 pv = ax.cross(e02);
      const double det = e01.dot(pv);
      if (std::fabs(det) < 1e-300) continue;
      const V3 tv = o - x[0];
      const double b1 = tv.dot(pv) / det;
      if (b1 < -1e-12 || b1 > 1 + 1e-12) continue;
      const V3 qv = tv.cross(e01);
      const double b2 = ax.dot(qv) / det;
      if (b2 < -1e-12 || b1 + b2 > 1 + 1e-12) continue;
      const double along = e02.dot(qv) / det;
      if (along < -c.r || along >= best) continue;
      best = along;
      found = true;
      *tri_out = static_cast<int>(tri);
      const double c1 = std::clamp(b1, 0.0, 1.0), c2 = std::clamp(b2, 0.0, 1.0 - c1);
      w_out[0] = 1 - c1 - c2, w_out[1] = c1, w_out[2] = c2;
      *x_out = w_out[0] * x[0] + w_out[1] * x[1] + w_out[2] * x[2];
      *u_out = w_out[0] * u[0] + w_out[1] * u[1] + w_out[2] * u[2];
    }
    return found;
  }

  // Moves sample p onto triangle tri with weights w (its slots follow; its rows drift).
  void move_sample(int p, std::uint32_t tri, const double* w) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    const bank::Triangle& tr = m_.triangle(tri);
    if (static_cast<int>(tri) != pw.tri) {
      int old[3] = {pt.slot[0], pt.slot[1], pt.slot[2]};
      int fresh[3] = {-1, -1, -1};
      for (int i = 0; i < 3; ++i) {
        fresh[i] = add_slot_ref(tr.v[i]);  // acquiring never moves a slot
        if (fresh[i] < 0) {
          for (int j = 0; j < i; ++j) {
            const int from = drop_slot_ref(fresh[j]);
            for (int q = j + 1; q < i; ++q)
              if (fresh[q] == from) fresh[q] = fresh[j];
          }
          s_->status |= kCapReached;
          return;
        }
      }
      for (int i = 0; i < 3; ++i) pt.node[i] = tr.v[i], pt.slot[i] = static_cast<std::int16_t>(fresh[i]);
      pw.tri = static_cast<int>(tri);
      for (int i = 0; i < 3; ++i) {  // the point's own indices are kept up to date by drop_slot_ref
        const int from = drop_slot_ref(old[i]);
        for (int q = i + 1; q < 3; ++q)
          if (old[q] == from) old[q] = old[i];
      }
    }
    for (int i = 0; i < 3; ++i) pt.w[i] = w[i];
  }

  // ======== broad phase, near nodes
  // The surface near tool t in its deformed state came from rest positions displaced by about its points'
  // displacement: the query covers the tool's core swept back along their mean displacement (nodes at the dent's
  // edge moved less), widened by how much the points' displacements differ from it. A tool with no points yet
  // (the surface under it displaced by another tool) is searched around its core, widened by the largest
  // displacement of any point.
  void broad_phase() noexcept {
    double moved = 0;
    for (int p = 0; p < s_->num_points; ++p) moved = std::max(moved, w_.pw[static_cast<std::size_t>(p)].u.norm());
    moved_ = 1.25 * moved + 1e-4 * m_.length_scale_m();
    bool requeried = false, truncated = false;
    for (int t = 0; t < nt_; ++t) {
      if (!active(t)) continue;
      const Core& c = proxy_[t];
      V3 mean = V3::Zero();
      int n = 0;
      for (int p = 0; p < s_->num_points; ++p)
        if (s_->points[static_cast<std::size_t>(p)].tool == t) mean += w_.pw[static_cast<std::size_t>(p)].u, ++n;
      if (n == 0) {
        // The surface under it can only have moved by what its listed nodes moved (as last evaluated), or, before
        // its first query, by the largest displacement of any point.
        double local = 0;
        const int listed = w_.broad.num_nodes(t);
        const std::uint32_t* nodes = w_.broad.nodes(t);
        for (int i = 0; i < listed; ++i) {
          const std::uint32_t v = nodes[i];
          if (const int sl = w_.slots.of_node(v); sl >= 0) {
            local = std::max(local, slot_u(sl).norm());
          } else if (const int e = w_.near.of_node(v); e >= 0) {
            local = std::max(local, w_.near.u[static_cast<std::size_t>(e)].norm());
          }
        }
        const double reach = listed > 0 ? 1.25 * local + 1e-4 * m_.length_scale_m() : moved_;
        requeried |= w_.broad.update(t, c, c.r * 1.02 + reach, &truncated);
        continue;
      }
      mean /= n;
      double spread = 0;
      for (int p = 0; p < s_->num_points; ++p)
        spread = std::max(spread, (w_.pw[static_cast<std::size_t>(p)].u - mean).norm());
      Core q = c;
      q.a -= mean;  // the swept segment [a - mean, b] (a sphere: [a - mean, a])
      q.d = q.b - q.a;
      q.inv_dd = q.d.squaredNorm() > 0 ? 1 / q.d.squaredNorm() : 0.0;
      const double reach = c.r * 1.02 + 1.25 * spread + 0.1 * mean.norm() + 1e-4 * m_.length_scale_m();
      requeried |= w_.broad.update(t, q, reach, &truncated);
    }
    if (truncated) s_->status |= kNearTruncated;
    if (!requeried) return;
    // The near table is every tool's list: add what is new, drop what no tool lists any more.
    Near& near = w_.near;
    const std::uint32_t stamp = ++w_.list_stamp;
    for (int t = 0; t < nt_; ++t) {
      if (!active(t)) continue;
      const std::uint32_t* nodes = w_.broad.nodes(t);
      for (int i = 0; i < w_.broad.num_nodes(t); ++i) {
        const int e = near.add(nodes[i]);
        if (e < 0) {
          s_->status |= kNearTruncated;
          break;
        }
        near.mark[static_cast<std::size_t>(e)] = stamp;
      }
    }
    for (int e = near.num - 1; e >= 0; --e)
      if (near.mark[static_cast<std::size_t>(e)] != stamp) near.remove(e, 3 * w_.slots.num);
  }

  V3 slot_u(int s) const noexcept {
    const auto i = static_cast<std::size_t>(3 * s);
    return V3(w_.us[i], w_.us[i + 1], w_.us[i + 2]);
  }

  // Node v's displacement as of this pass: a slot's from the solve, a near node's from its evaluation (done now if
  // its bound skipped it this round).
  V3 node_u(std::uint32_t v, bool* ok) noexcept {
    if (const int s = w_.slots.of_node(v); s >= 0) return slot_u(s);
    const int e = w_.near.of_node(v);
    if (e < 0) return *ok = false, V3::Zero();
    const auto ei = static_cast<std::size_t>(e);
    if (w_.near.phi[ei] != w_.phi) {
      w_.near.u[ei] = w_.near.displacement(e, w_.slots, w_.fs.data(), &reads_);
      w_.near.phi[ei] = w_.phi;
      work_ += 9.0 * w_.slots.num;
    }
    return w_.near.u[ei];
  }

  // Displacements of the near nodes that could be inside a tool; the others keep their last value. A node is
  // skipped when it cannot have reached a tool since it was last evaluated: its slack then, less how far the tools
  // have travelled since, less the most its displacement can have changed, |du_k| <= sqrt(||C_kk||) * sum_s
  // sqrt(||C_ss||) |dF_s| (Cauchy-Schwarz on the positive semi-definite compliance; the running sum is phi).
  void evaluate_near() noexcept {
    Near& near = w_.near;
    const Slots& sl = w_.slots;
    const int ns = sl.num;
    current_proxies();
    double dphi = 0;
    for (int s = 0; s < ns; ++s) {
      const auto si = static_cast<std::size_t>(s);
      const V3 df(w_.fs[3 * si] - w_.fs_eval[3 * si], w_.fs[3 * si + 1] - w_.fs_eval[3 * si + 1],
                  w_.fs[3 * si + 2] - w_.fs_eval[3 * si + 2]);
      dphi += sl.sqrt_norm[si] * df.norm();
    }
    w_.phi += 1.01 * dphi;  // 1 %: float32 banks round the blocks the bound holds for
    std::copy(w_.fs.begin(), w_.fs.begin() + 3 * ns, w_.fs_eval.begin());
    const double eval_work = 9.0 * ns + 3;
    for (int e = 0; e < near.num; ++e) {
      const auto ei = static_cast<std::size_t>(e);
      const std::uint32_t k = near.node[ei];
      const int slot = sl.of_node(k);
      V3 u;
      if (slot >= 0) {
        u = slot_u(slot);
      } else {
        double travel = 0;
        for (int t = 0; t < nt_; ++t)
          travel =
              std::max(travel, w_.travel[static_cast<std::size_t>(t)] - near.travel[ei][static_cast<std::size_t>(t)]);
        const double bound = near.slack[ei] - travel - near.sqrt_norm[ei] * (w_.phi - near.phi[ei]);
        if (bound > 0) {
          ++s_->evaluations_skipped;
          continue;
        }
        if (!afford(eval_work)) return;
        u = near.displacement(e, sl, w_.fs.data(), &reads_);
        work_ += eval_work;
        ++s_->evaluations;
      }
      near.u[ei] = u;
      near.phi[ei] = w_.phi;
      for (int t = 0; t < nt_; ++t)
        near.travel[ei][static_cast<std::size_t>(t)] = w_.travel[static_cast<std::size_t>(t)];
      const V3 x = m_.rest(k) + u;
      double slack = std::numeric_limits<double>::infinity();
      for (int t = 0; t < nt_; ++t)
        if (active(t)) slack = std::min(slack, std::sqrt(cur_[t].dist2(x)) - cur_[t].r);
      near.prev_slack[ei] = near.slack[ei];
      // With no tool active there is nothing to be outside of: it must be looked at again when one is.
      near.slack[ei] = std::isfinite(slack) ? slack : -std::numeric_limits<double>::infinity();
    }
  }

  // ======== this tick's rows
  void linearize() noexcept {
    const double relax = cfg_.entry_ticks > 0 ? 1.0 / cfg_.entry_ticks : 1.0;
    for (int p = s_->num_points - 1; p >= 0; --p)  // points that have let go
      if (w_.pw[static_cast<std::size_t>(p)].fade > fade_ticks()) remove_point(p);
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      const Core& c = proxy_[pt.tool];
      const double entry_before = pt.entry_m;
      // Brought out over entry_ticks, and at most kEntryRate radii a tick (a deep one more slowly: its force grows at
      // the organ's stiffness times that rate).
      if (pt.entry_m > 0)
        pt.entry_m =
            cfg_.entry_ticks > 0 ? std::max(0.0, pt.entry_m - std::min(relax * pw.entry0, kEntryRate * c.r)) : 0.0;
      pt.slip = false;
      pw.slid = 0;
      if (pw.fade > 0) {  // letting go: its force, no longer a constraint, falls linearly to zero over fade_ticks
        ++pw.fade;
        pt.force_N = pw.fade_f0 * (1.0 - static_cast<double>(pw.fade) / (fade_ticks() + 1));
        continue;
      }
      if (pw.held && pt.face) reseat(p, c);
      if (pw.held) {
        // Held where it touched: its anchor is on the tool's surface (radially from the core), inside by what is
        // left of its entry, brought out as that shrinks; its cone's axis is its push direction there.
        (void)entry_before;
        pt.anchor = hold_at(c, pt, c.a + pt.anchor, pt.entry_m) - c.a;
        pt.normal = held_normal(c, pt);
      } else {
        if (pt.face) recast(p, c);  // frictionless: the sample goes with the tool
        linearize_row(p, c);
      }
      set_rows(p);
    }
    resync_drifted();
  }

  // Points whose rows drifted from the inverse re-enter it exactly (O(rows^2) each), or, when that would cost more
  // than rebuilding it (O(rows^3)), the inverse is rebuilt. Keeps refinement to a step or two.
  void resync_drifted() noexcept {
    int count = 0, rows = 0;
    for (int p = 0; p < s_->num_points; ++p)
      if (drifted(p)) ++count, rows += w_.pw[static_cast<std::size_t>(p)].nrows;
    if (count == 0) return;
    const double n = w_.inv.n;
    if (4.0 * rows * n * n > n * n * n && refresh_inverse()) {
      ++s_->refreshes;
      return;
    }
    for (int p = s_->num_points - 1; p >= 0; --p)
      if (drifted(p) && afford(4.0 * n * n * w_.pw[static_cast<std::size_t>(p)].nrows)) resync(p);
  }

  // A held sample that friction let slide more than kReseat radii off its ray moves onto the material now on its
  // ray, held exactly where that is (so nothing moves; only which nodes carry its force changes, a little at a time).
  void reseat(int p, const Core& c) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    const V3& ax = w_.frame_ax[static_cast<std::size_t>(pt.tool)];
    const V3 off = c.a + pt.anchor - sample_origin(pt.tool, c, pw.sample);
    if ((off - off.dot(ax) * ax).norm() <= kReseat * c.r) return;
    int tri;
    double wn[3];
    V3 x, u;
    if (!cast(pt.tool, c, pw.sample, &tri, wn, &x, &u)) {
      return;
    }
    const double depth = exit_along(c, x, ax);
    // Not onto material deep inside the tool (the surface sagging far between held points): the sample stays where
    // friction holds it. (What it does take it brings out at the entry rate, kEntryRate.)
    if (!std::isfinite(depth) || depth > kReseatDepth * c.r) return;
    // Only onto the material next to it (a ray through a folded, deeply pressed coarse surface can meet another
    // triangle first): at rest, at most about as far from it as it slid off the ray.
    const bank::Triangle& tr = m_.triangle(static_cast<std::uint32_t>(tri));
    V3 was = V3::Zero(), now = V3::Zero();
    for (int i = 0; i < 3; ++i) was += pt.w[i] * m_.rest(pt.node[i]), now += wn[i] * m_.rest(tr.v[i]);
    const double lateral = (off - off.dot(ax) * ax).norm();
    if ((now - was).norm() > 2 * lateral + 0.05 * c.r) return;
    move_sample(p, static_cast<std::uint32_t>(tri), wn);
    pw.u = u;
    // Held where it is (inside by its depth, brought out by the usual schedule), or on the tool's surface
    // when the surface there is a little outside it (re-seated every tick, that is at most the tick's motion).
    pt.entry_m = cfg_.entry_ticks > 0 ? std::max(depth, 0.0) : 0.0;
    pt.anchor = hold_at(c, pt, x, pt.entry_m) - c.a;
    pw.entry0 = std::max(pw.entry0, pt.entry_m);
  }

  // A frictionless sample goes where its ray now meets the surface (its rows drift with its weights).
  bool recast(int p, const Core& c, double min_dw = 1e-9) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    int tri;
    double wn[3];
    V3 x, u;
    if (!cast(pt.tool, c, pw.sample, &tri, wn, &x, &u)) return false;  // off the surface: it stays, and is let go
    double dw = tri != pw.tri ? 1.0 : 0.0;
    for (int i = 0; i < 3; ++i) dw = std::max(dw, std::fabs(wn[i] - pt.w[i]));
    if (dw <= min_dw) return false;
    move_sample(p, static_cast<std::uint32_t>(tri), wn);
    pw.u = u;
    return true;
  }

  // A one-row point's row where it is now: its push direction and the tool's (hand's) depth along it.
  void linearize_row(int p, const Core& c) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    V3 rest = V3::Zero();
    for (int i = 0; i < pt.num_nodes; ++i) rest += pt.w[i] * m_.rest(pt.node[i]);
    const V3 x = rest + pw.u;
    V3 n = direction(pt, x, c);
    if (n.dot(pt.normal) < 0 && pt.normal.squaredNorm() > 0) n = pt.normal;  // never flip through the core
    pt.normal = n;
    pw.x_lin = x;
    const double e = exit_along(hand_[pt.tool], x, n);
    pw.exit_hand = std::isfinite(e) ? e : -c.r;  // out of the tool's shadow: nothing pushes it (it is let go)
    const double d = exit_along(c, x, n);
    pt.depth_m = std::isfinite(d) ? d : -c.r;
  }

  // ======== the solve
  // out = A lam, matrix-free: point forces -> slot forces -> u_S = C_SS F_S -> rows. Also leaves fs, us, f_tool
  // and every point's displacement.
  void apply(const double* lam, double* out) noexcept {
    const int ns = w_.slots.num;
    std::fill(w_.fs.begin(), w_.fs.begin() + 3 * ns, 0.0);
    V3 ft[kMaxTools];
    for (auto& f : ft) f.setZero();
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      V3 f = pw.fade > 0 ? pt.force_N : V3::Zero();  // a fading point's load is known; the others' are lam
      for (int i = 0; i < pw.nrows; ++i) f += lam[pw.row[i]] * w_.b[static_cast<std::size_t>(pw.row[i])];
      for (int i = 0; i < pt.num_nodes; ++i)
        for (int k = 0; k < 3; ++k) w_.fs[static_cast<std::size_t>(3 * pt.slot[i] + k)] += pt.w[i] * f(k);
      ft[pt.tool] += f;
    }
    gemv(w_.slots.css, Slots::kLd, 3 * ns, 3 * ns, w_.fs.data(), w_.us.data());
    work_ += 9.0 * ns * ns;
    for (int t = 0; t < kMaxTools; ++t) w_.f_tool[static_cast<std::size_t>(t)] = ft[t];
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      V3 u = V3::Zero();
      for (int i = 0; i < pt.num_nodes; ++i) u += pt.w[i] * slot_u(pt.slot[i]);
      pw.u = u;
      const V3 v = u + ck_[pt.tool] * ft[pt.tool];
      for (int i = 0; i < pw.nrows; ++i) {
        const auto r = static_cast<std::size_t>(pw.row[i]);
        out[r] = w_.a[r].dot(v) + w_.eps[r] * lam[r];
      }
    }
  }

  bool afford(double w) noexcept {
    if (work_ + w <= budget_) return true;
    s_->status |= kOverBudget;
    return false;
  }

  // Iterative refinement of lam (warm: its current value) against the exact operator; false on a breakdown. A
  // stalled refinement (the rows drifted from the inverse) rebuilds the inverse once and goes on. Out of budget, it
  // stops with the last step's lam.
  bool refine() noexcept {
    const int n = w_.inv.n;
    apply(w_.lam.data(), w_.out.data());
    if (n == 0) return true;
    double scale = 1e-6 * m_.length_scale_m();
    for (int r = 0; r < n; ++r) scale = std::max(scale, std::fabs(w_.rhs[static_cast<std::size_t>(r)]));
    const double step_work = 9.0 * w_.slots.num * w_.slots.num + 2.0 * n * n;
    double prev = -1;
    for (int step = 0;; ++step) {
      double rn = 0;
      for (int r = 0; r < n; ++r) {
        const auto ri = static_cast<std::size_t>(r);
        w_.res[ri] = w_.rhs[ri] - w_.out[ri];
        rn = std::max(rn, std::fabs(w_.res[ri]));
      }
      if (!std::isfinite(rn)) return false;
      if (prev > 0) w_.last_contraction = std::max(w_.last_contraction, rn / prev);
      if (rn <= 1e-11 * scale) return true;
      if (step == kMaxRefineSteps) {  // stalled: rebuild the inverse from the exact system, go on
        if (refresh_inverse()) refreshed_ = true, ++s_->refreshes;
      }
      if (step >= 2 * kMaxRefineSteps) return rn <= 1e-6 * scale;
      if (step > 0 && !afford(step_work)) return true;
      prev = rn;
      w_.inv.apply(w_.res.data(), w_.delta.data());
      for (int r = 0; r < n; ++r) w_.lam[static_cast<std::size_t>(r)] += w_.delta[static_cast<std::size_t>(r)];
      apply(w_.lam.data(), w_.out.data());
      ++s_->refine_steps;
    }
  }

  // Rebuilds the inverse from the exact system (assembled from the slots' blocks), if the budget allows.
  bool refresh_inverse() noexcept {
    const int n = w_.inv.n;
    const double full = invert_work(n) + 9.0 * s_->num_points * s_->num_points;
    if (n == 0 || !afford(full)) return false;
    constexpr int ld = Inverse::kLd;
    double* a = w_.inv.aux;
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      for (int q = 0; q < s_->num_points; ++q) {
        const ContactPoint& qt = s_->points[static_cast<std::size_t>(q)];
        const PointWork& qw = w_.pw[static_cast<std::size_t>(q)];
        const M3 P = point_compliance(pt, qt);
        for (int i = 0; i < pw.nrows; ++i)
          for (int j = 0; j < qw.nrows; ++j) {
            const auto r = static_cast<std::size_t>(pw.row[i]), c = static_cast<std::size_t>(qw.row[j]);
            a[r * ld + c] = entry(P, w_.a[r], w_.b[c], pt.tool == qt.tool, pt.tool) + (r == c ? w_.eps[r] : 0.0);
          }
      }
    }
    work_ += full;
    if (!w_.inv.refresh()) return false;
    for (int p = 0; p < s_->num_points; ++p) {
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      if (pw.nrows > 0) {
        const auto r = static_cast<std::size_t>(pw.row[0]);
        pw.a_m = w_.a[r], pw.b_m = w_.b[r], pw.eps_m = w_.eps[r];
      }
      for (int i = 0; i < 3; ++i) pw.w_m[i] = pt.w[i];
    }
    w_.refresh_due = false;
    return true;
  }

  // A refinement that contracted slowly means the inverse has drifted from the rows: refresh it for the next tick,
  // within what is left of the budget.
  void maintain_inverse() noexcept {
    if (w_.inv.n > 0 && !refreshed_ && (w_.refresh_due || w_.last_contraction > kRefreshRatio) && refresh_inverse())
      ++s_->refreshes;
    w_.last_contraction = 0;
  }

  void point_forces() noexcept {
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      if (pw.fade > 0) continue;  // its force is set by its schedule
      V3 f = V3::Zero();
      for (int i = 0; i < pw.nrows; ++i) {
        const auto r = static_cast<std::size_t>(pw.row[i]);
        pw.lam[i] = w_.lam[r];
        f += w_.lam[r] * w_.b[r];
      }
      pt.force_N = f;
    }
  }

  // ======== points joining
  // The common part of a new point: push direction, entry depth, held or one row, zero force. `in` is its inward
  // rest normal (a sample's: its tool's axis).
  void enter(ContactPoint* pt, PointWork* pw, const Core& c, const V3& x, const V3& in) noexcept {
    const V3 n = pt->face ? in : push_dir(c, x, in);
    // A held point is held on the tool's surface, radially, so its depth is radial; a one-row point's is along n.
    double depth = exit_along(c, x, n);
    depth = std::isfinite(depth) ? std::max(depth, 0.0) : 0.0;
    const double entry = cfg_.entry_ticks > 0 ? depth : 0.0;
    pt->normal = n;
    pt->depth_m = depth;
    pt->entry_m = entry;
    pt->force_N.setZero();
    pw->entry0 = entry;
    pw->lam[0] = pw->lam[1] = pw->lam[2] = 0;
    pw->held = held_law_;
    pw->x_lin = x;
    pw->exit_hand = depth;
    pt->anchor = x - c.a + (depth - entry) * n;
    if (held_law_) pt->normal = held_normal(c, *pt);
    if (entry < depth) hard_entry_ = true;  // put on the surface at once: the solution changes
  }

  // Whether near node e, inside tool t by `depth`, enters it: a node is touched only from outside its surface,
  // and only as it comes in. A node whose surface faces away from the tool (the far side of a lobe the press has
  // squashed through, the linear model's inverted elements) would hook the tool; one found deep inside that was
  // inside at its last look too (or has none) is material the tool has gone round: pushing it out at once would
  // kick. Such nodes are left where they are
  // (ContactState::unheld_inside) until they are out of the tool. A tool in its first active tick takes what it is
  // in (a fixed tool placed into the surface).
  bool enters(std::size_t e, int t, double depth) noexcept {
    const std::uint32_t v = w_.near.node[e];
    const Core& c = cur_[t];
    // The side of the surface the tool touches from is its frame's (the inward normal where it first met the
    // surface, turning as it moves over it): a node whose outward normal is more than 120 degrees from that side is
    // on the far side. (Not the direction to the tool: a tool pressed deep meets the slope ahead of it from below.)
    const bool facing = m_.normal(v).dot(-w_.frame_ax[static_cast<std::size_t>(t)]) >= -0.5;
    const bool coming_in = w_.near.prev_slack[e] >= 0 || depth <= kEnterDepth * c.r || w_.active_ticks[t] <= 1;
    return facing && coming_in;
  }

  // Touchable nodes inside a tool that are not points join, in near-table order; then footprint samples.
  void add_entering() noexcept {
    Near& near = w_.near;
    for (int e = 0; e < near.num; ++e) {
      const auto ei = static_cast<std::size_t>(e);
      if (!(near.slack[ei] < 0)) continue;
      const std::uint32_t v = near.node[ei];
      if (w_.node_point[v] >= 0 || w_.left_tick[v] == w_.tick) continue;
      const V3 x = m_.rest(v) + near.u[ei];
      int tool = -1;
      double best = 0;
      for (int t = 0; t < nt_; ++t)
        if (active(t))
          if (const double d = std::sqrt(cur_[t].dist2(x)) - cur_[t].r; d < best) best = d, tool = t;
      if (tool < 0) continue;
      if (!enters(ei, tool, -best)) continue;
      ContactPoint pt;
      PointWork pw;
      pt.tool = static_cast<std::int8_t>(tool);
      pt.num_nodes = 1;
      pt.node[0] = v;
      pt.w[0] = 1;
      pw.u = near.u[ei];
      enter(&pt, &pw, cur_[tool], x, -m_.normal(v));
      add_point(pt, pw);
    }
    for (int t = 0; t < nt_; ++t) {
      if (!active(t) || !samples_on_[static_cast<std::size_t>(t)]) continue;
      const Core& c = cur_[t];
      for (int k = 0; k < kSamples; ++k) {
        if (covered(t, c, k)) continue;
        int tri;
        double wn[3];
        V3 x, u;
        const bool hit = cast(t, c, k, &tri, wn, &x, &u);
        const V3& ax = w_.frame_ax[static_cast<std::size_t>(t)];
        if (!hit) continue;
        if (!(exit_along(c, x, ax) > kSampleMinDepth * c.r)) continue;
        const bank::Triangle& tr = m_.triangle(static_cast<std::uint32_t>(tri));
        V3 xt[3];
        bool ok = true;
        for (int i = 0; i < 3; ++i) xt[i] = m_.rest(tr.v[i]) + node_u(tr.v[i], &ok);
        if (!ok || !intersects(c, xt)) continue;  // libccd's narrow phase confirms the tool meets the triangle
        ContactPoint pt;
        PointWork pw;
        pt.tool = static_cast<std::int8_t>(t);
        pt.face = true;
        pt.num_nodes = 3;
        for (int i = 0; i < 3; ++i) pt.node[i] = tr.v[i], pt.w[i] = wn[i];
        pw.tri = tri;
        pw.sample = k;
        pw.u = u;
        enter(&pt, &pw, c, x, ax);
        add_point(pt, pw);
      }
    }
  }

  // Whether sample k of tool t has its point (it moves with the tool: re-cast when frictionless, re-seated when
  // held), or left this tick (it does not come back the same tick).
  bool covered(int t, const Core& c, int k) const noexcept {
    (void)c;
    if (w_.sample_left[static_cast<std::size_t>(t)][static_cast<std::size_t>(k)] == w_.tick) return true;
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      if (pt.face && pt.tool == t && pw.sample == k && pw.fade == 0) return true;
    }
    return false;
  }

  // ======== points leaving, sliding, re-linearized
  static double slip_per_tick(double r) noexcept { return kSlipPerTick * r; }

  // Point p lets go over fade_ticks: its rows leave the system, and its force, a known load from now on, falls
  // linearly from what it is to zero.
  void start_fade(int p) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    pw.fade = 1;
    pw.fade_f0 = pt.force_N;
    pt.force_N = pw.fade_f0 * (1.0 - 1.0 / (fade_ticks() + 1));
    remove_rows(p);
    changed_ = true;
  }

  // Pulling points leave: all at once on the first passes, then one at a time (the most pulling first) if that
  // keeps changing the set. True when any left.
  bool release_pulling(bool one_at_a_time) noexcept {
    double fmax = 0;
    for (int p = 0; p < s_->num_points; ++p)
      fmax = std::max(fmax, s_->points[static_cast<std::size_t>(p)].force_N.norm());
    // A point that just came in at zero force sits at zero up to rounding (more, next to another point it nearly
    // repeats): it leaves only when it clearly pulls.
    const double tol = 1e-7 * fmax + 1e-300;
    int worst = -1;
    double worst_v = 0;
    bool any = false;
    for (int p = s_->num_points - 1; p >= 0; --p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const double fn = pt.force_N.dot(pt.normal);
      if (!(fn < -(pt.entry_m > 0 ? 1e-4 * fmax : tol))) continue;
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      if (pw.fade > 0) continue;  // already letting go
      // A held point that would pull while friction still holds a tangential force lets go of it over fade_ticks
      // (a stretched sticky point peeling off) instead of all at once.
      if (held_law_ && (pt.force_N - fn * pt.normal).norm() > 0.01 * fmax) {
        pt.force_N -= fn * pt.normal;  // what it applies from now on: its force less the pull
        start_fade(p);
        any = true;
        continue;
      }
      if (one_at_a_time) {
        if (-fn > worst_v) worst_v = -fn, worst = p;
        continue;
      }
      remove_point(p);
      any = true;
    }
    if (worst >= 0) remove_point(worst), any = true;
    return any;
  }

  // Friction by return mapping: a held point whose force is outside its cone (|f_t| > mu f_n) slides: its anchor
  // moves along the tool's surface against the tangential force, by what brings the force back onto the cone. The
  // slides of all such points are solved together (Newton on their excesses, linearized through the inverse: a slide
  // of q changes p's force by M_pq times it), so strongly coupled points converge in a pass or two; with more than
  // kNewtonPoints of them, or where the coupled step would not shrink every excess, one point at a time with its own
  // stiffness (Gauss-Seidel). Every slide updates the multipliers through the inverse's rows for the point (the
  // system is symmetric). True when any slid.
  bool slide_outside_cones() noexcept {
    if (!held_law_) return false;
    double fmax = 0;
    for (int p = 0; p < s_->num_points; ++p)
      fmax = std::max(fmax, s_->points[static_cast<std::size_t>(p)].force_N.norm());
    const double tol = kConeTol * fmax + 1e-300;
    constexpr int ld = Inverse::kLd;
    const int n = w_.inv.n;
    // The violators: excess, tangential direction.
    int vp[kNewtonPoints];
    V3 vt[kNewtonPoints];
    double ve[kNewtonPoints];
    int nv = 0;
    bool many = false, any = false;
    for (int p = 0; p < s_->num_points && !any; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      double e;
      V3 t;
      any = pw.held && pw.nrows == 3 && pw.fade == 0 && cone_excess(pt, pw, tol, false, &e, &t);
    }
    if (!any) return false;
    // The Newton set: the violators and every point that has slid this tick (it is on its cone: its slide is an
    // unknown too, or the coupled points converge one at a time, each undoing the other's slide).
    for (int p = 0; p < s_->num_points; ++p) {
      const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      if (!pw.held || pw.nrows != 3 || pw.fade > 0) continue;
      double e;
      V3 t;
      if (!cone_excess(pt, pw, tol, true, &e, &t)) continue;
      if (nv == kNewtonPoints) {
        many = true;
        break;
      }
      vp[nv] = p, vt[nv] = t, ve[nv] = e, ++nv;
    }
    if (nv == 0) return false;
    auto block = [&](int p, int q) {
      const PointWork& a = w_.pw[static_cast<std::size_t>(p)];
      const PointWork& b = w_.pw[static_cast<std::size_t>(q)];
      M3 k;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) k(i, j) = w_.inv.m[static_cast<std::ptrdiff_t>(a.row[i]) * ld + b.row[j]];
      return k;
    };
    double delta[kNewtonPoints];
    bool newton = !many;
    if (newton) {
      double kmat[kNewtonPoints * kNewtonPoints];
      V3 g[kNewtonPoints];
      for (int j = 0; j < nv; ++j) g[j] = slide_dir(vp[j], vt[j]);
      for (int i = 0; i < nv; ++i) {
        const V3& nrm = s_->points[static_cast<std::size_t>(vp[i])].normal;
        for (int j = 0; j < nv; ++j) {
          const V3 col = block(vp[i], vp[j]) * g[j];  // p_i's force per unit slide of p_j
          kmat[i * kNewtonPoints + j] = -(vt[i].dot(col) - mu_ * nrm.dot(col));
        }
      }
      int piv[kNewtonPoints];
      newton = invert(kmat, kNewtonPoints, nv, piv);
      work_ += 9.0 * nv * nv + static_cast<double>(nv) * nv * nv;
      for (int i = 0; newton && i < nv; ++i) {
        double d = 0;
        for (int j = 0; j < nv; ++j) d += kmat[i * kNewtonPoints + j] * ve[j];
        // A step that would slide a point back past where it was held this tick: one at a time instead.
        delta[i] = d;
        newton = std::isfinite(d) && d >= -w_.pw[static_cast<std::size_t>(vp[i])].slid;
      }
    }
    if (newton) {
      for (int i = 0; i < nv; ++i) slide(vp[i], vt[i], delta[i]);
    } else {
      for (int p = 0; p < s_->num_points; ++p) {  // Gauss-Seidel: each with the forces the slides before left
        PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
        if (!pw.held || pw.nrows != 3 || pw.fade > 0) continue;
        ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
        for (int k = 0; k < 3; ++k) pt.force_N(k) = w_.lam[static_cast<std::size_t>(pw.row[k])];
        double e;
        V3 t;
        if (!cone_excess(pt, pw, tol, false, &e, &t)) continue;
        const V3 col = block(p, p) * slide_dir(p, t);
        double kt = -(t.dot(col) - mu_ * pt.normal.dot(col));  // how fast its excess falls as it slides
        if (!(kt > 0)) kt = t.dot(block(p, p) * t);            // its own tangential stiffness (> 0: the inverse is SPD)
        if (kt > 0) slide(p, t, std::max(e / kt, -pw.slid));
      }
    }
    (void)n;
    point_forces();
    return true;
  }

  // Where held point p's anchor goes per unit slide against tangential direction t: along -t, and back onto the
  // tool's surface along its push direction (hold_at), to first order. Near the tool's equator (the push direction
  // along the surface) it is -t in the surface's tangent plane, as hold_at's radial fallback has it.
  V3 slide_dir(int p, const V3& t) const noexcept {
    const ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    const Core& c = cur_[pt.tool];
    const V3 y = c.a + pt.anchor;
    V3 m = y - c.closest(y);
    if (!(m.squaredNorm() > 1e-24)) return -t;
    m.normalize();
    const V3 n = direction(pt, y, c);
    const double mn = m.dot(n);
    if (std::fabs(mn) > 0.2) return -t + (m.dot(t) / mn) * n;
    return -(t - m.dot(t) * m);
  }

  // How far held point pt's force is off its cone, and its tangential direction. True when it must slide: outside
  // the cone by more than tol (and it has not slid its most this tick), or, when it slid this tick, inside by more
  // than tol (it slid too far, pushed by its neighbours' slides: it slides back, up to what it slid).
  // With `sliding`, also true for any point that slid this tick (unless it slid its most and is still outside).
  bool cone_excess(const ContactPoint& pt, const PointWork& pw, double tol, bool sliding, double* excess,
                   V3* dir) const noexcept {
    V3 f;
    for (int k = 0; k < 3; ++k) f(k) = w_.lam[static_cast<std::size_t>(pw.row[k])];
    const double fn = f.dot(pt.normal);
    const V3 ft = f - fn * pt.normal;  // a pulling point's cone is empty: it slides to no tangential force first
    const double ftn = ft.norm();
    const double e = ftn - mu_ * std::max(fn, 0.0);
    if (!(ftn > 0)) return false;
    const bool limited = pw.slid >= slip_per_tick(tools_[static_cast<std::size_t>(pt.tool)].radius_m);
    if (e > 0 && limited) return false;  // next tick
    if (!(e > tol) && !(pw.slid > 0 && (sliding || e < -tol))) return false;
    *excess = e;
    *dir = ft / ftn;
    return true;
  }

  // Slides held point p's anchor by `amount` against tangential direction t, back onto the tool's surface (inside
  // by what is left of its entry) along its push direction; its right-hand side and every multiplier follow.
  void slide(int p, const V3& t, double amount) noexcept {
    ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
    PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
    if (!afford(6.0 * w_.inv.n)) return;
    const Core& c = cur_[pt.tool];
    // At most slip_per_tick a tick: a point that friction would let go all at once (a stretched, sticky point
    // lifting off, or a lone point on the back of a tool that moves on) lets go over several ticks instead of
    // snapping back (a limit on slip speed, 25 cm/s for a 5 mm tool at 1 kHz: above any surgical slide).
    const double left = slip_per_tick(c.r) - pw.slid;
    if (amount > 0 && !(left > 0)) {
      s_->status |= kSlipLimited;
      return;
    }
    if (amount > left) amount = left, s_->status |= kSlipLimited;
    if (amount < -pw.slid) amount = -pw.slid;  // back at most to where it was held this tick
    pw.slid += amount;
    // Along the surface, then back onto it (inside by what is left of its entry) radially.
    const V3 anchor = hold_at(c, pt, c.a + pt.anchor - amount * t, pt.entry_m) - c.a;
    const V3 da = anchor - pt.anchor;
    pt.anchor = anchor;  // its cone's axis stays as the tick began (it moves on next tick): Newton's model holds
    pt.slip = true;
    pt.slip_dir = t;
    constexpr int ld = Inverse::kLd;
    const int n = w_.inv.n;
    for (int k = 0; k < 3; ++k) {
      w_.rhs[static_cast<std::size_t>(pw.row[k])] += da(k);
      const double* mr = w_.inv.m + static_cast<std::ptrdiff_t>(pw.row[k]) * ld;
      const double dk = da(k);
      for (int r = 0; r < n; ++r) w_.lam[static_cast<std::size_t>(r)] += mr[r] * dk;
    }
    work_ += 6.0 * n;
  }

  // One-row points where the solve has them now: on a curved tool the row, linearized where a point was, can leave
  // it off the tool's real surface after it moved; those off by more than kGeomTol radii (or whose push direction
  // turned) are linearized again where they are, and frictionless samples re-cast: Newton on the geometry. True
  // when any row changed.
  // `tol` (radii): the miss that triggers it (the first pass of a tick: kGeomTol; later ones only for a real miss).
  bool relinearize(double tol) noexcept {
    if (held_law_) return false;
    bool any = false;
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      if (pw.nrows == 0) continue;
      const Core& c = cur_[pt.tool];
      const bool moved = pt.face && recast(p, c, tol);  // weights moved by about tol radii' worth
      V3 rest = V3::Zero();
      for (int i = 0; i < pt.num_nodes; ++i) rest += pt.w[i] * m_.rest(pt.node[i]);
      const V3 x = rest + pw.u;
      const V3 d = direction(pt, x, c);
      const double e = exit_along(c, x, d);
      const double miss = (std::isfinite(e) ? e : -c.r) - pt.entry_m;
      if (!moved && std::fabs(miss) <= tol * c.r && (d - pt.normal).norm() <= kDirTol) continue;
      linearize_row(p, c);
      set_rows(p);
      any = true;
    }
    if (any) {
      restore_multipliers_from_lam();
      resync_drifted();
    }
    return any;
  }

  void restore_multipliers_from_lam() noexcept {
    for (int p = 0; p < s_->num_points; ++p) {
      PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      for (int i = 0; i < pw.nrows; ++i) pw.lam[i] = w_.lam[static_cast<std::size_t>(pw.row[i])];
    }
  }

  void restore_multipliers() noexcept {
    for (int p = 0; p < s_->num_points; ++p) {
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      for (int i = 0; i < pw.nrows; ++i) w_.lam[static_cast<std::size_t>(pw.row[i])] = pw.lam[i];
    }
  }

  void passes() noexcept {
    int geometry_passes = 0;
    for (int it = 0; it < cfg_.max_iterations; ++it) {
      s_->iterations = it + 1;
      changed_ = false;
      hard_entry_ = false;
      if (!refine()) {
        fail();
        return;
      }
      point_forces();
      if (s_->status & kOverBudget) return;
      evaluate_near();
      if (s_->status & kOverBudget) return;
      add_entering();
      // Held points outside their cones slide first (a pulling one's cone is empty: its tangential force goes,
      // so that it lets go with little force left); then pulling points leave.
      const bool slid = slide_outside_cones();
      if (slid) point_forces();
      const bool left = release_pulling(it >= 2);
      // Newton on the geometry: one pass a tick for what is off by rounding-level kGeomTol (the rest is next
      // tick's, the tool moving ~1e-2 radii a tick), more only for a real miss (kGeomPassTol).
      const bool moved = !left && !slid && geometry_passes < kGeometryPasses &&
                         relinearize(geometry_passes == 0 ? kGeomTol : kGeomPassTol);
      geometry_passes += moved;
      if (!left && !slid && !moved && !hard_entry_) {
        // New points joined at zero force: the solution stands (their rows are in, their forces 0); one more
        // operator application brings the new slots' displacements.
        if (changed_) {
          restore_multipliers();
          if (!refine()) fail();
          point_forces();
        }
        return;
      }
      restore_multipliers();
      if (slid) {  // the slide updated the multipliers through the inverse: keep them
        for (int p = 0; p < s_->num_points; ++p) {
          PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
          for (int i = 0; i < pw.nrows; ++i) pw.lam[i] = w_.lam[static_cast<std::size_t>(pw.row[i])];
        }
      }
      if (!afford(9.0 * w_.slots.num * w_.slots.num + 2.0 * w_.inv.n * w_.inv.n)) return;
    }
    s_->status |= kNotConverged;
  }

  void fail() noexcept {
    failed_ = true;
    s_->status |= kSolveFailed;
    while (s_->num_points > 0) remove_point(s_->num_points - 1);
    w_.inv.n = 0;
    for (auto& f : w_.f_tool) f.setZero();
  }

  // ======== outputs
  void finish() noexcept {
    for (int t = 0; t < kMaxTools; ++t) {
      ToolResult& tr = s_->tools[static_cast<std::size_t>(t)];
      tr = ToolResult{};
      if (t < nt_) tr.proxy_tip_m = proxy_core(t).a;
    }
    double ratio = 1;
    for (int p = 0; p < s_->num_points; ++p) {
      ContactPoint& pt = s_->points[static_cast<std::size_t>(p)];
      const PointWork& pw = w_.pw[static_cast<std::size_t>(p)];
      ratio = std::min(ratio, pw.info);
      pt.disp_m = pw.u;
      double h = 0;  // the point's local element size: the smallest of its nodes'
      for (int i = 0; i < pt.num_nodes; ++i)
        if (const double e = m_.local_edge_m(pt.node[i]); pt.w[i] > 0 && e > 0 && (h == 0 || e < h)) h = e;
      if (h > 0 && pw.u.norm() > kLinearDispLimit * h) s_->status |= kOutsideLinear;
      ToolResult& tr = s_->tools[static_cast<std::size_t>(pt.tool)];
      tr.force_N -= pt.force_N;
      ++tr.num_points;
      tr.indentation_m = std::max(tr.indentation_m, pw.u.norm());
      V3 rest = V3::Zero();
      for (int i = 0; i < pt.num_nodes; ++i) rest += pt.w[i] * m_.rest(pt.node[i]);
      const Core c = proxy_core(pt.tool);
      const double d = exit_along(c, rest + pw.u, pt.normal);
      pt.depth_m = std::isfinite(d) ? d : -c.r;
    }
    s_->min_pivot_ratio = ratio;
    // Nodes left inside a tool on purpose: not points, and inside as of their last evaluation (see enters; and a node
    // that would pull if held, the rest of the contact holding it in).
    // The surface near the tools, too, as last evaluated: beyond the linear regime wherever any of it moved more than
    // kLinearDispLimit element sizes (with no point left, the material a tool went round still says so).
    int inside = 0;
    for (int e = 0; e < w_.near.num; ++e) {
      const auto ei = static_cast<std::size_t>(e);
      const std::uint32_t v = w_.near.node[ei];
      const double sl = w_.near.slack[ei];  // -inf: not looked at since a tool (re)appeared
      if (sl < -1e-6 * m_.length_scale_m() && std::isfinite(sl) && w_.node_point[v] < 0) ++inside;
      const double h = m_.local_edge_m(v);
      if (h > 0 && w_.near.u[ei].norm() > kLinearDispLimit * h) s_->status |= kOutsideLinear;
    }
    s_->unheld_inside = inside;
    s_->num_near = w_.near.num;
    s_->num_slots = w_.slots.num;
    s_->work = work_ + reads_ * kBlockReadWork;
  }

  const ContactModel& m_;
  const ContactConfig& cfg_;
  const std::array<ToolSpec, kMaxTools>& tools_;
  const std::array<bool, kMaxTools>& samples_on_;
  int nt_;
  std::span<const ToolPose> poses_;
  ContactState* s_;
  Scratch& w_;
  Core hand_[kMaxTools]{};
  Core proxy_[kMaxTools]{};  // where this tick is linearized (last tick's forces)
  Core cur_[kMaxTools]{};    // as of this pass's forces
  double ck_[kMaxTools]{};   // coupling compliance, m/N (0: none)
  double budget_;
  double mu_;
  bool held_law_;
  double work_ = 0;
  double reads_ = 0;
  double moved_ = 0;  // how far the surface near a tool can have moved (the samples' cull)
  bool changed_ = false;
  bool hard_entry_ = false;
  bool failed_ = false;
  bool refreshed_ = false;  // the inverse was rebuilt this tick
};

}  // namespace

void run_step(const StepInputs& in, std::span<const ToolPose> poses, ContactState* s) noexcept {
  Step(in, poses, s).run();
}

}  // namespace tensorhap::rt::detail
