#!/usr/bin/python3
"""Writes the small test meshes of this folder: one unit cube split into 6 tets, in every format the readers know.

Every file holds the same 8 nodes (same order), the same 6 tets (tags 1,1,1,2,2,2) and, where the format has
boundary elements, the same 4 triangles (tags 10,10,20,20). io_test.cc checks that all readers agree.
The text formats are written here by hand; the VTU variants (and one legacy VTK file) are written by VTK itself
(Debian's python3-vtk9), so the tests check the reader against the real writer: run with /usr/bin/python3.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

NODES = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
TETS = [(0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)]
TET_TAGS = [1, 1, 1, 2, 2, 2]
TRIS = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7)]
TRI_TAGS = [10, 10, 20, 20]
# Gmsh ids: unordered and not contiguous, as real files have after editing.
GMSH_IDS = [101, 7, 55, 3, 1000, 42, 8, 9]


def write(name, text):
    with open(os.path.join(HERE, name), "w", newline="\n") as f:
        f.write(text)


def gmsh_v22():
    s = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n"
    s += '$PhysicalNames\n4\n2 10 "bottom"\n2 20 "top"\n3 1 "liver"\n3 2 "tumour"\n$EndPhysicalNames\n'
    s += "$Nodes\n%d\n" % len(NODES)
    s += "".join("%d %g %g %g\n" % ((i,) + p) for i, p in zip(GMSH_IDS, NODES))
    s += "$EndNodes\n"
    els = ["15 2 0 1 %d" % GMSH_IDS[0], "1 2 5 3 %d %d" % (GMSH_IDS[0], GMSH_IDS[1])]  # a point, a line
    els += ["2 2 %d 4 %d %d %d" % ((t,) + tuple(GMSH_IDS[v] for v in tri)) for tri, t in zip(TRIS, TRI_TAGS)]
    els += ["4 2 %d 9 %d %d %d %d" % ((t,) + tuple(GMSH_IDS[v] for v in tet)) for tet, t in zip(TETS, TET_TAGS)]
    s += "$Elements\n%d\n" % len(els)
    s += "".join("%d %s\n" % (100 + k, e) for k, e in enumerate(els))
    s += "$EndElements\n"
    write("cube.msh", s)


def gmsh_v1():
    s = "$NOD\n%d\n" % len(NODES)
    s += "".join("%d %g %g %g\n" % ((i,) + p) for i, p in zip(GMSH_IDS, NODES))
    s += "$ENDNOD\n"
    els = ["1 5 3 2 %d %d" % (GMSH_IDS[0], GMSH_IDS[1])]
    els += ["2 %d 4 3 %d %d %d" % ((t,) + tuple(GMSH_IDS[v] for v in tri)) for tri, t in zip(TRIS, TRI_TAGS)]
    els += ["4 %d 9 4 %d %d %d %d" % ((t,) + tuple(GMSH_IDS[v] for v in tet)) for tet, t in zip(TETS, TET_TAGS)]
    s += "$ELM\n%d\n" % len(els)
    s += "".join("%d %s\n" % (1 + k, e) for k, e in enumerate(els))
    s += "$ENDELM\n"
    write("cube_v1.msh", s)


def vtk_legacy():
    # Classic layout, with a vertex cell and the triangles mixed in (tags in CELL_DATA).
    cells = [(1, (0,))] + [(5, t) for t in TRIS] + [(10, t) for t in TETS]
    tags = [0] + TRI_TAGS + TET_TAGS
    s = "# vtk DataFile Version 3.0\ncube, hand-written\nASCII\nDATASET UNSTRUCTURED_GRID\n"
    s += "POINTS %d float\n" % len(NODES) + "".join("%g %g %g\n" % p for p in NODES)
    s += "CELLS %d %d\n" % (len(cells), sum(1 + len(c) for _, c in cells))
    s += "".join("%d %s\n" % (len(c), " ".join(map(str, c))) for _, c in cells)
    s += "CELL_TYPES %d\n" % len(cells) + "".join("%d\n" % t for t, _ in cells)
    s += "CELL_DATA %d\nSCALARS quality float 1\nLOOKUP_TABLE default\n" % len(cells)
    s += "".join("0.5\n" for _ in cells)
    s += "SCALARS tag int 1\nLOOKUP_TABLE default\n" + "".join("%d\n" % t for t in tags)
    s += "POINT_DATA %d\nVECTORS disp double\n" % len(NODES) + "".join("0 0 0\n" for _ in NODES)
    write("cube.vtk", s)


def medit():
    s = "MeshVersionFormatted 2\n\nDimension 3\n\n# the unit cube\nVertices\n%d\n" % len(NODES)
    s += "".join("%g %g %g 0\n" % p for p in NODES)
    s += "\nEdges\n1\n1 2 0\n"
    s += "\nTriangles\n%d\n" % len(TRIS) + "".join("%d %d %d %d\n" % (tuple(v + 1 for v in t) + (g,))
                                                    for t, g in zip(TRIS, TRI_TAGS))
    s += "\ntetrahedra\n%d\n" % len(TETS) + "".join("%d %d %d %d %d\n" % (tuple(v + 1 for v in t) + (g,))
                                                    for t, g in zip(TETS, TET_TAGS))
    s += "\nCorners\n2\n1 7\n\nEnd\n"
    write("cube.mesh", s)


def tetgen(stem, first):
    s = "# cube, %d-based\n%d 3 1 1\n" % (first, len(NODES))
    s += "".join("%d %g %g %g 0.5 %d\n" % ((i + first,) + p + (i % 2,)) for i, p in enumerate(NODES))
    write(stem + ".node", s)
    s = "%d 4 1\n" % len(TETS) + "".join("%d %d %d %d %d %d\n" % ((k + first,) + tuple(v + first for v in t) + (g,))
                                         for k, (t, g) in enumerate(zip(TETS, TET_TAGS)))
    write(stem + ".ele", s)
    s = "%d 1\n" % len(TRIS) + "".join("%d %d %d %d %d\n" % ((k + first,) + tuple(v + first for v in t) + (g,))
                                       for k, (t, g) in enumerate(zip(TRIS, TRI_TAGS)))
    write(stem + ".face", s)


def vega():
    s = "# Vega mesh file.\n# %d vertices, %d elements\n\n*VERTICES\n%d 3 0 0\n" % (len(NODES), len(TETS), len(NODES))
    s += "".join("%d %g %g %g\n" % ((i + 1,) + p) for i, p in enumerate(NODES))
    s += "\n*ELEMENTS\nTET\n%d 4 0\n" % len(TETS)
    s += "".join("%d %d %d %d %d\n" % ((k + 1,) + tuple(v + 1 for v in t)) for k, t in enumerate(TETS))
    s += "\n*MATERIAL BODY\nENU, 1000, 3000, 0.45\n\n*REGION\nallElements, BODY\n"
    write("cube.veg", s)


def vtk_files():
    import vtk
    grid = vtk.vtkUnstructuredGrid()
    pts = vtk.vtkPoints()
    pts.SetDataTypeToDouble()
    for p in NODES:
        pts.InsertNextPoint(*p)
    grid.SetPoints(pts)
    tag = vtk.vtkIntArray()
    tag.SetName("gmsh:physical")
    for t, g in zip(TRIS, TRI_TAGS):
        grid.InsertNextCell(vtk.VTK_TRIANGLE, 3, t)
        tag.InsertNextValue(g)
    for t, g in zip(TETS, TET_TAGS):
        grid.InsertNextCell(vtk.VTK_TETRA, 4, t)
        tag.InsertNextValue(g)
    grid.GetCellData().AddArray(tag)

    def xml(name, mode, compress=False, header64=False, big=False, block=None):
        w = vtk.vtkXMLUnstructuredGridWriter()
        w.SetInputData(grid)
        w.SetFileName(os.path.join(HERE, name))
        {"ascii": w.SetDataModeToAscii, "binary": w.SetDataModeToBinary, "appended": w.SetDataModeToAppended}[mode]()
        if mode == "appended":
            w.SetEncodeAppendedData(name.endswith("_b64.vtu"))
        if compress:
            w.SetCompressorTypeToZLib()
        else:
            w.SetCompressorTypeToNone()
        if header64:
            w.SetHeaderTypeToUInt64()
        if big:
            w.SetByteOrderToBigEndian()
        if block:
            w.SetBlockSize(block)
        assert w.Write() == 1

    xml("cube_ascii.vtu", "ascii")
    xml("cube_b64.vtu", "binary")
    xml("cube_b64_u64.vtu", "binary", header64=True)
    xml("cube_zlib.vtu", "binary", compress=True)
    xml("cube_zlib_u64_blocks.vtu", "binary", compress=True, header64=True, block=40)  # several zlib blocks
    xml("cube_appended_raw.vtu", "appended", compress=True)
    xml("cube_appended_b64.vtu", "appended")
    xml("cube_appended_zlib_b64.vtu", "appended", compress=True)
    xml("cube_bigendian.vtu", "binary", compress=True, big=True, block=24)

    w = vtk.vtkUnstructuredGridWriter()  # VTK 9 writes the 5.1 layout (OFFSETS/CONNECTIVITY)
    w.SetInputData(grid)
    w.SetFileName(os.path.join(HERE, "cube_v51.vtk"))
    assert w.Write() == 1


if __name__ == "__main__":
    gmsh_v22()
    gmsh_v1()
    vtk_legacy()
    medit()
    tetgen("cube", 1)
    tetgen("cube0", 0)
    vega()
    if "--no-vtk" not in sys.argv:
        vtk_files()
