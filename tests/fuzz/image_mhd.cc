// libFuzzer target: read_metaimage on arbitrary bytes. base_dir does not exist, so detached data files fail cleanly.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "tensorhap/fem/image.h"
#include "tensorhap/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using tensorhap::fem::Image3D;
  try {
    const Image3D img = tensorhap::fem::read_metaimage(std::string_view(reinterpret_cast<const char*>(data), size),
                                                       "fuzz", "/nonexistent/fuzz");
    // A returned image must be consistent: sample() throws on a dims/data mismatch, which the fuzzer reports.
    bool outside = false;
    img.sample(img.origin, &outside);
    img.sample(img.origin + img.directions * Eigen::Vector3d(img.dims[0], img.dims[1], img.dims[2]) * 0.5, &outside);
    img.sample(img.origin - img.directions * Eigen::Vector3d(1e6, -3, 0.5), &outside);
  } catch (const tensorhap::InputError&) {
    // the reader's only expected failure
  }
  return 0;
}
