// Fuzz target for tensorhap::mesh::read_vtu (see mesh_fuzz.h).
#include <cstddef>
#include <cstdint>

#include "mesh_fuzz.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return mesh_fuzz::run([&] { return tensorhap::mesh::read_vtu(mesh_fuzz::text(data, size), "fuzz.vtu"); });
}
