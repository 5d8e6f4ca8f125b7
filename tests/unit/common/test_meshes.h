// Meshes made in code for tests: structured boxes (optionally with jittered interior nodes) and a MEDIT writer so
// scene-level tests can point a scene at them.
#pragma once

#include <unistd.h>
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>
#include <string>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::fixtures {

/// A box [0,lx]x[0,ly]x[0,lz] of nx*ny*nz cubes, each split into 6 tets around its main diagonal (Kuhn), all
/// positively oriented. jitter > 0 moves interior nodes randomly by up to jitter * cell size (seeded).
inline mesh::Mesh box_mesh(int nx, int ny, int nz, double lx, double ly, double lz, double jitter = 0.0,
                           std::uint64_t seed = 1) {
  mesh::Mesh m;
  m.source = "box";
  m.format = "memory";
  auto id = [&](int i, int j, int k) { return static_cast<std::uint32_t>(i + (nx + 1) * (j + (ny + 1) * k)); };
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double hx = lx / nx, hy = ly / ny, hz = lz / nz;
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) {
        Eigen::Vector3d p(i * hx, j * hy, k * hz);
        const bool interior = i > 0 && i < nx && j > 0 && j < ny && k > 0 && k < nz;
        if (jitter > 0 && interior) p += jitter * Eigen::Vector3d(u(rng) * hx, u(rng) * hy, u(rng) * hz);
        m.nodes.push_back(p);
        m.node_ids.push_back(static_cast<std::int64_t>(m.nodes.size()));
      }
  // The 6 Kuhn tets of the unit cube: paths from corner 0 to corner 7 through the axis permutations.
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        for (const auto& p : perms) {
          int c[3] = {i, j, k};
          std::array<std::uint32_t, 4> t{};
          t[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[p[s]];
            t[static_cast<std::size_t>(s + 1)] = id(c[0], c[1], c[2]);
          }
          Eigen::Matrix3d d;
          for (int s = 0; s < 3; ++s) d.col(s) = m.nodes[t[static_cast<std::size_t>(s + 1)]] - m.nodes[t[0]];
          if (d.determinant() < 0) std::swap(t[2], t[3]);
          m.tets.push_back(t);
          m.tet_ids.push_back(static_cast<std::int64_t>(m.tets.size()));
          m.tet_tags.push_back(0);
        }
  return m;
}

/// Writes a mesh as MEDIT .mesh (1-based), coordinates as given.
inline void write_medit(const std::filesystem::path& path, const mesh::Mesh& m) {
  std::ofstream f(path);
  f.precision(17);
  f << "MeshVersionFormatted 2\nDimension 3\nVertices\n" << m.nodes.size() << "\n";
  for (const auto& p : m.nodes) f << p.x() << " " << p.y() << " " << p.z() << " 0\n";
  f << "Tetrahedra\n" << m.tets.size() << "\n";
  for (std::size_t e = 0; e < m.tets.size(); ++e) {
    const auto& t = m.tets[e];
    f << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << " " << t[3] + 1 << " "
      << (e < m.tet_tags.size() ? m.tet_tags[e] : 0) << "\n";
  }
  if (!m.triangles.empty()) {
    f << "Triangles\n" << m.triangles.size() << "\n";
    for (const auto& t : m.triangles) f << t.v[0] + 1 << " " << t.v[1] + 1 << " " << t.v[2] + 1 << " " << t.tag << "\n";
  }
  f << "End\n";
}

/// A fresh temporary directory for one test.
inline std::filesystem::path temp_dir(const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / ("tensorhap-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

inline void write_text(const std::filesystem::path& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary);
  f << s;
}

/// Writes a mesh as Gmsh MSH 2.2 ASCII: $PhysicalNames from m.tag_names (dimension 2 for names used by triangles,
/// else 3), then nodes, the file triangles (type 2) and the tets (type 4), each with tags (physical, elementary).
inline void write_gmsh22(const std::filesystem::path& path, const mesh::Mesh& m) {
  std::ofstream f(path);
  f.precision(17);
  f << "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n";
  if (!m.tag_names.empty()) {
    f << "$PhysicalNames\n" << m.tag_names.size() << "\n";
    for (const auto& [tag, name] : m.tag_names) {
      bool on_triangles = false;
      for (const auto& t : m.triangles) on_triangles = on_triangles || t.tag == tag;
      f << (on_triangles ? 2 : 3) << " " << tag << " \"" << name << "\"\n";
    }
    f << "$EndPhysicalNames\n";
  }
  f << "$Nodes\n" << m.nodes.size() << "\n";
  for (std::size_t i = 0; i < m.nodes.size(); ++i)
    f << i + 1 << " " << m.nodes[i].x() << " " << m.nodes[i].y() << " " << m.nodes[i].z() << "\n";
  f << "$EndNodes\n$Elements\n" << m.triangles.size() + m.tets.size() << "\n";
  std::size_t id = 1;
  for (const auto& t : m.triangles)
    f << id++ << " 2 2 " << t.tag << " " << t.tag << " " << t.v[0] + 1 << " " << t.v[1] + 1 << " " << t.v[2] + 1
      << "\n";
  for (std::size_t e = 0; e < m.tets.size(); ++e) {
    const auto& t = m.tets[e];
    const std::int32_t tag = e < m.tet_tags.size() ? m.tet_tags[e] : 0;
    f << id++ << " 4 2 " << tag << " " << tag << " " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << " "
      << t[3] + 1 << "\n";
  }
  f << "$EndElements\n";
}

/// Node position of grid point (i, j, k) in box_mesh(nx, ny, nz, ...).
inline std::uint32_t box_node(int nx, int ny, int i, int j, int k) {
  return static_cast<std::uint32_t>(i + (nx + 1) * (j + (ny + 1) * k));
}

/// The whole file as a string (empty when it cannot be read).
inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

/// gmsh from $TENSORHAP_GMSH, else the first executable "gmsh" on $PATH; empty when there is none.
inline std::filesystem::path find_gmsh() {
  namespace fs = std::filesystem;
  if (const char* g = std::getenv("TENSORHAP_GMSH"); g && *g) return fs::exists(g) ? fs::path(g) : fs::path();
  const char* path = std::getenv("PATH");
  if (!path) return {};
  std::stringstream ss(path);
  std::string dir;
  while (std::getline(ss, dir, ':')) {
    if (dir.empty()) continue;
    const fs::path p = fs::path(dir) / "gmsh";
    std::error_code ec;
    if (fs::is_regular_file(p, ec) && access(p.c_str(), X_OK) == 0) return p;
  }
  return {};
}

}  // namespace tensorhap::fixtures
