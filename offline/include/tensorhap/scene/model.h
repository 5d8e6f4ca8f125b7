// The model a scene describes, resolved against its mesh: SI coordinates, per-element Lamé parameters, which
// nodes are fixed, which carry springs, the free DOFs, the contact candidates and the stored nodes.
// Exactly what the scene requires: nodes the scene does not ask for are neither candidates nor stored.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tensorhap/fem/elasticity.h"
#include "tensorhap/mesh/check.h"
#include "tensorhap/mesh/mesh.h"
#include "tensorhap/mesh/surface.h"
#include "tensorhap/scene/scene.h"

namespace tensorhap::scene {

struct Model {
  Scene scene;
  mesh::Mesh mesh;  ///< coordinates in m
  mesh::CheckReport check;
  std::size_t flipped = 0;  ///< tets flipped by fix_orientation
  mesh::Surface surface;
  std::vector<fem::Lame> lame;                    ///< per tet, Pa
  std::vector<double> node_youngs, node_poisson;  ///< per node (image or uniform), for reports
  std::vector<std::uint8_t> fixed;                ///< per node
  std::vector<fem::NodeSpring> springs;
  std::vector<std::int32_t> dof_of;  ///< per node: first of its 3 DOFs, or -1 (fixed or orphan)
  std::int32_t num_dofs = 0;
  std::vector<std::uint32_t> candidates;  ///< mesh positions, ascending: free surface nodes a tool may touch
  std::vector<std::uint32_t> stored;      ///< mesh positions, ascending: nodes whose motion the bank stores
  double length_scale_m = 0;              ///< bounding-box diagonal
  double youngs_ref_pa = 0;               ///< volume-weighted mean E: the stiffness scale for tolerances
  std::vector<std::string> warnings;
  std::string mesh_sha256, scene_sha256;
};

/// Reads the mesh, checks it (errors throw InputError naming the element; with scene.fix_orientation inverted
/// tets are flipped), sets the material, resolves every region, and verifies the supports hold all six rigid
/// modes (else InputError saying which motion is free). `log` receives progress lines.
Model build_model(const Scene& s, const std::function<void(const std::string&)>& log = {});

/// The nodes a region selects (mesh positions, ascending). Throws InputError naming the region's line for node
/// positions out of range or an unknown tag name.
std::vector<std::uint32_t> resolve_region(const Region& r, const Model& m);

/// Throws InputError when the fixed nodes and springs leave a rigid motion (translation or rotation) free or
/// held by less than 1e-10 of the organ's own stiffness scale E*L. Called by build_model.
void check_rigid_modes(const Model& m);

}  // namespace tensorhap::scene
