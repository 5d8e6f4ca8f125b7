// libFuzzer target: parse_scene on arbitrary bytes. Only InputError is expected (syntax errors, unknown keys, wrong
// types, values out of range); anything else (another exception, a crash, a sanitizer report) is a bug. The path
// does not exist: parsing never opens the files a scene names.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "tensorhap/scene/scene.h"
#include "tensorhap/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const tensorhap::scene::Scene s =
        tensorhap::scene::parse_scene(std::string(reinterpret_cast<const char*>(data), size), "/nonexistent/fuzz.toml");
    // What the parser promises about an accepted scene.
    if (!(s.mesh_to_m > 0) || !(s.material.youngs_pa > 0) || !(s.material.poisson > -1 && s.material.poisson < 0.5) ||
        !(s.threshold >= 0 && s.threshold < 1) || s.check_samples < 0)
      std::abort();
    for (const auto& sp : s.springs)
      if (!(sp.k_n_per_m > 0) || !(std::abs(sp.direction.norm() - 1) < 1e-12)) std::abort();
    if (s.material.image) {
      double e = 0, nu = 0;
      s.material.transfer.evaluate(0.0, &e, &nu);
      if (!(e > 0) || !(nu > -1 && nu < 0.5)) std::abort();
    }
  } catch (const tensorhap::InputError&) {
    // the parser's only expected failure
  }
  return 0;
}
