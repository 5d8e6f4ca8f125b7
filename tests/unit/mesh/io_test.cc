// Mesh readers: the real meshes in tests/data/meshes load with their published counts; the same cube written in
// every format (tests/data/meshes/small, see make_small.py) reads back identically from every reader; files
// written by gmsh, tetgen and VTK themselves (tests/data/meshes/generated, small/*.vtu) agree with the originals;
// every kind of bad input gives one InputError line naming the file, the line and the node or element.
#include "tensorhap/mesh/io.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "tensorhap/util/error.h"

namespace tensorhap::mesh {
namespace {

namespace fs = std::filesystem;
using Tet = std::array<std::uint32_t, 4>;

const fs::path kData = fs::path(TENSORHAP_TEST_DATA) / "meshes";

std::string slurp(const fs::path& p) { return read_file_bytes(p); }

// The message of the InputError fn throws; "" when it throws nothing. Other exceptions fail the test.
std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// What every successful read must satisfy, whatever the input.
void expect_consistent(const Mesh& m) {
  ASSERT_EQ(m.node_ids.size(), m.nodes.size());
  ASSERT_EQ(m.tet_ids.size(), m.tets.size());
  ASSERT_EQ(m.tet_tags.size(), m.tets.size());
  ASSERT_FALSE(m.tets.empty());
  for (const auto& x : m.nodes) ASSERT_TRUE(x.allFinite());
  for (const Tet& t : m.tets)
    for (std::uint32_t v : t) ASSERT_LT(v, m.nodes.size());
  for (const TaggedTriangle& t : m.triangles)
    for (std::uint32_t v : t.v) ASSERT_LT(v, m.nodes.size());
}

// ---------------------------------------------------------------------------------------------------------------
// Real meshes

TEST(MeshIoReal, LiverGmshV1) {
  const Mesh m = read_mesh(kData / "liver.msh");
  expect_consistent(m);
  EXPECT_EQ(m.format, "gmsh-v1");
  EXPECT_EQ(m.num_nodes(), 181u);
  EXPECT_EQ(m.num_tets(), 596u);
  EXPECT_TRUE(m.triangles.empty());
  EXPECT_EQ(m.source, (kData / "liver.msh").string());
  for (std::size_t i = 0; i < m.num_nodes(); ++i) ASSERT_EQ(m.node_ids[i], static_cast<std::int64_t>(i + 1));
  // "1 4 1 1 4 128 141 138 142": the first element, 1-based ids = positions + 1.
  EXPECT_EQ(m.tets[0], (Tet{127, 140, 137, 141}));
  EXPECT_EQ(m.tet_ids[0], 1);
  EXPECT_EQ(m.tet_tags[0], 1);
  EXPECT_DOUBLE_EQ(m.nodes[0].x(), -0.979259);
  EXPECT_DOUBLE_EQ(m.nodes[180].z(), 1.80584);
}

// Independent reading of a Gmsh v1 file with iostreams, to check the id mapping of liver2.msh.
struct PlainV1 {
  std::vector<std::int64_t> ids;
  std::vector<std::array<std::int64_t, 4>> tets;  // node ids
  std::vector<std::int64_t> tet_tags;
  std::size_t triangles = 0, lines = 0;
};

PlainV1 read_plain_v1(const fs::path& p) {
  std::istringstream in(slurp(p));
  PlainV1 r;
  std::string s;
  std::size_t n = 0;
  in >> s >> n;
  for (std::size_t i = 0; i < n; ++i) {
    std::int64_t id;
    double x, y, z;
    in >> id >> x >> y >> z;
    r.ids.push_back(id);
  }
  in >> s >> s >> n;
  for (std::size_t i = 0; i < n; ++i) {
    std::int64_t id, type, phys, elem, nn;
    in >> id >> type >> phys >> elem >> nn;
    std::vector<std::int64_t> v(static_cast<std::size_t>(nn));
    for (auto& x : v) in >> x;
    if (type == 4) {
      r.tets.push_back({v[0], v[1], v[2], v[3]});
      r.tet_tags.push_back(phys);
    }
    r.triangles += type == 2;
    r.lines += type == 1;
  }
  return r;
}

TEST(MeshIoReal, Liver2NonContiguousIdsAndMixedElements) {
  const Mesh m = read_mesh(kData / "liver2.msh");
  expect_consistent(m);
  EXPECT_EQ(m.num_nodes(), 507u);
  EXPECT_EQ(m.num_tets(), 1493u);
  EXPECT_EQ(m.triangles.size(), 860u);  // the 71 lines are skipped
  EXPECT_EQ(m.node_ids.front(), 2);
  EXPECT_EQ(m.node_ids.back(), 1393);
  const PlainV1 ref = read_plain_v1(kData / "liver2.msh");
  ASSERT_EQ(ref.ids, m.node_ids);
  ASSERT_EQ(ref.tets.size(), m.tets.size());
  EXPECT_EQ(ref.lines, 71u);
  for (std::size_t e = 0; e < m.tets.size(); ++e) {
    for (int k = 0; k < 4; ++k) ASSERT_EQ(m.node_ids[m.tets[e][k]], ref.tets[e][k]) << m.tet_name(e);
    ASSERT_EQ(m.tet_tags[e], ref.tet_tags[e]);
  }
}

TEST(MeshIoReal, BeamVega) {
  const Mesh m = read_mesh(kData / "beam3_tet.veg");
  expect_consistent(m);
  EXPECT_EQ(m.format, "vega");
  EXPECT_EQ(m.num_nodes(), 208u);
  EXPECT_EQ(m.num_tets(), 450u);
  EXPECT_EQ(m.node_ids.front(), 1);
  EXPECT_EQ(m.node_ids.back(), 208);
  EXPECT_EQ(m.tets.front(), (Tet{0, 52, 2, 1}));        // "1 1 53 3 2"
  EXPECT_EQ(m.tets.back(), (Tet{206, 154, 205, 155}));  // "450 207 155 206 156"
  EXPECT_DOUBLE_EQ(m.nodes[206].y(), 1.0);
}

TEST(MeshIoReal, BouIsNotAMesh) {
  EXPECT_EQ(error_of([] { read_mesh(kData / "beam3.bou"); }),
            (kData / "beam3.bou").string() +
                ": unknown mesh file extension '.bou' (known: .msh, .vtk, .vtu, .node/.ele, .veg, .mesh)");
}

void expect_same_mesh(const Mesh& a, const Mesh& b, bool tags = true) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (std::size_t i = 0; i < a.nodes.size(); ++i) ASSERT_EQ(a.nodes[i], b.nodes[i]) << "node " << i;
  ASSERT_EQ(a.tets, b.tets);
  if (tags) {
    EXPECT_EQ(a.tet_tags, b.tet_tags);
  }
}

// The same liver as converted by gmsh 4.8.4 into MSH 2.2, legacy VTK and MEDIT.
TEST(MeshIoReal, GmshConversionsOfLiverAgree) {
  const Mesh v1 = read_mesh(kData / "liver.msh");
  const Mesh v22 = read_mesh(kData / "generated" / "liver_v22.msh");
  const Mesh vtk = read_mesh(kData / "generated" / "liver.vtk");
  const Mesh medit = read_mesh(kData / "generated" / "liver.mesh");
  EXPECT_EQ(v22.format, "gmsh-v2.2");
  EXPECT_EQ(vtk.format, "vtk");
  EXPECT_EQ(medit.format, "medit");
  expect_same_mesh(v1, v22);
  expect_same_mesh(v1, vtk);  // tags from CELL_DATA "CellEntityIds"
  expect_same_mesh(v1, medit);
  EXPECT_EQ(vtk.node_ids[5], 5);  // VTK ids are the 0-based positions
  EXPECT_EQ(medit.node_ids[5], 6);
}

// tetgen 1.5 output of box.poly: "tetgen -pqa0.01 box.poly" (1-based) and "-pqa0.01Az" (0-based, region attribute).
TEST(MeshIoReal, TetgenOutput) {
  const Mesh one = read_mesh(kData / "generated" / "box.1.node");
  const Mesh zero = read_mesh(kData / "generated" / "boxz.1.ele");
  expect_consistent(one);
  expect_consistent(zero);
  EXPECT_EQ(one.format, "tetgen");
  EXPECT_EQ(one.num_nodes(), 154u);
  EXPECT_EQ(one.num_tets(), 321u);
  EXPECT_EQ(one.triangles.size(), 288u);
  EXPECT_EQ(one.node_ids.front(), 1);
  EXPECT_EQ(zero.node_ids.front(), 0);
  expect_same_mesh(one, zero, false);
  for (std::int32_t t : one.tet_tags) EXPECT_EQ(t, 0);
  for (std::int32_t t : zero.tet_tags) EXPECT_EQ(t, 1);  // -A: one region
  std::array<int, 7> per_marker{};
  for (const TaggedTriangle& t : one.triangles) {
    ASSERT_GE(t.tag, 1);
    ASSERT_LE(t.tag, 6);
    ++per_marker[static_cast<std::size_t>(t.tag)];
  }
  for (int k = 1; k <= 6; ++k) EXPECT_EQ(per_marker[static_cast<std::size_t>(k)], 48) << "facet " << k;
  EXPECT_EQ(one.tets[0], (Tet{62, 106, 110, 136}));  // "1 63 107 111 137"
}

// ---------------------------------------------------------------------------------------------------------------
// The same cube in every format

const std::vector<Eigen::Vector3d> kCubeNodes = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                                 {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
const std::vector<Tet> kCubeTets = {{0, 1, 2, 6}, {0, 2, 3, 6}, {0, 3, 7, 6}, {0, 7, 4, 6}, {0, 4, 5, 6}, {0, 5, 1, 6}};
const std::vector<std::int32_t> kCubeTags = {1, 1, 1, 2, 2, 2};
const std::vector<std::array<std::uint32_t, 3>> kCubeTris = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}};
const std::vector<std::int32_t> kCubeTriTags = {10, 10, 20, 20};

void expect_cube(const Mesh& m, bool tags, bool triangles) {
  expect_consistent(m);
  ASSERT_EQ(m.nodes, kCubeNodes) << m.source;
  EXPECT_EQ(m.tets, kCubeTets) << m.source;
  EXPECT_EQ(m.tet_tags, tags ? kCubeTags : std::vector<std::int32_t>(6, 0)) << m.source;
  if (!triangles) {
    EXPECT_TRUE(m.triangles.empty());
    return;
  }
  ASSERT_EQ(m.triangles.size(), kCubeTris.size()) << m.source;
  for (std::size_t t = 0; t < kCubeTris.size(); ++t) {
    EXPECT_EQ(m.triangles[t].v, kCubeTris[t]) << m.source;
    EXPECT_EQ(m.triangles[t].tag, kCubeTriTags[t]) << m.source;
  }
}

struct CubeFile {
  const char* file;
  const char* format;
  std::int64_t first_id;  // node_ids[0]
  bool tags, triangles;
};

class MeshIoCube : public ::testing::TestWithParam<CubeFile> {};

TEST_P(MeshIoCube, ReadsTheSameCube) {
  const CubeFile& c = GetParam();
  const Mesh m = read_mesh(kData / "small" / c.file);
  expect_cube(m, c.tags, c.triangles);
  EXPECT_EQ(m.format, c.format);
  EXPECT_EQ(m.node_ids[0], c.first_id);
  EXPECT_EQ(m.source, (kData / "small" / c.file).string());
}

INSTANTIATE_TEST_SUITE_P(
    AllFormats, MeshIoCube,
    ::testing::Values(
        CubeFile{"cube.msh", "gmsh-v2.2", 101, true, true}, CubeFile{"cube_v1.msh", "gmsh-v1", 101, true, true},
        CubeFile{"cube.vtk", "vtk", 0, true, true}, CubeFile{"cube_v51.vtk", "vtk", 0, true, true},
        CubeFile{"cube_ascii.vtu", "vtu", 0, true, true}, CubeFile{"cube_b64.vtu", "vtu", 0, true, true},
        CubeFile{"cube_b64_u64.vtu", "vtu", 0, true, true}, CubeFile{"cube_zlib.vtu", "vtu", 0, true, true},
        CubeFile{"cube_zlib_u64_blocks.vtu", "vtu", 0, true, true},
        CubeFile{"cube_appended_raw.vtu", "vtu", 0, true, true},
        CubeFile{"cube_appended_b64.vtu", "vtu", 0, true, true},
        CubeFile{"cube_appended_zlib_b64.vtu", "vtu", 0, true, true},
        CubeFile{"cube_bigendian.vtu", "vtu", 0, true, true}, CubeFile{"cube.node", "tetgen", 1, true, true},
        CubeFile{"cube.ele", "tetgen", 1, true, true}, CubeFile{"cube0.node", "tetgen", 0, true, true},
        CubeFile{"cube.veg", "vega", 1, false, false}, CubeFile{"cube.mesh", "medit", 1, true, true}),
    [](const auto& param_info) {
      std::string n = param_info.param.file;
      for (char& ch : n)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return n;
    });

TEST(MeshIoCube, GmshIdsAndNames) {
  const Mesh m = read_mesh(kData / "small" / "cube.msh");
  EXPECT_EQ(m.node_ids, (std::vector<std::int64_t>{101, 7, 55, 3, 1000, 42, 8, 9}));
  EXPECT_EQ(m.tet_ids, (std::vector<std::int64_t>{106, 107, 108, 109, 110, 111}));
  EXPECT_EQ(m.tet_name(0), "element 0 (id 106)");
  const std::map<std::int32_t, std::string> names = {{1, "liver"}, {2, "tumour"}, {10, "bottom"}, {20, "top"}};
  EXPECT_EQ(m.tag_names, names);
}

TEST(MeshIoCube, VtkTetIdsAreCellIndices) {
  // The vertex cell and the 4 triangles come first, so the tets are cells 5..10.
  EXPECT_EQ(read_mesh(kData / "small" / "cube.vtk").tet_ids, (std::vector<std::int64_t>{5, 6, 7, 8, 9, 10}));
  EXPECT_EQ(read_mesh(kData / "small" / "cube_zlib.vtu").tet_ids, (std::vector<std::int64_t>{4, 5, 6, 7, 8, 9}));
}

TEST(MeshIoCube, TetgenWithoutFaceFile) {
  const std::string node = slurp(kData / "small" / "cube.node"), ele = slurp(kData / "small" / "cube.ele");
  const Mesh m = read_tetgen(node, ele, "", "cube");
  expect_cube(m, true, false);
  EXPECT_EQ(m.tet_ids.front(), 1);
}

TEST(MeshIoVtu, SeveralPiecesAreMerged) {
  const std::string vtu = R"(<?xml version="1.0"?>
<!-- two pieces, one tet each; the second piece's indices are local to it -->
<VTKFile type="UnstructuredGrid" version="0.1">
 <UnstructuredGrid>
  <Piece NumberOfPoints="4" NumberOfCells="1">
   <Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0 0 0 1</DataArray></Points>
   <Cells>
    <DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3</DataArray>
    <DataArray type="Int32" Name="offsets" format="ascii">4</DataArray>
    <DataArray type="UInt8" Name="types" format="ascii">10</DataArray>
   </Cells>
   <CellData><DataArray type="Float64" Name="Region" format="ascii">3</DataArray></CellData>
  </Piece>
  <Piece NumberOfPoints='4' NumberOfCells='1'>
   <Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">
     5 0 0  6 0 0
     5 1 0  5 0 1
   </DataArray></Points>
   <Cells>
    <DataArray type="Int64" Name="connectivity" format="ascii">0 1 2 3</DataArray>
    <DataArray type="Int64" Name="offsets" format="ascii">4</DataArray>
    <DataArray type="Int8" Name="types" format="ascii">10</DataArray>
   </Cells>
  </Piece>
 </UnstructuredGrid>
</VTKFile>
)";
  const Mesh m = read_vtu(vtu, "two.vtu");
  expect_consistent(m);
  ASSERT_EQ(m.num_nodes(), 8u);
  EXPECT_EQ(m.tets, (std::vector<Tet>{{0, 1, 2, 3}, {4, 5, 6, 7}}));
  EXPECT_EQ(m.tet_tags, (std::vector<std::int32_t>{3, 0}));
  EXPECT_EQ(m.tet_ids, (std::vector<std::int64_t>{0, 1}));
  EXPECT_EQ(m.nodes[5], Eigen::Vector3d(6, 0, 0));
}

Mesh read_by_extension(const fs::path& p, const std::string& text);

// Variants that real files use: sections to skip, tags missing, free-form line wrapping, commas, extra columns.
TEST(MeshIoVariants, GmshSkipsUnknownSectionsAndKeepsNames) {
  const std::string text =
      "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Comments\nanything $Nodes\n$EndComments\n"
      "$PhysicalNames\n1\n3 5 \"body with spaces\"\n$EndPhysicalNames\n"
      "$Nodes\n5\n10 0 0 0\n20 1.5e0 0 0\n30 0 1 0\n40 0 0 +1\n50 1 1 1\n$EndNodes\n"
      "$Elements\n4\n1 15 2 0 1 10\n2 1 2 0 1 10 20\n3 4 3 5 1 0 10 20 30 40\n4 4 0 20 30 40 50\n$EndElements\n"
      "$NodeData\n1\n\"u\"\n$EndNodeData\n";
  const Mesh m = read_gmsh(text, "s.msh");
  expect_consistent(m);
  EXPECT_EQ(m.tets, (std::vector<Tet>{{0, 1, 2, 3}, {1, 2, 3, 4}}));
  EXPECT_EQ(m.tet_tags, (std::vector<std::int32_t>{5, 0}));  // the second has no tags at all
  EXPECT_EQ(m.tag_names.at(5), "body with spaces");
  EXPECT_EQ(m.nodes[3].z(), 1.0);
  EXPECT_EQ(m.nodes[1].x(), 1.5);
}

TEST(MeshIoVariants, MeditFreeFormat) {
  const std::string text =
      "MeshVersionFormatted 1\nDimension\n3\nVertices\n5\n0 0 0 1  1 0 0 1\n0 1 0 1\n0 0 1 1 1 1 1 2\n"
      "Tetrahedra 2\n1 2 3 4 7\n2 3 4 5 8 # comment\nNormals 1 0 0 1\nNormalAtVertices 1 1 1\nEND\nignored";
  const Mesh m = read_medit(text, "w.mesh");
  expect_consistent(m);
  EXPECT_EQ(m.tets, (std::vector<Tet>{{0, 1, 2, 3}, {1, 2, 3, 4}}));
  EXPECT_EQ(m.tet_tags, (std::vector<std::int32_t>{7, 8}));
  EXPECT_EQ(m.tet_ids, (std::vector<std::int64_t>{1, 2}));
}

TEST(MeshIoVariants, VegaCommasCommentsAndZeroBase) {
  const std::string text =
      "# comment\n*VERTICES\n4, 3, 0, 0\n0, 0, 0, 0\n1,1,0,0\n2 0 1 0\n3\t0\t0\t1\n"
      "*ELEMENTS\nTET\n1 4 0\n0, 0, 1, 2, 3\n*MATERIAL BODY\nENU, 1000, 3000, 0.45\n*SET s\n1, 2,\n";
  const Mesh m = read_vega(text, "z.veg");
  expect_consistent(m);
  EXPECT_EQ(m.tets, (std::vector<Tet>{{0, 1, 2, 3}}));
  EXPECT_EQ(m.node_ids, (std::vector<std::int64_t>{0, 1, 2, 3}));
  EXPECT_EQ(m.nodes[1], Eigen::Vector3d(1, 0, 0));
}

TEST(MeshIoVariants, TetgenFaceWithNeighbourColumnsAndComments) {
  const std::string node = "4 3 0 0  # header\n0 0 0 0\n1 1 0 0\n\n2 0 1 0\n3 0 0 1\n# generated\n";
  const std::string ele = "1 4 0\n0 0 1 2 3\n";
  const std::string face = "2 1\n0 0 2 1 -1 0 -1\n1 0 1 3 -2 0 -1\n";  // tetgen -nn adds two neighbours
  const Mesh m = read_tetgen(node, ele, face, "nn.node");
  expect_consistent(m);
  ASSERT_EQ(m.triangles.size(), 2u);
  EXPECT_EQ(m.triangles[1].v, (std::array<std::uint32_t, 3>{0, 1, 3}));
  EXPECT_EQ(m.triangles[1].tag, -2);
  EXPECT_EQ(error_of([&] { read_tetgen(node, "1 4 0\n0 0 1 2 4\n", "", "nn.node"); }),
            "nn.ele:2: element 0 (id 0) references node 4, which is not in nn.node (nodes 0..3)");
}

// Files saved on Windows: CRLF line ends and a UTF-8 byte order mark.
TEST(MeshIoVariants, CrLfAndByteOrderMark) {
  for (const char* f : {"cube.msh", "cube_v1.msh", "cube.vtk", "cube_ascii.vtu", "cube.veg", "cube.mesh"}) {
    std::string dos = "\xEF\xBB\xBF";
    for (char c : slurp(kData / "small" / f)) dos += c == '\n' ? std::string("\r\n") : std::string(1, c);
    const fs::path p = kData / "small" / f;
    const Mesh m = read_by_extension(p, dos);
    expect_cube(m, p.extension() != ".veg", p.extension() != ".veg");
  }
}

TEST(MeshIoVariants, VtkLegacyWithFieldTagsAndMetadata) {
  const Mesh m = read_mesh(kData / "small" / "cube_v51.vtk");  // written by VTK 9.1: FIELD + METADATA blocks
  expect_cube(m, true, true);
}

// ---------------------------------------------------------------------------------------------------------------
// Errors: one line, "file:line: what", naming the node or element.

const char* const kGmsh22 =
    "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n"
    "$Nodes\n5\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n5 1 1 1\n$EndNodes\n"
    "$Elements\n3\n1 15 2 0 1 1\n2 4 2 7 1 1 2 3 4\n3 4 2 8 1 2 3 4 5\n$EndElements\n";

std::string replaced(std::string s, const std::string& from, const std::string& to) {
  const std::size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

std::string gmsh_error(const std::string& text) {
  return error_of([&] { read_gmsh(text, "t.msh"); });
}

TEST(MeshIoErrors, GmshSmallFileReads) {
  const Mesh m = read_gmsh(kGmsh22, "t.msh");
  EXPECT_EQ(m.tets, (std::vector<Tet>{{0, 1, 2, 3}, {1, 2, 3, 4}}));
  EXPECT_EQ(m.tet_tags, (std::vector<std::int32_t>{7, 8}));
  EXPECT_EQ(m.source, "t.msh");
}

TEST(MeshIoErrors, Gmsh) {
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2 4 2 7 1 1 2 3 4", "2 4 2 7 1 1 2 3 9000")),
            "t.msh:15: element 0 (id 2) references node id 9000, which is not in $Nodes");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "3 4 2 8 1 2 3 4 5\n$EndElements\n", "")),
            "t.msh:15: file ended inside $Elements: expected 3 elements, got 2");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "3 4 2 8 1 2 3 4 5\n", "")),
            "t.msh:16: $Elements ended ($EndElements) after 2 of 3 elements");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "4 0 0 1\n", "2 0 0 1\n")),
            "t.msh:9: node 3 has id 2, already used by node 1 (line 7)");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "3 4 2 8 1 2 3 4 5", "3 11 2 8 1 2 3 4 5 1 2 3 4 5 1")),
            "t.msh:16: element id 3: second-order tets are not supported (element type 11); mesh with order 1");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "1 15 2 0 1 1", "1 77 2 0 1 1")),
            "t.msh:14: element id 1: unknown Gmsh element type 77");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2 4 2 7 1 1 2 3 4", "2 4 2 7 1 1 2 3")),
            "t.msh:15: element id 2: line ends before its nodes");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2 4 2 7 1 1 2 3 4", "2 4 2 7 1 1 2 3 4 5")),
            "t.msh:15: element id 2 (type 4): unexpected field '5' after its 4 nodes");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2 1 0 0", "2 nan 0 0")),
            "t.msh:7: node 1 (id 2) has a non-finite coordinate 'nan'");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2 1 0 0", "2 1e999 0 0")),
            "t.msh:7: node 1 (id 2) has a non-finite coordinate '1e999'");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2 1 0 0", "2 1,5 0 0")),
            "t.msh:7: node 1 (id 2): expected a coordinate, got '1,5'");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2.2 0 8", "4.1 0 8")),
            "t.msh:2: MSH version 4.1 is not supported (only v1 and v2 ASCII): re-save with gmsh -save -format msh22");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "2.2 0 8", "2.2 1 8")),
            "t.msh:2: binary MSH is not supported: re-save as ASCII with gmsh -save -format msh22 (without -bin)");
  EXPECT_EQ(gmsh_error(replaced(kGmsh22, "$Nodes\n5\n", "$Nodes\n4000000000\n")),
            "t.msh:11: $Nodes ended ($EndNodes) after 5 of 4000000000 nodes");
  EXPECT_EQ(gmsh_error("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0 0 0\n$EndNodes\n$Elements\n1\n"
                       "1 2 2 0 1 1 1 1\n$EndElements\n"),
            "t.msh: no tetrahedra (element type 4) among the 1 elements");
  EXPECT_EQ(gmsh_error("hello\n"), "t.msh:1: expected a section such as $MeshFormat, $Nodes or $Elements, got 'hello'");
  EXPECT_EQ(gmsh_error(""), "t.msh: no $Nodes (or $NOD) section: not a Gmsh mesh");
  EXPECT_EQ(gmsh_error("$Comments\nabc\n"), "t.msh:2: file ended inside $Comments (line 1): no $EndComments");
  // v1: the node count of each element is given and must match its type.
  EXPECT_EQ(gmsh_error("$NOD\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n$ENDNOD\n$ELM\n1\n1 4 1 1 3 1 2 3\n$ENDELM\n"),
            "t.msh:10: element id 1 of type 4 lists 3 nodes; that type has 4");
  EXPECT_EQ(gmsh_error("$NOD\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n$ENDNOD\n$ELM\n1\n1 4 1 1 4 1 2 3 5\n$ENDELM\n"),
            "t.msh:10: element 0 (id 1) references node id 5, which is not in $NOD");
  EXPECT_EQ(gmsh_error("$NOD\n4\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n$ENDNOD\n$ELM\n2\n1 4 1 1 4 1 2 3 4\n"),
            "t.msh:10: file ended inside $ELM: expected 2 elements, got 1");
}

TEST(MeshIoErrors, GmshRealFileMessage) {
  // The example of the brief: liver.msh with one reference changed.
  const std::string text = replaced(slurp(kData / "liver.msh"), "\n18 4 1 1 4 143 ", "\n18 4 1 1 4 9000 ");
  EXPECT_EQ(gmsh_error(text), "t.msh:204: element 17 (id 18) references node id 9000, which is not in $NOD");
}

TEST(MeshIoErrors, VtkLegacy) {
  const std::string good = slurp(kData / "small" / "cube.vtk");
  auto err = [](const std::string& t) { return error_of([&] { read_vtk_legacy(t, "c.vtk"); }); };
  EXPECT_EQ(err(replaced(good, "ASCII", "BINARY")),
            "c.vtk:3: binary legacy VTK is not supported: save it as ASCII, or as .vtu (XML, binary allowed)");
  EXPECT_EQ(err(replaced(good, "4 0 3 7 6", "4 0 3 7 99")),
            "c.vtk:22: cell 7 (tetra) references point 99, but POINTS has 8");
  EXPECT_EQ(err(replaced(good, "4 0 3 7 6", "3 0 3 7 6")),
            "c.vtk:25: CELLS declares 48 values but its 11 cells hold 45");
  EXPECT_EQ(err(replaced(good, "CELL_TYPES 11\n1\n5", "CELL_TYPES 11\n1\n99")),
            "c.vtk:28: cell 1: unknown VTK cell type 99");
  EXPECT_EQ(err(replaced(good, "CELL_TYPES 11\n1\n5", "CELL_TYPES 11\n1\n10")),
            "c.vtk:28: cell 1 has type 10 (tetra) but 3 points");
  EXPECT_EQ(err(replaced(good, "CELL_TYPES 11\n1\n5", "CELL_TYPES 11\n1\n24")),
            "c.vtk:28: cell 1: second-order (and higher) tets are not supported (VTK cell type 24)");
  EXPECT_EQ(err(replaced(good, "UNSTRUCTURED_GRID", "POLYDATA")),
            "c.vtk:4: DATASET 'POLYDATA' is not supported: only UNSTRUCTURED_GRID holds a tet mesh");
  EXPECT_EQ(err(replaced(good, "1 1 1\n", "1 inf 1\n")), "c.vtk:12: point 6 has a non-finite coordinate 'inf'");
  EXPECT_EQ(err(good.substr(0, good.find("0 1 1\n"))), "c.vtk:12: file ended inside POINTS: expected 8 points, got 7");
  EXPECT_EQ(err(replaced(good, "# vtk DataFile", "# vtk Data")),
            "c.vtk:1: not a legacy VTK file: the first line must be '# vtk DataFile Version x.y'");
  EXPECT_EQ(err(replaced(good, "LOOKUP_TABLE default\n0\n10", "LOOKUP_TABLE default\n0\n10.5")),
            "c.vtk:55: SCALARS tag: cell 1 has tag '10.5', not a 32-bit integer");
}

TEST(MeshIoErrors, Vtu) {
  const std::string ascii = slurp(kData / "small" / "cube_ascii.vtu");
  const std::string zlib = slurp(kData / "small" / "cube_zlib.vtu");
  auto err = [](const std::string& t) { return error_of([&] { read_vtu(t, "c.vtu"); }); };
  EXPECT_EQ(err(ascii.substr(0, ascii.size() / 2)).substr(0, 31), "c.vtu:22: file ended inside <Va");
  EXPECT_EQ(err(replaced(ascii, "NumberOfPoints=\"8\"", "NumberOfPoints=\"9\"")),
            "c.vtu:14: Piece 0: 24 point coordinates for NumberOfPoints=9 (expected 27)");
  EXPECT_EQ(err(replaced(ascii, "type=\"UnstructuredGrid\"", "type=\"PolyData\"")),
            "c.vtu:2: VTKFile type 'PolyData' is not supported: only UnstructuredGrid holds a tet mesh");
  EXPECT_EQ(err(replaced(zlib, "vtkZLibDataCompressor", "vtkLZ4DataCompressor")),
            "c.vtu:2: compressor 'vtkLZ4DataCompressor' is not supported: only vtkZLibDataCompressor (zlib)");
  EXPECT_EQ(err(replaced(ascii, "</Cells>", "</Cellz>")), "c.vtu:46: end tag </Cellz> does not match <Cells>");
  EXPECT_EQ(err("<VTKFile type=\"UnstructuredGrid\"><UnstructuredGrid></UnstructuredGrid></VTKFile>"),
            "c.vtu:1: no <Piece> in <UnstructuredGrid>");
  EXPECT_EQ(err("garbage"), "c.vtu: not a VTK XML file: no <VTKFile> element");
  // A point index beyond the piece: VTK cannot tell the value's line in binary data, so the array's line is named.
  const std::string bad_ref = replaced(ascii, "0 1 2 6 0 2\n", "0 1 2 6 0 9\n");
  EXPECT_EQ(err(bad_ref), "c.vtu:30: Piece 0: cell 5 (tetra) references point 9, but the piece has 8 points");
  // Base64 with a character outside the alphabet, and a zlib block that does not inflate.
  const std::size_t at = zlib.find("format=\"binary\"");
  const std::size_t data = zlib.find('\n', at) + 1;
  std::string bad64 = zlib;
  bad64[zlib.find_first_not_of(' ', data) + 2] = '*';
  EXPECT_EQ(err(bad64), "c.vtu:8: Piece 0 cell data 'gmsh:physical': invalid base64 data");
  std::string badz = zlib;
  const std::size_t z = badz.find("eF", data);  // the zlib stream starts with 0x78 = "eF" in base64
  badz[z + 4] = badz[z + 4] == 'A' ? 'B' : 'A';
  EXPECT_EQ(err(badz), "c.vtu:8: Piece 0 cell data 'gmsh:physical': zlib block 0 of 1 is corrupt");
}

// A compressed array whose header claims an absurd size must fail without allocating it.
TEST(MeshIoErrors, VtuHugeClaimsDoNotAllocate) {
  auto b64 = [](const std::string& bytes) {
    static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (std::size_t i = 0; i < bytes.size(); i += 3) {
      std::uint32_t w = 0;
      const std::size_t n = std::min<std::size_t>(3, bytes.size() - i);
      for (std::size_t k2 = 0; k2 < 3; ++k2) w = (w << 8) | (k2 < n ? static_cast<unsigned char>(bytes[i + k2]) : 0u);
      for (std::size_t k2 = 0; k2 < 4; ++k2) out += k2 <= n ? k[(w >> (18 - 6 * k2)) & 63] : '=';
    }
    return out;
  };
  auto u64 = [](std::uint64_t v) { return std::string(reinterpret_cast<const char*>(&v), 8); };
  auto vtu = [](const std::string& header_type, const std::string& points) {
    return "<VTKFile type=\"UnstructuredGrid\" header_type=\"" + header_type +
           "\" compressor=\"vtkZLibDataCompressor\"><UnstructuredGrid><Piece NumberOfPoints=\"1\" NumberOfCells=\"0\">"
           "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"binary\">" +
           points + "</DataArray></Points></Piece></UnstructuredGrid></VTKFile>";
  };
  // 1 block of 2^50 bytes from 10 compressed bytes.
  const std::string claim = b64(u64(1) + u64(1ull << 50) + u64(0) + u64(10)) + b64("0123456789");
  EXPECT_EQ(error_of([&] { read_vtu(vtu("UInt64", claim), "h.vtu"); }),
            "h.vtu:1: Piece 0 points: zlib block 0 claims 1125899906842624 bytes from 10 compressed bytes");
  // 2^40 blocks.
  const std::string blocks = b64(u64(1ull << 40) + u64(64) + u64(0));
  EXPECT_EQ(error_of([&] { read_vtu(vtu("UInt64", blocks), "h.vtu"); }),
            "h.vtu:1: Piece 0 points: the zlib header announces 1099511627776 blocks, more than the data holds");
}

TEST(MeshIoErrors, TetGen) {
  const std::string node = slurp(kData / "small" / "cube.node"), ele = slurp(kData / "small" / "cube.ele"),
                    face = slurp(kData / "small" / "cube.face");
  auto err = [](const std::string& n, const std::string& e, const std::string& f) {
    return error_of([&] { read_tetgen(n, e, f, "dir/cube"); });
  };
  EXPECT_EQ(err(node, replaced(ele, "3 1 4 8 7", "3 1 4 8 9"), face),
            "dir/cube.ele:4: element 2 (id 3) references node 9, which is not in dir/cube.node (nodes 1..8)");
  EXPECT_EQ(err(node, replaced(ele, "6 4 1", "6 10 1"), face),
            "dir/cube.ele:1: second-order tets are not supported (10 nodes per tet; remesh without -o2)");
  EXPECT_EQ(err(replaced(node, "\n4 ", "\n5 "), ele, face),
            "dir/cube.node:6: node 3 is numbered 5, expected 4 (TetGen numbers nodes consecutively)");
  EXPECT_EQ(err(node, ele.substr(0, ele.rfind("6 1 6 2 7")), face),
            "dir/cube.ele:6: file ended: expected 6 tetrahedra, got 5");
  EXPECT_EQ(err(replaced(node, "0.5 1\n", "0.5\n"), ele, face),
            "dir/cube.node:4: node 1 (id 2): line ends before its 1 attributes and 1 markers");
  EXPECT_EQ(err(node, ele, replaced(face, "1 1 3 2 10", "1 1 3 2 x")),
            "dir/cube.face:2: expected the boundary marker of face 0 (id 1), got 'x'");
  EXPECT_EQ(err(node, ele + "7 1 2 3 4 1\n", face),
            "dir/cube.ele:8: more lines than the 6 tetrahedra the header declares");
}

TEST(MeshIoErrors, ReadMeshTetgenSiblings) {
  const fs::path dir = fs::temp_directory_path() / ("mesh_io_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  fs::copy_file(kData / "small" / "cube.ele", dir / "only.ele", fs::copy_options::overwrite_existing);
  EXPECT_EQ(error_of([&] { read_mesh(dir / "only.ele"); }),
            (dir / "only.ele").string() + ": a TetGen mesh needs its .node file " + (dir / "only.node").string() +
                ", which does not exist");
  fs::copy_file(kData / "small" / "cube.node", dir / "only.node", fs::copy_options::overwrite_existing);
  const Mesh m = read_mesh(dir / "only.node");  // no .face: no triangles
  expect_cube(m, true, false);
  fs::remove_all(dir);
}

TEST(MeshIoErrors, Vega) {
  const std::string good = slurp(kData / "small" / "cube.veg");
  auto err = [](const std::string& t) { return error_of([&] { read_vega(t, "c.veg"); }); };
  EXPECT_EQ(err(replaced(good, "TET", "CUBIC")),
            "c.veg:16: CUBIC (hexahedral) Vega meshes are not supported: only TET");
  EXPECT_EQ(err(replaced(good, "3 1 4 8 7", "3 1 4 8 9")),
            "c.veg:20: element 2 (id 3) references vertex 9, but the vertices are numbered 1..8");
  EXPECT_EQ(err(replaced(good, "8 0 1 1\n", "")), "c.veg:14: *ELEMENTS after 7 of the 8 vertices *VERTICES declares");
  EXPECT_EQ(err(good.substr(0, good.find("6 1 6 2 7"))),
            "c.veg:22: file ended inside *ELEMENTS: expected 6 elements, got 5");
  EXPECT_EQ(err("*INCLUDE other.veg\n"), "c.veg:1: *INCLUDE is not supported: paste the included file in");
  EXPECT_EQ(err(replaced(good, "2 1 0 0", "2 1 0 nan")), "c.veg:7: node 1 (id 2) has a non-finite coordinate 'nan'");
  EXPECT_EQ(err("# nothing\n"), "c.veg: no *VERTICES section: not a Vega .veg file");
}

TEST(MeshIoErrors, Medit) {
  const std::string good = slurp(kData / "small" / "cube.mesh");
  auto err = [](const std::string& t) { return error_of([&] { read_medit(t, "c.mesh"); }); };
  EXPECT_EQ(err(replaced(good, "1 4 8 7 1", "1 4 8 9 1")),
            "c.mesh:32: element 2 (id 3) references vertex 9, but there are 8 vertices (numbered from 1)");
  EXPECT_EQ(err(good.substr(0, good.find("1 8 5 7"))), "c.mesh:32: file ended inside Tetrahedra: expected 6, got 3");
  EXPECT_EQ(err(replaced(good, "Corners", "Cornerz")), "c.mesh:37: unknown MEDIT keyword 'Cornerz'");
  EXPECT_EQ(err(replaced(good, "End", "")), "c.mesh:41: file ended without End: truncated?");
  EXPECT_EQ(err(replaced(good, "Dimension 3", "Dimension 2")),
            "c.mesh:3: Dimension 2 is not supported: a tet mesh needs 3");
  EXPECT_EQ(err(replaced(good, "tetrahedra", "TetrahedraP2")),
            "c.mesh:28: second-order tets are not supported (TetrahedraP2)");
}

TEST(MeshIoErrors, ReadMeshFiles) {
  EXPECT_EQ(error_of([] { read_mesh("/nonexistent/x.msh"); }),
            "/nonexistent/x.msh: cannot open file: No such file or directory");
  const fs::path dir = fs::temp_directory_path() / ("mesh_io_dir_" + std::to_string(::getpid()) + ".vtu");
  fs::create_directories(dir);
  EXPECT_EQ(error_of([&] { read_mesh(dir); }), dir.string() + ": is a directory, not a file");
  fs::remove_all(dir);
  EXPECT_EQ(error_of([] { read_mesh("x.stl"); }),
            "x.stl: unknown mesh file extension '.stl' (known: .msh, .vtk, .vtu, .node/.ele, .veg, .mesh)");
}

// ---------------------------------------------------------------------------------------------------------------
// Robustness: every prefix of every small file either reads to a consistent mesh or gives an InputError.

Mesh read_by_extension(const fs::path& p, const std::string& text) {
  const std::string ext = p.extension().string(), name = p.filename().string();
  if (ext == ".msh") return read_gmsh(text, name);
  if (ext == ".vtk") return read_vtk_legacy(text, name);
  if (ext == ".vtu") return read_vtu(text, name);
  if (ext == ".veg") return read_vega(text, name);
  if (ext == ".mesh") return read_medit(text, name);
  throw std::logic_error("no reader for " + name);
}

TEST(MeshIoRobust, EveryPrefixFailsCleanlyOrReads) {
  for (const auto& entry : fs::directory_iterator(kData / "small")) {
    const fs::path p = entry.path();
    const std::string ext = p.extension().string();
    if (ext != ".msh" && ext != ".vtk" && ext != ".vtu" && ext != ".veg" && ext != ".mesh") continue;
    const std::string text = slurp(p);
    for (std::size_t n = 0; n < text.size(); ++n) {
      try {
        const Mesh m = read_by_extension(p, text.substr(0, n));
        expect_consistent(m);
      } catch (const InputError& e) {
        const std::string what = e.what();
        ASSERT_EQ(what.rfind(p.filename().string() + ":", 0), 0u) << what;
        ASSERT_EQ(what.find('\n'), std::string::npos) << what;
      }
    }
  }
  const std::string node = slurp(kData / "small" / "cube.node"), ele = slurp(kData / "small" / "cube.ele"),
                    face = slurp(kData / "small" / "cube.face");
  for (std::size_t n = 0; n < ele.size(); ++n) {
    for (int which = 0; which < 3; ++which) {
      try {
        const Mesh m = read_tetgen(which == 0 ? node.substr(0, n) : node, which == 1 ? ele.substr(0, n) : ele,
                                   which == 2 ? face.substr(0, n) : face, "cube");
        expect_consistent(m);
      } catch (const InputError&) {
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Speed: a million nodes must not take long (the readers use from_chars, not iostreams per token).

TEST(MeshIoSpeed, MillionNodeGmshFile) {
  constexpr std::size_t kNodes = 1000000, kTets = 1000000;
  std::string s = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n" + std::to_string(kNodes) + "\n";
  s.reserve(90u << 20);
  char buf[128];
  for (std::size_t i = 0; i < kNodes; ++i) {
    const int n = std::snprintf(buf, sizeof buf, "%zu %.15g %.15g %.15g\n", i + 1, 0.001 * static_cast<double>(i),
                                std::sin(static_cast<double>(i)), 1.0 / static_cast<double>(i + 1));
    s.append(buf, static_cast<std::size_t>(n));
  }
  s += "$EndNodes\n$Elements\n" + std::to_string(kTets) + "\n";
  for (std::size_t e = 0; e < kTets; ++e) {
    const std::size_t a = (e * 7919) % (kNodes - 3);
    const int n = std::snprintf(buf, sizeof buf, "%zu 4 2 1 1 %zu %zu %zu %zu\n", e + 1, a + 1, a + 2, a + 3, a + 4);
    s.append(buf, static_cast<std::size_t>(n));
  }
  s += "$EndElements\n";
  const auto t0 = std::chrono::steady_clock::now();
  const Mesh m = read_gmsh(s, "big.msh");
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("read %zu MB, %zu nodes, %zu tets in %.2f s\n", s.size() >> 20, m.num_nodes(), m.num_tets(), secs);
  ASSERT_EQ(m.num_nodes(), kNodes);
  ASSERT_EQ(m.num_tets(), kTets);
  EXPECT_EQ(m.tets[1], (Tet{7919, 7920, 7921, 7922}));
  EXPECT_LT(secs, 20.0);  // ~1 s in a release build; generous for sanitizer builds on a shared machine
}

}  // namespace
}  // namespace tensorhap::mesh
