// A scene: which mesh, which material, what holds the organ, what a tool may touch and what the bank stores.
// Parsed from TOML (config/scenes/*.toml; the keys are documented in docs/scene.md).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "tensorhap/bank/format.h"
#include "tensorhap/fem/image.h"

namespace tensorhap::scene {

/// A set of nodes, resolved against the mesh later. Coordinates in m (SI), after the mesh unit and scale.
struct Region {
  enum class Kind { kAll, kSurface, kNodes, kBox, kSphere, kTag, kFacing };
  Kind kind = Kind::kSurface;
  std::vector<std::int64_t> nodes;  ///< kNodes: 0-based positions in the mesh file's node list
  Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();  ///< kBox
  Eigen::Vector3d center = Eigen::Vector3d::Zero();                              ///< kSphere
  double radius = 0;                                                             ///< kSphere
  std::int32_t tag = 0;  ///< kTag: nodes of the file's triangles (and tets) carrying this tag
  std::string tag_name;  ///< kTag by name ($PhysicalNames), resolved to `tag` against the mesh
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  ///< kFacing: unit direction
  double min_cos = 0.5;  ///< kFacing: surface nodes whose outward normal n has n.direction >= min_cos
  std::string where;     ///< "scene.toml:12" for messages
};

struct Spring {
  Region region;
  double k_n_per_m = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  ///< normalized on load
};

struct TagMaterial {
  std::int32_t tag = 0;
  double youngs_pa = 0, poisson = 0;
  std::string where;
};

struct Material {
  double youngs_pa = 0;  ///< uniform default
  double poisson = 0;
  std::vector<TagMaterial> per_tag;  ///< element-wise overrides by tet tag
  // Non-homogeneous elasticity from a grey-level image, sampled at nodes (overrides the uniform value).
  std::optional<std::filesystem::path> image;
  double image_to_m = 1.0;  ///< image coordinate unit, in m
  fem::TransferFunction transfer;
};

struct Scene {
  std::filesystem::path path;  ///< the TOML file
  std::string name;
  std::filesystem::path mesh_file;  ///< resolved relative to the scene file
  double mesh_to_m = 1.0;           ///< unit factor times scale
  bool fix_orientation = false;
  Material material;
  std::vector<Region> fixed;
  std::vector<Spring> springs;
  Region touchable;              ///< default: the whole surface
  bool store_all_nodes = false;  ///< storage.nodes = "all" (else "surface")
  std::optional<Region> store_extra;
  double threshold = 1e-2;  // meets 1% RMS displacement, 0.5% force on liver_fine (docs/benchmarks.md)
  bank::Precision precision = bank::Precision::kFloat64;
  int check_samples = 6;  ///< sampled contacts the builder uses to report the pruning error
  std::uint64_t check_seed = 1;
};

/// Parses and validates a scene file. Throws tensorhap::InputError "scene.toml:LINE: what" for syntax errors,
/// unknown keys (typos are never ignored), wrong types and values out of range.
Scene load_scene(const std::filesystem::path& path);
/// Same, from text (tests, fuzzing); `path` names the file in messages and resolves relative paths.
Scene parse_scene(const std::string& text, const std::filesystem::path& path);

/// Length unit name -> metres ("m", "cm", "mm"); throws InputError for others.
double unit_to_m(const std::string& unit, const std::string& where);

}  // namespace tensorhap::scene
