// Fuzz target for tensorhap::mesh::read_vtk_legacy (see mesh_fuzz.h).
#include <cstddef>
#include <cstdint>

#include "mesh_fuzz.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return mesh_fuzz::run([&] { return tensorhap::mesh::read_vtk_legacy(mesh_fuzz::text(data, size), "fuzz.vtk"); });
}
