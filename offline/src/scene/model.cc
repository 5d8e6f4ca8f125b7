#include "tensorhap/scene/model.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "tensorhap/fem/image.h"
#include "tensorhap/mesh/io.h"
#include "tensorhap/util/error.h"
#include "tensorhap/util/sha256.h"

namespace tensorhap::scene {
namespace {

constexpr double kLockingPoisson =
    0.49;  // docs/extremes.md: from here P1 locking costs more than 2x the nu = 0.3 error

std::string fmt_vec(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s.precision(3);
  s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}

void set_material(Model& m) {
  const auto& mat = m.scene.material;
  const std::size_t nn = m.mesh.num_nodes();
  m.node_youngs.assign(nn, mat.youngs_pa);
  m.node_poisson.assign(nn, mat.poisson);
  if (mat.image) {
    const fem::Image3D img = fem::read_image(*mat.image);
    std::size_t outside = 0;
    for (std::size_t i = 0; i < nn; ++i) {
      if (m.check.orphan.size() == nn && m.check.orphan[i]) continue;
      bool out = false;
      const double grey = img.sample(m.mesh.nodes[i] / mat.image_to_m, &out);
      outside += out;
      mat.transfer.evaluate(grey, &m.node_youngs[i], &m.node_poisson[i]);
    }
    if (outside)
      m.warnings.push_back(mat.image->string() + ": " + std::to_string(outside) +
                           " nodes lie outside the image; their grey level is taken from its border");
  }
  // Element value = mean of its nodes' Lamé parameters (K is linear in lambda and mu), unless the tet's tag
  // has its own material.
  m.lame.resize(m.mesh.num_tets());
  std::vector<fem::Lame> node_lame(nn);
  for (std::size_t i = 0; i < nn; ++i) node_lame[i] = fem::lame_from_young(m.node_youngs[i], m.node_poisson[i]);
  std::vector<std::size_t> tag_used(mat.per_tag.size(), 0);
  double vol_e = 0, vol = 0;
  for (std::size_t e = 0; e < m.mesh.num_tets(); ++e) {
    const auto& t = m.mesh.tets[e];
    fem::Lame l;
    double ye = 0;
    bool by_tag = false;
    for (std::size_t k = 0; k < mat.per_tag.size(); ++k) {
      if (e < m.mesh.tet_tags.size() && m.mesh.tet_tags[e] == mat.per_tag[k].tag) {
        l = fem::lame_from_young(mat.per_tag[k].youngs_pa, mat.per_tag[k].poisson);
        ye = mat.per_tag[k].youngs_pa;
        ++tag_used[k];
        by_tag = true;
        break;
      }
    }
    if (!by_tag) {
      for (int a = 0; a < 4; ++a) {
        l.lambda += node_lame[t[a]].lambda / 4;
        l.mu += node_lame[t[a]].mu / 4;
        ye += m.node_youngs[t[a]] / 4;
      }
    }
    m.lame[e] = l;
    const double v = std::abs(mesh::signed_volume(m.mesh, e));
    vol_e += ye * v;
    vol += v;
  }
  for (std::size_t k = 0; k < mat.per_tag.size(); ++k)
    if (!tag_used[k])
      throw InputError(mat.per_tag[k].where + ": material.tag " + std::to_string(mat.per_tag[k].tag) +
                       " matches no element of " + m.mesh.source);
  m.youngs_ref_pa = vol > 0 ? vol_e / vol : mat.youngs_pa;
  // Linear (P1) tets lock as nu -> 0.5: the volumetric constraint leaves them too few modes, so the bank comes out
  // too stiff (measured on the cantilever in docs/extremes.md). Not an error: the answer is finite, only stiffer.
  double nu_max = -1;
  for (std::size_t k = 0; k < mat.per_tag.size(); ++k) nu_max = std::max(nu_max, mat.per_tag[k].poisson);
  for (std::size_t i = 0; i < nn; ++i)
    if (m.check.orphan.size() != nn || !m.check.orphan[i]) nu_max = std::max(nu_max, m.node_poisson[i]);
  if (nu_max >= kLockingPoisson) {
    std::ostringstream w;
    w << m.scene.path.string() << ": poisson " << nu_max << " >= " << kLockingPoisson
      << ": linear (P1) tets lock near incompressibility, so this bank is stiffer than the material (see the "
         "cantilever in docs/extremes.md); nu <= 0.45 locks far less";
    m.warnings.push_back(w.str());
  }
}

}  // namespace

std::vector<std::uint32_t> resolve_region(const Region& r, const Model& m) {
  std::vector<std::uint32_t> out;
  const std::size_t nn = m.mesh.num_nodes();
  auto used = [&](std::size_t i) { return !(m.check.orphan.size() == nn && m.check.orphan[i]); };
  switch (r.kind) {
    case Region::Kind::kAll:
      for (std::size_t i = 0; i < nn; ++i)
        if (used(i)) out.push_back(static_cast<std::uint32_t>(i));
      break;
    case Region::Kind::kSurface:
      out = m.surface.nodes;
      break;
    case Region::Kind::kNodes:
      for (std::int64_t i : r.nodes) {
        if (i < 0 || static_cast<std::size_t>(i) >= nn)
          throw InputError(r.where + ": node " + std::to_string(i) + " is not in " + m.mesh.source + " (" +
                           std::to_string(nn) + " nodes, positions 0.." + std::to_string(nn - 1) + ")");
        if (!used(static_cast<std::size_t>(i)))
          throw InputError(r.where + ": " + m.mesh.node_name(static_cast<std::size_t>(i)) +
                           " belongs to no tetrahedron (orphan node)");
        out.push_back(static_cast<std::uint32_t>(i));
      }
      break;
    case Region::Kind::kBox:
      for (std::size_t i = 0; i < nn; ++i) {
        const auto& p = m.mesh.nodes[i];
        if (used(i) && (p.array() >= r.min.array()).all() && (p.array() <= r.max.array()).all())
          out.push_back(static_cast<std::uint32_t>(i));
      }
      break;
    case Region::Kind::kSphere:
      for (std::size_t i = 0; i < nn; ++i)
        if (used(i) && (m.mesh.nodes[i] - r.center).norm() <= r.radius) out.push_back(static_cast<std::uint32_t>(i));
      break;
    case Region::Kind::kFacing:
      for (std::size_t s = 0; s < m.surface.nodes.size(); ++s)
        if (m.surface.normals[s].dot(r.direction) >= r.min_cos) out.push_back(m.surface.nodes[s]);
      break;
    case Region::Kind::kTag: {
      std::int32_t tag = r.tag;
      if (!r.tag_name.empty()) {
        bool found = false;
        std::string names;
        for (const auto& [id, name] : m.mesh.tag_names) {
          names += (names.empty() ? "" : ", ") + name + " = " + std::to_string(id);
          if (name == r.tag_name) {
            tag = id;
            found = true;
          }
        }
        if (!found)
          throw InputError(r.where + ": tag \"" + r.tag_name + "\" is not named in " + m.mesh.source +
                           (names.empty() ? " (it names no tags)" : " (it names: " + names + ")"));
      }
      std::vector<std::uint8_t> in(nn, 0);
      for (const auto& t : m.mesh.triangles)
        if (t.tag == tag)
          for (auto v : t.v) in[v] = 1;
      for (std::size_t e = 0; e < m.mesh.num_tets(); ++e)
        if (e < m.mesh.tet_tags.size() && m.mesh.tet_tags[e] == tag)
          for (auto v : m.mesh.tets[e]) in[v] = 1;
      for (std::size_t i = 0; i < nn; ++i)
        if (in[i] && used(i)) out.push_back(static_cast<std::uint32_t>(i));
      break;
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void check_rigid_modes(const Model& m) {
  // Rigid motions u(p) = t + w x (p - c) / L, with the rotation scaled by the body size L so both kinds of mode
  // are measured in the same unit. G = sum over supports of R^T S R, where S is W*I for a fixed node (W = E L,
  // the organ's own stiffness scale) and k n n^T for a spring. A mode that G does not hold is free.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (std::size_t i = 0; i < m.mesh.num_nodes(); ++i)
    if (m.check.orphan.empty() || !m.check.orphan[i]) {
      c += m.mesh.nodes[i];
      ++n;
    }
  c /= static_cast<double>(std::max<std::size_t>(n, 1));
  const double L = m.length_scale_m;
  const double W = m.youngs_ref_pa * L;
  auto rigid = [&](const Eigen::Vector3d& p) {
    Eigen::Matrix<double, 3, 6> r;
    r.leftCols<3>().setIdentity();
    const Eigen::Vector3d d = (p - c) / L;
    Eigen::Matrix3d cross;
    cross << 0, d.z(), -d.y(), -d.z(), 0, d.x(), d.y(), -d.x(), 0;  // w x d = -[d]x w
    r.rightCols<3>() = cross;
    return r;
  };
  Eigen::Matrix<double, 6, 6> g = Eigen::Matrix<double, 6, 6>::Zero();
  for (std::size_t i = 0; i < m.mesh.num_nodes(); ++i)
    if (m.fixed[i]) {
      const auto r = rigid(m.mesh.nodes[i]);
      g += W * r.transpose() * r;
    }
  for (const auto& s : m.springs) {
    if (m.fixed[s.node]) continue;
    const Eigen::Matrix<double, 1, 6> nr = s.direction.transpose() * rigid(m.mesh.nodes[s.node]);
    g += s.k_n_per_m * nr.transpose() * nr;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(g);
  std::vector<std::string> free;
  for (int k = 0; k < 6; ++k) {
    if (es.eigenvalues()[k] >= 1e-10 * W) continue;
    const Eigen::Matrix<double, 6, 1> v = es.eigenvectors().col(k);
    const Eigen::Vector3d t = v.head<3>(), w = v.tail<3>();
    if (t.norm() >= w.norm()) {
      free.push_back("translation along " + fmt_vec(t.normalized()));
    } else {
      free.push_back("rotation about " + fmt_vec(w.normalized()));
    }
  }
  if (free.empty()) return;
  std::string list;
  for (const auto& f : free) list += (list.empty() ? "" : "; ") + f;
  std::size_t nfixed = static_cast<std::size_t>(std::count(m.fixed.begin(), m.fixed.end(), 1));
  throw InputError(m.scene.path.string() + ": the supports (" + std::to_string(nfixed) + " fixed nodes, " +
                   std::to_string(m.springs.size()) + " springs) leave " + std::to_string(free.size()) +
                   " rigid motion(s) free, so K is singular: " + list +
                   ". Fix more nodes or add springs that hold these motions.");
}

Model build_model(const Scene& s, const std::function<void(const std::string&)>& log) {
  auto say = [&](const std::string& t) {
    if (log) log(t);
  };
  Model m;
  m.scene = s;
  m.mesh = mesh::read_mesh(s.mesh_file);
  m.mesh_sha256 = sha256_file(s.mesh_file);
  m.scene_sha256 = sha256_file(s.path);
  for (auto& p : m.mesh.nodes) p *= s.mesh_to_m;
  say("mesh " + m.mesh.source + ": " + std::to_string(m.mesh.num_nodes()) + " nodes, " +
      std::to_string(m.mesh.num_tets()) + " tets (" + m.mesh.format + ")");
  if (m.mesh.tets.empty()) throw InputError(m.mesh.source + ": the mesh has no tetrahedra");

  m.check = mesh::check_mesh(m.mesh);
  if (s.fix_orientation && m.check.inverted > 0) {
    const mesh::OrientationFix fix = mesh::fix_orientation_detailed(m.mesh);
    m.flipped = fix.flipped;
    m.warnings.push_back(
        m.mesh.source + ": " +
        (fix.mixed() ? fix.warning() : "flipped all " + std::to_string(fix.flipped) + " tets (opposite vertex order)") +
        " (mesh.fix_orientation)");
    m.check = mesh::check_mesh(m.mesh);
  }
  if (!m.check.ok()) {
    std::string first = m.check.errors.front();
    if (m.check.inverted > 0 && !s.fix_orientation) first += " (set mesh.fix_orientation = true to flip inverted tets)";
    if (m.check.errors.size() > 1)
      first +=
          " [and " + std::to_string(m.check.errors.size() - 1) + " more: tensorhap-build mesh " + m.mesh.source + "]";
    throw InputError(first);
  }
  for (const auto& w : m.check.warnings) m.warnings.push_back(w);
  m.surface = mesh::extract_surface(m.mesh);

  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
  for (std::size_t i = 0; i < m.mesh.num_nodes(); ++i) {
    if (!m.check.orphan.empty() && m.check.orphan[i]) continue;
    lo = lo.cwiseMin(m.mesh.nodes[i]);
    hi = hi.cwiseMax(m.mesh.nodes[i]);
  }
  m.length_scale_m = (hi - lo).norm();
  set_material(m);

  const std::size_t nn = m.mesh.num_nodes();
  m.fixed.assign(nn, 0);
  for (const auto& r : s.fixed) {
    const auto nodes = resolve_region(r, m);
    if (nodes.empty()) throw InputError(r.where + ": this [[fixed]] region selects no node of " + m.mesh.source);
    for (auto i : nodes) m.fixed[i] = 1;
  }
  for (const auto& sp : s.springs) {
    const auto nodes = resolve_region(sp.region, m);
    if (nodes.empty())
      throw InputError(sp.region.where + ": this [[spring]] region selects no node of " + m.mesh.source);
    for (auto i : nodes) m.springs.push_back({i, sp.k_n_per_m, sp.direction});
  }
  check_rigid_modes(m);

  m.dof_of.assign(nn, -1);
  for (std::size_t i = 0; i < nn; ++i) {
    if (m.fixed[i] || (!m.check.orphan.empty() && m.check.orphan[i])) continue;
    m.dof_of[i] = m.num_dofs;
    m.num_dofs += 3;
  }

  // Candidates: free surface nodes inside the touchable region.
  const auto touch = resolve_region(s.touchable, m);
  for (auto i : touch)
    if (m.surface.node_of[i] >= 0 && !m.fixed[i]) m.candidates.push_back(i);
  if (m.candidates.empty())
    throw InputError(s.touchable.where + ": contact.touchable selects no free surface node: nothing to touch");

  // Stored nodes: the surface (or every node), plus any extra region, plus the candidates themselves.
  std::vector<std::uint8_t> st(nn, 0);
  if (s.store_all_nodes) {
    for (std::size_t i = 0; i < nn; ++i) st[i] = m.check.orphan.empty() || !m.check.orphan[i];
  } else {
    for (auto i : m.surface.nodes) st[i] = 1;
  }
  if (s.store_extra)
    for (auto i : resolve_region(*s.store_extra, m)) st[i] = 1;
  for (auto i : m.candidates) st[i] = 1;
  for (std::size_t i = 0; i < nn; ++i)
    if (st[i]) m.stored.push_back(static_cast<std::uint32_t>(i));

  say("model: " + std::to_string(m.num_dofs) + " free DOFs, " +
      std::to_string(std::count(m.fixed.begin(), m.fixed.end(), 1)) + " fixed nodes, " +
      std::to_string(m.springs.size()) + " springs, " + std::to_string(m.candidates.size()) + " candidates, " +
      std::to_string(m.stored.size()) + " stored nodes");
  return m;
}

}  // namespace tensorhap::scene
