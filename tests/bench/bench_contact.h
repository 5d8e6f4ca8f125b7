// What tensorhap-bench-tick and tensorhap-bench-tradeoff share on the contact side: running on a SCHED_FIFO thread,
// the organ's upward rest surface, the probe's circular path on its flattest touchable spot, the law names, and
// the device whose Jacobian and mount the timed tick uses.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "bench_common.h"
#include "tensorhap/rt/contact.h"
#include "tensorhap/rt/device.h"
#include "tensorhap/rt/histogram.h"
#include "tensorhap/rt/rt_env.h"

namespace tensorhap::bench {

using V3 = Eigen::Vector3d;

inline constexpr double kSpeed_m_s = 0.05;  // probe sliding speed
inline constexpr double kPathRadius_m = 0.004;
inline constexpr double kTick_s = 1e-3;

/// From a LatencyHistogram (percentiles are bucket upper bounds, <= 1.6 % above the true value; min/max exact).
inline Summary summarize(const rt::LatencyHistogram& h) {
  Summary s;
  s.n = h.count();
  s.min = static_cast<double>(h.min());
  s.max = static_cast<double>(h.max());
  s.p50 = static_cast<double>(h.percentile(50));
  s.p99 = static_cast<double>(h.percentile(99));
  s.p999 = static_cast<double>(h.percentile(99.9));
  s.mean = h.mean();
  return s;
}

// ---- running on a real-time thread ----------------------------------------------------------------------------------
struct RtThreadInfo {
  bool fifo = false, pinned = false, locked = false;
  std::string note;
};

/// Runs `fn` on a new thread pinned to `cpu` (when >= 0) at SCHED_FIFO `priority` when permitted.
inline RtThreadInfo run_rt(int cpu, int priority, const std::function<void()>& fn) {
  RtThreadInfo info;
  std::thread t([&] {
    if (cpu >= 0) {
      const rt::RtStatus a = rt::set_thread_affinity(cpu);
      info.pinned = a.ok;
      if (!a.ok) info.note += a.message + "; ";
    }
    const rt::RtStatus f = rt::configure_sched_fifo(priority);
    info.fifo = f.ok;
    if (!f.ok) info.note += f.message + " (SCHED_OTHER instead); ";
    rt::prefault_stack(256 * 1024);
    fn();
  });
  t.join();
  return info;
}

// ---- the organ's surface ------------------------------------------------------------------------------------------
/// Heights of the upward-facing rest surface under a point (max over triangles whose xy projection holds it).
class Surface {
 public:
  explicit Surface(const rt::ContactModel& m) : m_(m) {
    for (std::uint32_t t = 0; t < m.num_triangles(); ++t)
      if (m.triangle_normal(t).z() > 0.05) up_.push_back(t);
  }
  bool height(double x, double y, double* z, double* nz = nullptr) const {
    bool found = false;
    for (std::uint32_t t : up_) {
      const bank::Triangle& tr = m_.triangle(t);
      const V3& a = m_.rest(tr.v[0]);
      const V3& b = m_.rest(tr.v[1]);
      const V3& c = m_.rest(tr.v[2]);
      const double d = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
      if (std::fabs(d) < 1e-14) continue;
      const double l1 = ((x - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (y - a.y())) / d;
      const double l2 = ((b.x() - a.x()) * (y - a.y()) - (x - a.x()) * (b.y() - a.y())) / d;
      const double l0 = 1 - l1 - l2;
      if (l0 < -1e-9 || l1 < -1e-9 || l2 < -1e-9) continue;
      const double h = l0 * a.z() + l1 * b.z() + l2 * c.z();
      if (!found || h > *z) {
        *z = h;
        if (nz) *nz = m_.triangle_normal(t).z();
        found = true;
      }
    }
    return found;
  }

 private:
  const rt::ContactModel& m_;
  std::vector<std::uint32_t> up_;
};

/// The probe's path: a circle of kPathRadius_m around (cx, cy), one sample per tick at kSpeed_m_s, with the rest
/// surface height under each sample.
struct Path {
  double cx = 0, cy = 0, hc = 0;
  std::vector<V3> surf;  // (x, y, surface z)
  V3 at(std::size_t tick) const { return surf[tick % surf.size()]; }
};

inline Path make_path(const Surface& s, double cx, double cy) {
  Path p;
  p.cx = cx, p.cy = cy;
  if (!s.height(cx, cy, &p.hc)) throw std::runtime_error("no upward surface under the probe's path centre");
  const auto n = static_cast<std::size_t>(std::lround(2 * M_PI * kPathRadius_m / (kSpeed_m_s * kTick_s)));
  for (std::size_t k = 0; k < n; ++k) {
    const double th = 2 * M_PI * static_cast<double>(k) / static_cast<double>(n);
    const double x = cx + kPathRadius_m * std::cos(th), y = cy + kPathRadius_m * std::sin(th);
    double z = p.hc;
    if (!s.height(x, y, &z)) throw std::runtime_error("no upward surface under the probe's path");
    p.surf.emplace_back(x, y, z);
  }
  return p;
}

/// The flattest upward-facing touchable stored node whose rest position `allowed` accepts, as the centre of a path:
/// the largest height change on two circles around it (the path's and 6 mm wider) is smallest, and every sample
/// there is upward-facing (nz > 0.7). False when no node qualifies.
inline bool flattest_spot(const rt::ContactModel& m, const Surface& s, const std::function<bool(const V3&)>& allowed,
                          V3* centre) {
  double best = std::numeric_limits<double>::infinity();
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
    if (m.candidate(k) < 0 || m.normal(k).z() < 0.85) continue;
    const V3& c = m.rest(k);
    if (!allowed(c)) continue;
    double hc = 0;
    if (!s.height(c.x(), c.y(), &hc)) continue;
    double score = 0;
    bool ok = true;
    for (double rad : {kPathRadius_m, kPathRadius_m + 0.006}) {
      for (int i = 0; i < 24 && ok; ++i) {
        const double th = 2 * M_PI * i / 24.0;
        double h = 0, nz = 0;
        ok = s.height(c.x() + rad * std::cos(th), c.y() + rad * std::sin(th), &h, &nz) && nz > 0.7;
        score = std::max(score, std::fabs(h - hc));
      }
    }
    if (ok && score < best) best = score, *centre = c;
  }
  return std::isfinite(best);
}

inline const char* law_name(rt::ContactLaw l) {
  switch (l) {
    case rt::ContactLaw::kSticky:
      return "sticky";
    case rt::ContactLaw::kCoulomb:
      return "coulomb";
    default:
      return "frictionless";
  }
}

/// The default Phantom at home: its Jacobian, and the mount from device to scene the timed tick maps forces with.
struct Rig {
  std::unique_ptr<rt::Device> device;
  rt::Mat3 J = rt::Mat3::Identity();
  rt::Mat3 R = rt::Mat3::Identity();  // scene from device
};

inline Rig make_rig() {
  Rig r;
  r.device = rt::make_device(rt::default_phantom_config());
  V3 x;
  r.device->forward(V3::Zero(), &x, &r.J);
  r.R << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // device y up -> scene z, device z (toward the user) -> scene -y
  return r;
}

}  // namespace tensorhap::bench
