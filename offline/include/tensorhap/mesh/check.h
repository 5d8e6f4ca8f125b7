// Geometric and topological checks of a tet mesh, quality statistics, and orientation repair.
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::mesh {

/// Quality over the tets with valid, distinct, finite nodes. Angles and aspect ratios ignore orientation and skip
/// zero-volume tets (they are errors anyway); volumes and edges include them. All zero when no tet qualifies.
struct QualityStats {
  static constexpr std::size_t npos = std::numeric_limits<std::size_t>::max();

  double min_dihedral_deg = 0;  ///< smallest dihedral angle over all tets
  double max_dihedral_deg = 0;  ///< largest dihedral angle over all tets
  double max_aspect_ratio = 0;  ///< largest aspect ratio (longest edge / (2*sqrt(6)*inradius); 1 for regular)
  double mean_aspect_ratio = 0;
  std::size_t slivers = 0;                                  ///< tets with min dihedral < sliver_dihedral_deg
  double min_volume = 0, max_volume = 0, total_volume = 0;  ///< signed volumes, file units cubed
  double min_edge = 0, max_edge = 0;                        ///< file units
  std::size_t min_dihedral_element = npos;                  ///< the tet with min_dihedral_deg (the worst sliver)
  std::size_t max_aspect_element = npos;                    ///< the tet with max_aspect_ratio
};

struct CheckOptions {
  double sliver_dihedral_deg = 5.0;  ///< a tet with a smaller dihedral angle counts as a sliver
  /// |V| < zero_volume_rel * (mean edge length of that tet)^3 counts as zero volume. Per tet, so the test depends
  /// on shape only: neither the file's unit nor grading of the mesh matters.
  double zero_volume_rel = 1e-12;
  std::size_t max_listed = 10;  ///< how many offending elements each message names
};

struct CheckReport {
  std::size_t inverted = 0;             ///< negative signed volume (and not zero)
  std::size_t positive = 0;             ///< positive signed volume (and not zero)
  std::size_t zero_volume = 0;          ///< |V| below the threshold
  std::size_t orphan_nodes = 0;         ///< nodes used by no tet (they are left out of the model)
  std::size_t nonmanifold_faces = 0;    ///< faces shared by more than two tets
  std::size_t nonmanifold_edges = 0;    ///< boundary edges used by other than two boundary faces
  std::size_t duplicate_tets = 0;       ///< tets with a repeated node or the same node set as another tet
  std::size_t out_of_range = 0;         ///< tets referencing a node index >= num_nodes()
  std::size_t nonfinite_nodes = 0;      ///< nodes with a NaN or infinite coordinate
  std::size_t boundary_faces = 0;       ///< faces in exactly one tet
  std::size_t boundary_components = 0;  ///< connected pieces of the boundary (edge-connected)
  std::size_t bodies = 0;               ///< connected pieces of the mesh (tets joined through faces)
  std::size_t pinched_nodes = 0;        ///< boundary nodes where separate sheets of the boundary touch (warning)
  std::vector<std::string> errors;      ///< one line each, naming the element: makes the mesh unusable
  std::vector<std::string> warnings;    ///< one line each: usable but worth knowing (orphans, slivers, ...)
  std::vector<bool> orphan;             ///< per node: used by no tet
  QualityStats quality;
  bool ok() const { return errors.empty(); }
  /// Some tets inverted, others positive: fix_orientation still flips per tet, but the caller should say so.
  bool mixed_orientation() const { return inverted > 0 && positive > 0; }
};

/// Checks the mesh. Never throws on bad geometry: everything lands in the report.
///
/// Errors (the builder refuses the mesh): no tets; node_ids/tet_ids/tet_tags (when non-empty) not one per
/// node/tet; non-finite coordinates; node indices out of range; a repeated node in a tet; two tets with the same
/// node set; inverted tets (unless the caller ran fix_orientation first: the builder does so only with
/// --fix-orientation); zero-volume tets; faces shared by more than two tets; boundary edges not in exactly two
/// boundary faces ("open boundary" / "non-manifold boundary edge"). Each offending element is a line of its own,
/// at most max_listed per kind followed by "... and N more ...".
/// Warnings: orphan nodes, slivers, a boundary of several components (several bodies or cavities), pinched
/// boundary nodes (two parts of the surface touching at a node only).
/// Tets with out-of-range or repeated nodes, and the later copy of a duplicate, take no part in the later checks,
/// so one fault is not reported again as a cascade of others. O(n log n) in the number of tets.
CheckReport check_mesh(const Mesh& m, const CheckOptions& opt = {});

/// What fix_orientation did.
struct OrientationFix {
  std::size_t flipped = 0;    ///< inverted tets, now positive
  std::size_t positive = 0;   ///< tets that were already positive
  std::size_t untouched = 0;  ///< zero-volume tets and tets with out-of-range, repeated or non-finite nodes
  std::size_t total = 0;      ///< num_tets()
  /// Both flipped and already-positive tets: a file with the other convention flips all, so a mix hints at a
  /// broken mesh generator even though every tet is now positive.
  bool mixed() const { return flipped > 0 && positive > 0; }
  /// "mixed orientation: 12 of 596 elements flipped" when mixed(), else "": the line the caller warns with.
  std::string warning() const;
};

/// If every non-degenerate tet is inverted, or some are: flips (swaps v[2],v[3]) each inverted tet so that all
/// have positive volume, and returns how many were flipped. Zero-volume tets are left alone, as are tets that
/// check_mesh rejects for their indices (out of range, repeated). Tet order, tet_ids and tet_tags are unchanged.
/// Inverted tets are an error of check_mesh: the builder calls this only when the user asks (--fix-orientation).
std::size_t fix_orientation(Mesh& m, const CheckOptions& opt = {});
/// The same, with the counts the caller needs for the "mixed orientation" warning.
OrientationFix fix_orientation_detailed(Mesh& m, const CheckOptions& opt = {});

/// Signed volume of tet e (positive when v1-v0, v2-v0, v3-v0 is right-handed). NaN when e or one of its node
/// indices is out of range.
double signed_volume(const Mesh& m, std::size_t e);

}  // namespace tensorhap::mesh
