// Patching: every triangle in exactly one patch, in order, vertex indices valid, and every message of a patch well
// under LCM 1.3.1's 64 kB (checked on the encoded lcm-gen messages, for the bundled liver and liver_fine).
#include "tensorhap/bridge/patches.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <tensorhap/surface_patch_t.hpp>
#include <tensorhap/surface_rest_t.hpp>
#include <vector>

#include "tensorhap/bank/bvh.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/mesh/surface.h"

namespace tensorhap::bridge {
namespace {

constexpr std::size_t kLcmLimit = 65536;

// A mesh's surface as a bank holds it: stored nodes = surface nodes, triangles in surface-BVH order.
struct SurfaceBank {
  std::vector<bank::StoredNode> nodes;
  std::vector<bank::Triangle> triangles;
};
SurfaceBank surface_of(const std::filesystem::path& mesh_file) {
  const mesh::Mesh m = mesh::read_mesh(mesh_file);
  const mesh::Surface s = mesh::extract_surface(m);
  SurfaceBank b;
  for (std::uint32_t n : s.nodes) {
    bank::StoredNode sn{};
    sn.mesh_index = n;
    sn.flags = bank::kNodeSurface;
    for (int i = 0; i < 3; ++i) sn.position[i] = m.nodes[n][i];
    sn.candidate = -1;
    b.nodes.push_back(sn);
  }
  std::vector<bank::Triangle> in;
  for (const auto& t : s.triangles) {
    bank::Triangle bt{};
    for (int i = 0; i < 3; ++i) bt.v[i] = static_cast<std::uint32_t>(s.node_of[t[static_cast<std::size_t>(i)]]);
    in.push_back(bt);
  }
  const bank::SurfaceBvh bvh = bank::build_surface_bvh(b.nodes, in);
  for (std::uint32_t i : bvh.order) b.triangles.push_back(in[i]);
  return b;
}

tensorhap::surface_rest_t rest_message(const SurfaceBank& b, const Patch& p) {
  tensorhap::surface_rest_t r{};
  r.num_vertices = static_cast<std::int32_t>(p.node.size());
  for (std::uint32_t k : p.node) {
    r.node.push_back(static_cast<std::int32_t>(k));
    const double* x = b.nodes[k].position;
    r.position.push_back({static_cast<float>(x[0]), static_cast<float>(x[1]), static_cast<float>(x[2])});
  }
  r.num_triangles = static_cast<std::int32_t>(p.triangles.size());
  for (const auto& t : p.triangles) r.triangle.push_back({t[0], t[1], t[2]});
  return r;
}

void check_patches(const SurfaceBank& b, const std::vector<Patch>& patches, const PatchLimits& limits) {
  ASSERT_FALSE(patches.empty());
  std::size_t next = 0;  // triangles are covered in order, each exactly once
  for (const Patch& p : patches) {
    EXPECT_EQ(p.first_triangle, next);
    ASSERT_FALSE(p.triangles.empty());
    EXPECT_LE(p.triangles.size(), limits.max_triangles);
    std::vector<bool> used(p.node.size(), false);
    for (std::size_t t = 0; t < p.triangles.size(); ++t) {
      const bank::Triangle& bt = b.triangles[p.first_triangle + t];
      for (int i = 0; i < 3; ++i) {
        const std::int32_t v = p.triangles[t][static_cast<std::size_t>(i)];
        ASSERT_GE(v, 0);
        ASSERT_LT(static_cast<std::size_t>(v), p.node.size());
        EXPECT_EQ(p.node[static_cast<std::size_t>(v)], bt.v[i]) << "same vertex, same winding";
        used[static_cast<std::size_t>(v)] = true;
      }
    }
    for (bool u : used) EXPECT_TRUE(u) << "a patch lists only vertices of its triangles";
    const tensorhap::surface_rest_t r = rest_message(b, p);
    const auto rest_bytes = static_cast<std::size_t>(r.getEncodedSize());
    EXPECT_EQ(rest_bytes, rest_message_bytes(p.node.size(), p.triangles.size()));
    EXPECT_LE(rest_bytes, limits.max_bytes);
    EXPECT_LT(rest_bytes, kLcmLimit / 2);
    tensorhap::surface_patch_t m{};
    m.num_vertices = r.num_vertices;
    m.displacement.assign(p.node.size(), std::vector<float>(3, 0.0f));
    EXPECT_EQ(static_cast<std::size_t>(m.getEncodedSize()), patch_message_bytes(p.node.size()));
    EXPECT_LT(static_cast<std::size_t>(m.getEncodedSize()), rest_bytes);
    next += p.triangles.size();
  }
  EXPECT_EQ(next, b.triangles.size());
}

TEST(Patches, LiverFineFitsWellUnder64kB) {
  const SurfaceBank b = surface_of(std::filesystem::path(TENSORHAP_SOURCE_DIR) / "config/meshes/liver_fine.node");
  ASSERT_GT(b.triangles.size(), 7000u);
  const PatchLimits limits;
  const std::vector<Patch> patches = make_patches(b.nodes, b.triangles, limits);
  check_patches(b, patches, limits);
  EXPECT_GE(patches.size(), b.triangles.size() / limits.max_triangles);
}

TEST(Patches, LiverAndByteLimitBinds) {
  const SurfaceBank b = surface_of(std::filesystem::path(TENSORHAP_SOURCE_DIR) / "config/meshes/liver.msh");
  check_patches(b, make_patches(b.nodes, b.triangles), PatchLimits{});
  // A byte budget below the triangle budget: patches end by size instead.
  PatchLimits small;
  small.max_triangles = 1000;
  small.max_bytes = 2000;
  const std::vector<Patch> patches = make_patches(b.nodes, b.triangles, small);
  check_patches(b, patches, small);
  EXPECT_GT(patches.size(), 2u);
}

TEST(Patches, NodePatchesListsEveryAppearance) {
  const SurfaceBank b = surface_of(std::filesystem::path(TENSORHAP_SOURCE_DIR) / "config/meshes/liver.msh");
  PatchLimits small;
  small.max_triangles = 40;
  const std::vector<Patch> patches = make_patches(b.nodes, b.triangles, small);
  const NodePatches np = node_patches(b.nodes.size(), patches);
  std::size_t appearances = 0;
  for (const Patch& p : patches) appearances += p.node.size();
  EXPECT_EQ(np.entry.size(), appearances);
  for (std::uint32_t k = 0; k < b.nodes.size(); ++k) {
    EXPECT_FALSE(np.of(k).empty()) << "every surface node is in some patch";
    for (const auto& e : np.of(k)) EXPECT_EQ(patches[e[0]].node[e[1]], k);
  }
}

TEST(Patches, RefusesBadVertex) {
  std::vector<bank::StoredNode> nodes(3);
  std::vector<bank::Triangle> tris{{{0, 1, 7}, 0}};
  EXPECT_THROW(make_patches(nodes, tris), std::invalid_argument);
}

}  // namespace
}  // namespace tensorhap::bridge
