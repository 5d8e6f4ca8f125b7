// Geometric and topological checks of a tet mesh, quality statistics, and orientation repair.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::mesh {

struct QualityStats {
  double min_dihedral_deg = 0;   ///< smallest dihedral angle over all tets
  double max_dihedral_deg = 0;   ///< largest dihedral angle over all tets
  double max_aspect_ratio = 0;   ///< largest aspect ratio (longest edge / (2*sqrt(6)*inradius); 1 for regular)
  double mean_aspect_ratio = 0;
  std::size_t slivers = 0;       ///< tets with min dihedral < sliver_dihedral_deg
  double min_volume = 0, max_volume = 0, total_volume = 0;  ///< signed volumes, file units cubed
  double min_edge = 0, max_edge = 0;                         ///< file units
};

struct CheckOptions {
  double sliver_dihedral_deg = 5.0;  ///< a tet with a smaller dihedral angle counts as a sliver
  double zero_volume_rel = 1e-12;    ///< |V| < zero_volume_rel * (mean edge)^3 counts as zero volume
  std::size_t max_listed = 10;       ///< how many offending elements each message names
};

struct CheckReport {
  std::size_t inverted = 0;           ///< negative signed volume (and not zero)
  std::size_t zero_volume = 0;        ///< |V| below the threshold
  std::size_t orphan_nodes = 0;       ///< nodes used by no tet (they are left out of the model)
  std::size_t nonmanifold_faces = 0;  ///< faces shared by more than two tets
  std::size_t nonmanifold_edges = 0;  ///< boundary edges used by other than two boundary faces
  std::size_t duplicate_tets = 0;     ///< tets with a repeated node or the same node set as another tet
  std::vector<std::string> errors;    ///< one line each, naming the element: makes the mesh unusable
  std::vector<std::string> warnings;  ///< one line each: usable but worth knowing (orphans, slivers, ...)
  std::vector<bool> orphan;           ///< per node: used by no tet
  QualityStats quality;
  bool ok() const { return errors.empty(); }
};

/// Checks the mesh. Never throws on bad geometry: everything lands in the report.
CheckReport check_mesh(const Mesh& m, const CheckOptions& opt = {});

/// If every non-degenerate tet is inverted, or some are: flips (swaps v[2],v[3]) each inverted tet so that all
/// have positive volume, and returns how many were flipped. Zero-volume tets are left alone.
std::size_t fix_orientation(Mesh& m, const CheckOptions& opt = {});

/// Signed volume of tet e (positive when v1-v0, v2-v0, v3-v0 is right-handed).
double signed_volume(const Mesh& m, std::size_t e);

}  // namespace tensorhap::mesh
