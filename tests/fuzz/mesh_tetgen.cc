// Fuzz target for tensorhap::mesh::read_tetgen (see mesh_fuzz.h). The input is the .node, .ele and (optional)
// .face texts separated by NUL bytes; a missing part is empty.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "mesh_fuzz.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string_view rest = mesh_fuzz::text(data, size), part[3];
  for (int k = 0; k < 3; ++k) {
    const std::size_t nul = k < 2 ? rest.find('\0') : std::string_view::npos;
    part[k] = rest.substr(0, nul);
    rest = nul == std::string_view::npos ? std::string_view() : rest.substr(nul + 1);
  }
  return mesh_fuzz::run([&] { return tensorhap::mesh::read_tetgen(part[0], part[1], part[2], "fuzz"); });
}
