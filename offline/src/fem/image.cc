#include "tensorhap/fem/image.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "image_detail.h"
#include "tensorhap/util/error.h"

namespace tensorhap::fem {

Image3D read_image(const std::filesystem::path& path) {
  const std::string name = path.string();
  const std::string ext = image_detail::lower(path.extension().string());
  const std::string bytes = image_detail::read_file(path);
  const std::filesystem::path dir = path.parent_path();
  if (ext == ".nrrd" || ext == ".nhdr") return read_nrrd(bytes, name, dir);
  if (ext == ".mhd" || ext == ".mha") return read_metaimage(bytes, name, dir);
  if (bytes.starts_with("NRRD")) return read_nrrd(bytes, name, dir);  // unusual extension, recognisable content
  throw InputError(where(name, 0, "unknown image format '" + ext + "' (expected .nrrd, .nhdr, .mhd or .mha)"));
}

double Image3D::sample(const Eigen::Vector3d& p, bool* outside) const {
  const std::size_t n =
      dims[0] < 1 || dims[1] < 1 || dims[2] < 1
          ? 0
          : static_cast<std::size_t>(dims[0]) * static_cast<std::size_t>(dims[1]) * static_cast<std::size_t>(dims[2]);
  if (n == 0 || data.size() != n)
    throw std::invalid_argument("Image3D::sample: dims " + image_detail::dims_text(dims) + " do not match " +
                                std::to_string(data.size()) + " voxels");
  if (!p.allFinite()) throw std::invalid_argument("Image3D::sample: the point is not finite");
  // The inverse is recomputed per call: Image3D is a plain struct that callers may edit, and a 3x3 inverse is
  // cheap next to anything done with the sample.
  const Eigen::Vector3d c = directions.inverse() * (p - origin);
  // A point on the border must not count as outside because of rounding in the inverse.
  constexpr double kTol = 1e-6;
  std::array<std::size_t, 3> lo{}, step{};
  std::array<double, 3> t{};
  bool out = false;
  for (int a = 0; a < 3; ++a) {
    if (std::isnan(c[a])) throw std::invalid_argument("Image3D::sample: the point is too far from the image");
    const double hi = dims[a] - 1;
    if (c[a] < -kTol || c[a] > hi + kTol) out = true;
    const double x = std::clamp(c[a], 0.0, hi);
    // Cell [lo, lo+1] with lo <= dims-2, so x == hi interpolates with t == 1; a size-1 axis uses voxel 0 only.
    const int l = std::min(static_cast<int>(x), std::max(dims[a] - 2, 0));
    lo[a] = static_cast<std::size_t>(l);
    t[a] = x - l;
    step[a] = dims[a] > 1 ? 1 : 0;
  }
  const std::size_t nx = static_cast<std::size_t>(dims[0]), nxy = nx * static_cast<std::size_t>(dims[1]);
  double v = 0;
  for (int corner = 0; corner < 8; ++corner) {
    double w = 1;
    std::size_t idx = 0;
    const std::size_t stride[3] = {1, nx, nxy};
    for (int a = 0; a < 3; ++a) {
      const bool up = (corner >> a) & 1;
      w *= up ? t[a] : 1 - t[a];
      idx += (lo[a] + (up ? step[a] : 0)) * stride[a];
    }
    if (w != 0) v += w * data[idx];
  }
  if (outside) *outside = out;
  return v;
}

TransferFunction::TransferFunction(std::vector<Point> points, const std::string& context) : points_(std::move(points)) {
  using image_detail::fmt;
  if (points_.empty()) throw InputError(context + ": needs at least one point (grey, E, nu)");
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const Point& q = points_[i];
    const std::string at = context + "[" + std::to_string(i) + "]: ";
    if (!std::isfinite(q.grey)) throw InputError(at + "grey = " + fmt(q.grey) + " must be finite");
    if (i > 0 && !(q.grey > points_[i - 1].grey))
      throw InputError(at + "grey = " + fmt(q.grey) + " must be > the previous point's grey " +
                       fmt(points_[i - 1].grey) + " (grey levels strictly increasing)");
    if (!std::isfinite(q.youngs_pa)) throw InputError(at + "E = " + fmt(q.youngs_pa) + " must be finite");
    if (!(q.youngs_pa > 0)) throw InputError(at + "E = " + fmt(q.youngs_pa) + " must be > 0");
    if (!std::isfinite(q.poisson)) throw InputError(at + "nu = " + fmt(q.poisson) + " must be finite");
    if (!(q.poisson > -1)) throw InputError(at + "nu = " + fmt(q.poisson) + " must be > -1");
    if (!(q.poisson < 0.5)) throw InputError(at + "nu = " + fmt(q.poisson) + " must be < 0.5");
  }
}

void TransferFunction::evaluate(double grey, double* youngs_pa, double* poisson) const {
  if (points_.empty()) throw std::logic_error("TransferFunction::evaluate: no points (default-constructed)");
  if (std::isnan(grey)) throw std::invalid_argument("TransferFunction::evaluate: grey is NaN");
  double e, nu;
  if (grey <= points_.front().grey) {
    e = points_.front().youngs_pa;
    nu = points_.front().poisson;
  } else if (grey >= points_.back().grey) {
    e = points_.back().youngs_pa;
    nu = points_.back().poisson;
  } else {
    // First point above grey; the one before it is at or below (both exist: grey is strictly inside the table).
    const auto hi =
        std::upper_bound(points_.begin(), points_.end(), grey, [](double g, const Point& q) { return g < q.grey; });
    const Point& b = *hi;
    const Point& a = *(hi - 1);
    const double s = (grey - a.grey) / (b.grey - a.grey);
    e = a.youngs_pa + s * (b.youngs_pa - a.youngs_pa);
    nu = a.poisson + s * (b.poisson - a.poisson);
  }
  if (youngs_pa) *youngs_pa = e;
  if (poisson) *poisson = nu;
}

}  // namespace tensorhap::fem
