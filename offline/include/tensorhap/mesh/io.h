// Mesh readers. Every reader takes the whole file as text (or bytes) so fuzzers and tests can feed memory.
// All throw tensorhap::InputError with "name:line: what" on bad input and never crash; they do not validate
// geometry (see check.h) but they do validate every index they read.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "tensorhap/mesh/mesh.h"

namespace tensorhap::mesh {

/// Reads a mesh, choosing the reader from the extension: .msh (Gmsh v1 or v2.2 ASCII), .vtk (legacy ASCII
/// UNSTRUCTURED_GRID), .vtu (XML; ascii, base64 binary, zlib-compressed), .node/.ele (TetGen; the sibling file is
/// found by name, an optional .face gives boundary tags), .veg (Vega, 1-based), .mesh (MEDIT).
Mesh read_mesh(const std::filesystem::path& path);

Mesh read_gmsh(std::string_view text, const std::string& name);
Mesh read_vtk_legacy(std::string_view text, const std::string& name);
Mesh read_vtu(std::string_view text, const std::string& name);
/// face_text may be empty (no boundary tags). name is the common stem ("dir/x"; a trailing .node/.ele/.face is
/// dropped), and messages name the file at fault: "dir/x.ele:12: ...".
Mesh read_tetgen(std::string_view node_text, std::string_view ele_text, std::string_view face_text,
                 const std::string& name);
Mesh read_vega(std::string_view text, const std::string& name);
Mesh read_medit(std::string_view text, const std::string& name);

/// Reads a whole file into memory; throws InputError naming the file when it cannot be read.
std::string read_file_bytes(const std::filesystem::path& path);

}  // namespace tensorhap::mesh
