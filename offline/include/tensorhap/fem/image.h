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
/// Coordinates are in the image's own length unit (the scene says which). Anatomical spaces (NRRD "space: LPS",
/// MetaImage AnatomicalOrientation) are NOT converted: coordinates are used exactly as the file writes them, so the
/// mesh must be in the same frame as the image.
struct Image3D {
  std::array<int, 3> dims{0, 0, 0};
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Matrix3d directions = Eigen::Matrix3d::Identity();
  std::vector<float> data;  ///< grey values converted to float
  std::string source;

  /// Trilinear interpolation at point p (image units), voxel centres at integer indices; exact for fields linear in
  /// p. Points outside the voxel-centre grid are clamped to its border; `outside`, when given, is set to whether
  /// clamping happened (beyond 1e-6 voxel, so border points are not "outside" by rounding). An axis of size 1 is
  /// constant along it. Throws std::invalid_argument if dims and data disagree or p is not finite.
  double sample(const Eigen::Vector3d& p, bool* outside = nullptr) const;
};

/// .nrrd (attached data) or .nhdr (detached "data file:"), encodings raw, gzip and ascii, types (u)int8/16/32 and
/// float/double, little or big endian, "space directions"/"spacings" and "space origin". .mhd/.mha (MetaImage:
/// DimSize, ElementType, ElementSpacing, Offset, TransformMatrix, ElementDataFile, BinaryDataByteOrderMSB).
/// Throws tensorhap::InputError ("file:line: what") on anything malformed or when the data is short.
///
/// Details. Only scalar 3D images (NRRD dimension 3, MetaImage NDims 3, one channel), at most 2^30 voxels.
/// NRRD: NRRD0001..5; every standard type spelling (uchar, unsigned char, uint8, uint8_t, short, int16, ...,
/// (u)int64, float, double); encodings raw, gzip/gz, ascii/txt/text, hex (not bzip2); "endian" is required for
/// multi-byte binary data; "space directions" (no "none" axis) or "spacings" (not both; neither = unit voxels);
/// "space"/"space dimension" must be 3D; "kinds" must be domain/space; "line skip", "byte skip" (-1 = data at the
/// end of the file, raw only; with gzip it counts decompressed bytes); "data file" is a single file, relative to
/// the header's directory (LIST and slice patterns are refused). '#' comments and key:=value lines are ignored, as
/// are fields that carry no geometry (content, units, ...).
/// MetaImage: ElementType MET_(U)CHAR/SHORT/INT/LONG/LONG_LONG, MET_FLOAT, MET_DOUBLE; ElementSpacing; Offset =
/// Origin = Position; TransformMatrix = Rotation = Orientation (9 numbers, ITK order: numbers 3a..3a+2 are the
/// direction cosines of axis a), directions = R * diag(spacing); BinaryDataByteOrderMSB / ElementByteOrderMSB;
/// BinaryData = False (ascii); CompressedData = True (zlib or gzip); HeaderSize (detached files; -1 = at the end);
/// ElementDataFile = LOCAL (data right after that line, which ends the header) or one file name.
/// Compressed data is inflated only up to what the header's dims need, so a decompression bomb cannot exhaust
/// memory. Voxel values must be finite and fit a float. Short data is reported as
/// "file: data holds 1000 bytes, dims 10x10x10 of uint16 need 2000" (file = the data file when detached).
Image3D read_image(const std::filesystem::path& path);

/// Parsers on memory, for tests and fuzzing. `base_dir` resolves detached data files (ignored when attached).
Image3D read_nrrd(std::string_view bytes, const std::string& name, const std::filesystem::path& base_dir);
Image3D read_metaimage(std::string_view bytes, const std::string& name, const std::filesystem::path& base_dir);

/// Piecewise-linear grey -> (E [Pa], nu), clamped to the end values outside the table. Points sorted by grey,
/// at least one. Throws InputError if E <= 0, nu outside (-1, 0.5) or grey values not strictly increasing (or any
/// value is not finite); the message starts with `where` and names the point:
/// "scene.toml: material.image.transfer[2]: nu = 0.5 must be < 0.5".
class TransferFunction {
 public:
  struct Point {
    double grey, youngs_pa, poisson;
  };
  TransferFunction() = default;
  explicit TransferFunction(std::vector<Point> points, const std::string& where = "transfer function");
  /// E and nu at a grey level; either output may be null. Throws std::logic_error on a default-constructed
  /// (empty) function and std::invalid_argument on a NaN grey.
  void evaluate(double grey, double* youngs_pa, double* poisson) const;
  const std::vector<Point>& points() const { return points_; }

 private:
  std::vector<Point> points_;
};

}  // namespace tensorhap::fem
