// A small, self-consistent synthetic bank for the bank tests and the fuzz corpus generator: a grid of nodes with
// the bottom layer fixed, the top layer as contact candidates, SPD self blocks, distance-decaying coupling blocks
// pruned by the documented rule (||C_kn||_2 < threshold * ||C_nn||_2 is dropped, the self block always kept).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"

namespace tensorhap::bank::testing {

struct SynthOptions {
  int nx = 3, ny = 3, nz = 2;  ///< grid nodes per axis (nz >= 2: layer 0 is fixed, the top layer are candidates)
  double spacing_m = 0.01;
  double threshold = 0.05;
  Precision precision = Precision::kFloat64;
  std::uint64_t seed = 1;
};

/// Largest singular value of a row-major 3x3 matrix (power iteration on A^T A; plenty accurate for tests).
inline double spectral_norm(const double a[9]) {
  double v[3] = {1, 0.7, 0.3};
  double sigma = 0;
  for (int it = 0; it < 100; ++it) {
    double w[3], u[3];
    for (int i = 0; i < 3; ++i) w[i] = a[3 * i] * v[0] + a[3 * i + 1] * v[1] + a[3 * i + 2] * v[2];  // A v
    for (int j = 0; j < 3; ++j) u[j] = a[j] * w[0] + a[3 + j] * w[1] + a[6 + j] * w[2];              // A^T A v
    const double n = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    if (n == 0) return 0;
    for (int j = 0; j < 3; ++j) v[j] = u[j] / n;
    sigma = std::sqrt(n);
  }
  return sigma;
}

/// Inverse of a row-major 3x3 matrix (the caller guarantees it is well conditioned).
inline void inverse3(const double a[9], double out[9]) {
  const double c00 = a[4] * a[8] - a[5] * a[7], c01 = a[5] * a[6] - a[3] * a[8], c02 = a[3] * a[7] - a[4] * a[6];
  const double det = a[0] * c00 + a[1] * c01 + a[2] * c02;
  out[0] = c00 / det;
  out[1] = (a[2] * a[7] - a[1] * a[8]) / det;
  out[2] = (a[1] * a[5] - a[2] * a[4]) / det;
  out[3] = c01 / det;
  out[4] = (a[0] * a[8] - a[2] * a[6]) / det;
  out[5] = (a[2] * a[3] - a[0] * a[5]) / det;
  out[6] = c02 / det;
  out[7] = (a[1] * a[6] - a[0] * a[7]) / det;
  out[8] = (a[0] * a[4] - a[1] * a[3]) / det;
}

inline BankData make_synthetic(const SynthOptions& o = {}) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  BankData d;
  d.precision = o.precision;
  d.threshold = o.threshold;
  const int n = o.nx * o.ny * o.nz;
  // The stored nodes are every other node of a (pretend) mesh twice as large.
  d.num_mesh_nodes = 2 * static_cast<std::uint64_t>(n) + 1;
  d.num_mesh_tets = 5 * static_cast<std::uint64_t>(n);
  const double ext[3] = {(o.nx - 1) * o.spacing_m, (o.ny - 1) * o.spacing_m, (o.nz - 1) * o.spacing_m};
  d.length_scale_m = std::sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
  const auto id = [&](int x, int y, int z) { return static_cast<std::uint32_t>((z * o.ny + y) * o.nx + x); };
  for (int z = 0; z < o.nz; ++z)
    for (int y = 0; y < o.ny; ++y)
      for (int x = 0; x < o.nx; ++x) {
        StoredNode s{};
        s.mesh_index = 2 * id(x, y, z);
        s.file_id = 1000 + id(x, y, z);
        s.position[0] = x * o.spacing_m;
        s.position[1] = y * o.spacing_m;
        s.position[2] = z * o.spacing_m;
        const bool surface = x == 0 || y == 0 || z == 0 || x == o.nx - 1 || y == o.ny - 1 || z == o.nz - 1;
        if (surface) {
          s.flags |= kNodeSurface;
          double nrm[3] = {x == 0          ? -1.0
                           : x == o.nx - 1 ? 1.0
                                           : 0.0,
                           y == 0          ? -1.0
                           : y == o.ny - 1 ? 1.0
                                           : 0.0,
                           z == 0          ? -1.0
                           : z == o.nz - 1 ? 1.0
                                           : 0.0};
          const double len = std::sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
          for (int i = 0; i < 3; ++i) s.normal[i] = nrm[i] / len;
        }
        if (z == 0) s.flags |= kNodeFixed;
        if (x == 0 && y == 0 && z == o.nz - 1) s.flags |= kNodeSpring;
        s.candidate = -1;
        d.nodes.push_back(s);
      }
  // Surface triangles of the top face, wound counter-clockwise seen from +z (outward).
  for (int y = 0; y + 1 < o.ny; ++y)
    for (int x = 0; x + 1 < o.nx; ++x) {
      const int z = o.nz - 1;
      d.triangles.push_back({{id(x, y, z), id(x + 1, y, z), id(x + 1, y + 1, z)}, 7});
      d.triangles.push_back({{id(x, y, z), id(x + 1, y + 1, z), id(x, y + 1, z)}, 7});
    }
  // Candidates: the top layer, in stored-node order.
  std::vector<std::uint32_t> movable;
  for (std::uint32_t k = 0; k < d.nodes.size(); ++k)
    if (!(d.nodes[k].flags & kNodeFixed)) movable.push_back(k);
  for (int y = 0; y < o.ny; ++y)
    for (int x = 0; x < o.nx; ++x) {
      const std::uint32_t k = id(x, y, o.nz - 1);
      Candidate c{};
      c.stored_index = k;
      d.nodes[k].candidate = static_cast<std::int32_t>(d.candidates.size());
      d.nodes[k].flags |= kNodeCandidate;
      // C_nn = scale * (B B^T + I): symmetric positive definite.
      double b[9];
      for (double& v : b) v = u(rng);
      const double scale = 1e-4 * (1 + 0.5 * u(rng));  // m/N
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          c.c_nn[3 * i + j] = scale * ((i == j ? 1.0 : 0.0) + 0.3 * (b[3 * i] * b[3 * j] + b[3 * i + 1] * b[3 * j + 1] +
                                                                     b[3 * i + 2] * b[3 * j + 2]));
      inverse3(c.c_nn, c.f_n);
      c.c_nn_norm = spectral_norm(c.c_nn);
      c.first_block = d.block_node.size();
      for (std::uint32_t m : movable) {
        double blk[9];
        if (m == k) {
          std::copy(c.c_nn, c.c_nn + 9, blk);
        } else {
          double dist2 = 0;
          for (int i = 0; i < 3; ++i) dist2 += std::pow(d.nodes[m].position[i] - d.nodes[k].position[i], 2);
          const double decay = std::exp(-std::sqrt(dist2) / (0.7 * o.spacing_m));
          for (double& v : blk) v = scale * decay * u(rng);
          if (spectral_norm(blk) < o.threshold * c.c_nn_norm) continue;  // pruned
        }
        d.block_node.push_back(m);
        d.blocks.insert(d.blocks.end(), blk, blk + 9);
        ++c.num_blocks;
      }
      d.candidates.push_back(c);
    }
  d.num_blocks_unpruned = d.candidates.size() * movable.size();
  d.provenance = "{\"tool\":\"tensorhap synthetic\",\"seed\":" + std::to_string(o.seed) + ",\"grid\":[" +
                 std::to_string(o.nx) + "," + std::to_string(o.ny) + "," + std::to_string(o.nz) +
                 "],\"note\":\"E = 3 kPa, \xce\xbd = 0.45, \xe2\x9c\x93\"}";
  return d;
}

}  // namespace tensorhap::bank::testing
