// Private helpers shared by the NRRD and MetaImage readers (not installed): line splitting, number parsing, voxel
// decoding (binary, ascii, zlib/gzip) and the checks both formats need.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "tensorhap/fem/image.h"

namespace tensorhap::fem::image_detail {

/// Voxel storage types both formats can name.
enum class Scalar { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kInt64, kUInt64, kFloat, kDouble };
std::size_t scalar_size(Scalar s);
/// "uint16", "float"...: the name used in messages.
const char* scalar_name(Scalar s);

/// Largest image accepted. Keeps every byte count far from overflow and the worst-case allocation (8 GiB of
/// doubles plus 4 GiB of floats) bounded; 512 x 512 x 4096 CT stacks still fit.
constexpr std::uint64_t kMaxVoxels = std::uint64_t{1} << 30;

/// One header line: text without its line ending ("\n" or "\r\n"), 1-based number, offset just past its end.
struct Line {
  std::string_view text;
  std::size_t number;
  std::size_t next;
};
/// The line starting at byte `pos` (< bytes.size()).
Line line_at(std::string_view bytes, std::size_t pos, std::size_t number);

std::string_view trim(std::string_view s);
std::string lower(std::string_view s);
/// Splits on spaces and tabs.
std::vector<std::string_view> split_ws(std::string_view s);
/// Whole-token parses (a leading '+' is accepted); false on anything else, including overflow.
bool parse_double(std::string_view s, double* out);
bool parse_int(std::string_view s, long long* out);
/// Shortest round-trip text of v ("0.5", "1e+30", "nan").
std::string fmt(double v);
/// s made safe for a one-line message: non-printable bytes become '?', long text is cut with "...".
std::string quote(std::string_view s);

/// Checks sizes (each >= 1, product <= kMaxVoxels), stores them in *dims and returns the voxel count. Errors are
/// reported at name:line, prefixed by `field` ("sizes", "DimSize").
std::uint64_t check_dims(const std::array<long long, 3>& sizes, const std::string& name, std::size_t line,
                         const char* field, std::array<int, 3>* dims);
/// "10x10x10".
std::string dims_text(const std::array<int, 3>& dims);

/// Reads a whole regular file (refusing devices, fifos and directories, which could block or never end).
std::string read_file(const std::filesystem::path& path);

/// Inflates zlib or gzip data (auto-detected), stopping as soon as `limit` bytes are out: the header says how many
/// bytes the image needs, so a decompression bomb cannot allocate more than an honest file would. Returns fewer
/// bytes when the stream ends (or is truncated) early. Consecutive gzip members are concatenated.
std::string inflate_capped(std::string_view in, std::size_t limit, const std::string& name, const char* what);

/// "name: <holds> 1000 bytes, dims 10x10x10 of uint16 need 2000", with the byte skip when there is one.
[[noreturn]] void throw_short(const std::string& name, const std::string& holds, std::uint64_t have,
                              const std::array<int, 3>& dims, Scalar type, std::uint64_t need, long long byte_skip);

/// Converts the first dims-product voxels of `bytes` (which must hold them) to float, swapping bytes when the
/// file's endianness differs from the host's. Rejects non-finite values and doubles beyond float range.
std::vector<float> decode_binary(std::string_view bytes, Scalar type, bool big_endian, const std::array<int, 3>& dims,
                                 const std::string& name);
/// Parses dims-product numbers separated by whitespace (or commas); throws when there are fewer.
std::vector<float> decode_ascii(std::string_view text, const std::array<int, 3>& dims, const std::string& name);

/// Rejects origins or axis steps that are non-finite, absurdly small or large, or linearly dependent (sample()
/// inverts the directions).
void check_geometry(const Image3D& img, const std::string& name, std::size_t line);

}  // namespace tensorhap::fem::image_detail
