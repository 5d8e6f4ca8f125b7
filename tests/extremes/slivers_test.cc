// Sliver and near-degenerate tets: one extra tet on the top face of a 4 x 4 x 2 cm block, its fourth node q at
// height eps * h above the face plane (h = 1 cm, the cell size), in three shapes:
//   cap     q above the face's centroid (a vertex near the opposite face)
//   sliver  q above the fourth corner of the parallelogram on the face (four nearly coplanar, well separated nodes)
//   needle  q above a corner of the face (one edge of length eps * h)
// The mesh checker (tensorhap/mesh/check.h) must warn about slivers (min dihedral below 5 deg) naming the worst
// element, and reject zero-volume tets (|V| < 1e-12 mean edge^3) naming the element, in one line. Every accepted
// mesh must give a finite bank which reproduces the direct sparse solve on a contact at q and at sampled contacts
// within 1e-12 + 1e-15 / eps (rounding grows with the condition of K, which the flat tet makes ~ 1/eps worse:
// rcond falls as eps; measured about 1e-16 / eps).
// Reproduce: ctest --test-dir build -R extremes_slivers_test -V (docs/extremes.md).
#include "extremes_common.h"
#include "tensorhap/mesh/check.h"

namespace tensorhap::extremes {
namespace {

constexpr int kN = 4;
constexpr double kH = 0.01;

// The block plus one tet (a, b, c, q) on the top face triangle (a, b, c) nearest the block's centre.
mesh::Mesh with_extra_tet(const std::string& shape, double eps, std::size_t* extra) {
  mesh::Mesh m = fixtures::box_mesh(kN, kN, 2, kN * kH, kN * kH, 2 * kH);
  const mesh::Surface s = mesh::extract_surface(m);
  const Eigen::Vector3d mid(kN * kH / 2, kN * kH / 2, 2 * kH);
  std::size_t best = 0;
  double bd = 1e300;
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const auto& tr = s.triangles[t];
    const Eigen::Vector3d c = (m.nodes[tr[0]] + m.nodes[tr[1]] + m.nodes[tr[2]]) / 3;
    if (std::abs(c.z() - 2 * kH) > 1e-12) continue;
    if ((c - mid).norm() < bd) bd = (c - mid).norm(), best = t;
  }
  const auto tr = s.triangles[best];
  const Eigen::Vector3d a = m.nodes[tr[0]], b = m.nodes[tr[1]], c = m.nodes[tr[2]];
  const Eigen::Vector3d up(0, 0, eps * kH);
  Eigen::Vector3d q;
  if (shape == "cap") q = (a + b + c) / 3 + up;
  if (shape == "sliver") q = b + c - a + up;
  if (shape == "needle") q = a + up;
  m.nodes.push_back(q);
  m.node_ids.push_back(static_cast<std::int64_t>(m.nodes.size()));
  std::array<std::uint32_t, 4> t{tr[0], tr[1], tr[2], static_cast<std::uint32_t>(m.nodes.size() - 1)};
  if ((b - a).cross(c - a).dot(Eigen::Vector3d(0, 0, 1)) < 0) std::swap(t[1], t[2]);  // positive for q above
  m.tets.push_back(t);
  m.tet_ids.push_back(static_cast<std::int64_t>(m.tets.size()));
  m.tet_tags.push_back(0);
  *extra = m.tets.size() - 1;
  return m;
}

TEST(Extremes, SliversAreWarnedZeroVolumeRejectedAndAcceptedOnesFinite) {
  const fs::path dir = fixtures::temp_dir("extremes-slivers");
  struct Row {
    std::string shape;
    double eps, dihedral, vol_rel, rcond, exact;
    std::string outcome;
  };
  std::vector<Row> rows;
  for (const std::string shape : {"cap", "sliver", "needle"})
    for (double eps : {0.5, 1e-1, 1e-2, 1e-4, 1e-8, 1e-13, 0.0}) {
      std::size_t extra = 0;
      const mesh::Mesh m = with_extra_tet(shape, eps, &extra);
      const mesh::CheckReport rep = mesh::check_mesh(m);
      const std::string name = m.tet_name(extra);
      Row r{shape, eps, rep.quality.min_dihedral_deg, 0, 0, 0, ""};
      double me = 0;
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) me += (m.nodes[m.tets[extra][i]] - m.nodes[m.tets[extra][j]]).norm() / 6;
      r.vol_rel = std::abs(mesh::signed_volume(m, extra)) / (me * me * me);

      // The checker: zero volume is an error naming the element, a sliver a warning naming it.
      const bool zero = r.vol_rel < 1e-12;
      if (zero) {
        EXPECT_FALSE(rep.ok()) << shape << " eps " << eps;
        bool named = false;
        for (const auto& e : rep.errors) named = named || (contains(e, name) && contains(e, "zero volume"));
        EXPECT_TRUE(named) << shape << " eps " << eps << ": no error names " << name;
      } else {
        EXPECT_TRUE(rep.ok()) << shape << " eps " << eps << ": " << (rep.errors.empty() ? "" : rep.errors[0]);
        if (rep.quality.min_dihedral_deg < 5.0) {
          bool named = false;
          for (const auto& w : rep.warnings) named = named || (contains(w, "sliver") && contains(w, name));
          EXPECT_TRUE(named) << shape << " eps " << eps << ": no sliver warning names " << name;
          EXPECT_EQ(rep.quality.min_dihedral_element, extra);
        }
      }

      const fs::path p = write_scene(dir, "s", m,
                                     material(3000.0, 0.3) +
                                         "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-9] }\n"
                                         "[storage]\nthreshold = 0.0\n[check]\nsamples = 4\n");
      scene::Model model;
      const std::string why = error_of([&] { model = scene::build_model(scene::load_scene(p)); });
      if (!why.empty()) {
        r.outcome = "rejected: " + why;
        EXPECT_TRUE(zero) << shape << " eps " << eps << ": a positive-volume mesh was refused: " << why;
        EXPECT_TRUE(contains(why, name)) << why;
        EXPECT_EQ(why.find('\n'), std::string::npos);
        rows.push_back(r);
        continue;
      }
      EXPECT_FALSE(zero) << shape << " eps " << eps << ": a zero-volume tet was accepted";
      const builder::BuildResult res = build(model);
      ASSERT_EQ(nonfinite_in(res.data), 0u) << shape << " eps " << eps;
      r.rcond = res.rcond;
      const builder::BankRef bank = builder::BankRef::of(res.data);
      std::vector<builder::ContactSet> sets = res.samples;
      builder::ContactSet at_q;  // press the extra node itself, and it with its face
      at_q.nodes = {static_cast<std::uint32_t>(m.nodes.size() - 1)};
      at_q.disp_m = {Eigen::Vector3d(0.2e-3, 0.1e-3, -1e-3)};
      sets.push_back(at_q);
      const builder::DirectSolver direct(model);
      for (const auto& s : sets) {
        const builder::Response got = builder::bank_response(bank, s, true);
        ASSERT_EQ(nonfinite_in(got), 0u);
        const builder::ResponseError e = builder::compare(got, direct.solve(s, model.stored));
        r.exact = std::max({r.exact, e.disp_max, e.force});
      }
      r.outcome = rep.quality.min_dihedral_deg < 5.0 ? "accepted, warned: sliver" : "accepted";
      EXPECT_LE(r.exact, 1e-12 + 1e-15 / eps) << shape << " eps " << eps;
      rows.push_back(r);
    }

  std::printf("\nOne degenerate tet on a 4 x 4 x 2 cm block (h = 1 cm), fourth node at eps * h above the face\n");
  std::printf("%7s %8s %12s %12s %11s %12s  %s\n", "shape", "eps", "min dihed", "|V|/edge^3", "rcond(K)", "vs direct",
              "outcome");
  for (const auto& r : rows)
    std::printf("%7s %8.0e %10.3g d %12.3e %11.3e %12.3e  %s\n", r.shape.c_str(), r.eps, r.dihedral, r.vol_rel, r.rcond,
                r.exact, r.outcome.c_str());
  std::fflush(stdout);
  if (!HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace tensorhap::extremes
