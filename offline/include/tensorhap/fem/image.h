// 3D grey-level images (NRRD, MetaImage raw + header) and the grey -> (E, nu) transfer function that sets
// non-homogeneous elasticity.
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace tensorhap::fem {

/// A scalar 3D image. Voxel (i,j,k) is data[i + dims[0]*(j + dims[1]*k)] and sits at
/// origin + directions * (i,j,k)^T (the columns of `directions` are the voxel steps; spacing included).
/// Coordinates are in the image's own length unit (the scene says which).
struct Image3D {
  std::array<int, 3> dims{0, 0, 0};
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Matrix3d directions = Eigen::Matrix3d::Identity();
  std::vector<float> data;  ///< grey values converted to float
  std::string source;

  /// Trilinear interpolation at point p (image units). Points outside the voxel-centre grid are clamped to its
  /// border; `outside`, when given, is set to whether clamping happened.
  double sample(const Eigen::Vector3d& p, bool* outside = nullptr) const;
};

/// .nrrd (attached data) or .nhdr (detached "data file:"), encodings raw, gzip and ascii, types (u)int8/16/32 and
/// float/double, little or big endian, "space directions"/"spacings" and "space origin". .mhd/.mha (MetaImage:
/// DimSize, ElementType, ElementSpacing, Offset, TransformMatrix, ElementDataFile, BinaryDataByteOrderMSB).
/// Throws tensorhap::InputError ("file:line: what") on anything malformed or when the data is short.
Image3D read_image(const std::filesystem::path& path);

/// Parsers on memory, for tests and fuzzing. `base_dir` resolves detached data files (ignored when attached).
Image3D read_nrrd(std::string_view bytes, const std::string& name, const std::filesystem::path& base_dir);
Image3D read_metaimage(std::string_view bytes, const std::string& name, const std::filesystem::path& base_dir);

/// Piecewise-linear grey -> (E [Pa], nu), clamped to the end values outside the table. Points sorted by grey,
/// at least one. Throws InputError if E <= 0, nu outside (-1, 0.5) or grey values not strictly increasing.
class TransferFunction {
 public:
  struct Point {
    double grey, youngs_pa, poisson;
  };
  TransferFunction() = default;
  explicit TransferFunction(std::vector<Point> points, const std::string& where = "transfer function");
  /// E and nu at a grey level.
  void evaluate(double grey, double* youngs_pa, double* poisson) const;
  const std::vector<Point>& points() const { return points_; }

 private:
  std::vector<Point> points_;
};

}  // namespace tensorhap::fem
