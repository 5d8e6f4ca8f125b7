// NRRD and MetaImage readers, and Image3D::sample. Every fixture is written by the test itself (into a temp dir
// when a file is needed); compressed fixtures are made with zlib here.
#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "tensorhap/fem/image.h"
#include "tensorhap/util/error.h"

namespace {

namespace fs = std::filesystem;
using tensorhap::InputError;
using tensorhap::fem::Image3D;
using tensorhap::fem::read_image;
using tensorhap::fem::read_metaimage;
using tensorhap::fem::read_nrrd;

#define EXPECT_CONTAINS(haystack, needle)                                                         \
  do {                                                                                            \
    const std::string h_ = (haystack);                                                            \
    EXPECT_NE(h_.find(needle), std::string::npos) << "'" << h_ << "' lacks '" << (needle) << "'"; \
  } while (0)

const fs::path kNowhere = "/nonexistent/tensorhap-image-test";

class TempDir {
 public:
  TempDir() {
    static std::atomic<int> n{0};
    path_ =
        fs::temp_directory_path() / ("tensorhap_image_test_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  fs::path write(const std::string& name, std::string_view bytes) const {
    const fs::path p = path_ / name;
    std::ofstream f(p, std::ios::binary);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    return p;
  }

 private:
  fs::path path_;
};

std::string gzip(std::string_view in) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&zs, static_cast<uLong>(in.size())) + 32, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

std::string zlib(std::string_view in) {
  uLongf n = compressBound(static_cast<uLong>(in.size()));
  std::string out(n, '\0');
  EXPECT_EQ(compress2(reinterpret_cast<Bytef*>(out.data()), &n, reinterpret_cast<const Bytef*>(in.data()),
                      static_cast<uLong>(in.size()), 9),
            Z_OK);
  out.resize(n);
  return out;
}

// Values as raw bytes, little or big endian.
template <class T>
std::string raw(const std::vector<T>& v, bool big = false) {
  std::string s;
  for (T x : v) {
    char b[sizeof(T)];
    std::memcpy(b, &x, sizeof(T));
    if (big != (std::endian::native == std::endian::big)) std::reverse(b, b + sizeof(T));
    s.append(b, sizeof(T));
  }
  return s;
}

std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

// The InputError message of f(), or a test failure.
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not an InputError: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no InputError";
  return "";
}

Image3D nrrd(std::string_view bytes) { return read_nrrd(bytes, "t.nrrd", kNowhere); }
std::string nrrd_error(std::string_view bytes) {
  return error_of([&] { nrrd(bytes); });
}
Image3D mha(std::string_view bytes) { return read_metaimage(bytes, "t.mha", kNowhere); }
std::string mha_error(std::string_view bytes) {
  return error_of([&] { mha(bytes); });
}

std::vector<std::uint8_t> iota8(int n) {
  std::vector<std::uint8_t> v(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i);
  return v;
}

// A linear grey field f(p) = a + b.p sampled at the voxel centres of (dims, origin, directions).
struct Linear {
  double a = 10;
  Eigen::Vector3d b{2, -3, 0.5};
  double operator()(const Eigen::Vector3d& p) const { return a + b.dot(p); }
};
std::vector<float> linear_data(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
                               const Eigen::Matrix3d& dirs, const Linear& f) {
  std::vector<float> v;
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) v.push_back(static_cast<float>(f(origin + dirs * Eigen::Vector3d(i, j, k))));
  return v;
}

// Samples random points strictly inside the voxel-centre grid; they must reproduce the linear field.
void expect_linear_exact(const Image3D& img, const Linear& f, int points = 500) {
  std::mt19937 rng(7);
  double scale = 0;
  for (float v : img.data) scale = std::max(scale, std::fabs(static_cast<double>(v)));
  for (int n = 0; n < points; ++n) {
    Eigen::Vector3d c;
    for (int a = 0; a < 3; ++a) c[a] = std::uniform_real_distribution<double>(0, std::max(img.dims[a] - 1, 0))(rng);
    const Eigen::Vector3d p = img.origin + img.directions * c;
    bool outside = true;
    const double s = img.sample(p, &outside);
    EXPECT_FALSE(outside) << "index " << c.transpose();
    EXPECT_NEAR(s, f(p), 1e-5 * scale) << "index " << c.transpose();
  }
}

std::string nrrd_header(const std::string& fields) { return "NRRD0004\n" + fields + "\n"; }

// ---------------------------------------------------------------------------------------------------------------
// NRRD: encodings, types, geometry, attached and detached data.

TEST(Nrrd, RawUint8AttachedWithCommentsAndKeyValues) {
  const std::string f = nrrd_header(
      "# a comment\ntype: uchar\ndimension: 3\nsizes: 3 2 2\nencoding: raw\nspacings: 0.5 1 2\n"
      "modality:=CT\ncontent: test\n");
  const Image3D img = nrrd(f + raw(iota8(12)));
  EXPECT_EQ(img.dims, (std::array<int, 3>{3, 2, 2}));
  ASSERT_EQ(img.data.size(), 12u);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(img.data[static_cast<std::size_t>(i)], i);
  EXPECT_EQ(img.directions, Eigen::Vector3d(0.5, 1, 2).asDiagonal().toDenseMatrix());
  EXPECT_EQ(img.origin, Eigen::Vector3d::Zero());
  EXPECT_EQ(img.source, "t.nrrd");
}

TEST(Nrrd, TrailingDataIsIgnored) {
  const Image3D img = nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n") + "\x05\x06\x07");
  EXPECT_EQ(img.data, (std::vector<float>{5, 6}));
}

TEST(Nrrd, Uint16BothEndians) {
  const std::vector<std::uint16_t> v = {0, 1, 255, 256, 1000, 65535, 4660, 2};
  for (bool big : {false, true}) {
    const Image3D img = nrrd(nrrd_header(std::string("type: unsigned short\ndimension: 3\nsizes: 2 2 2\n") +
                                         "encoding: raw\nendian: " + (big ? "big" : "little") + "\n") +
                             raw(v, big));
    ASSERT_EQ(img.data.size(), 8u);
    for (std::size_t i = 0; i < 8; ++i) EXPECT_EQ(img.data[i], v[i]) << "big=" << big << " i=" << i;
  }
}

TEST(Nrrd, SignedTypes) {
  const Image3D a = nrrd(nrrd_header("type: int8\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n") + "\xff\x7f");
  EXPECT_EQ(a.data, (std::vector<float>{-1, 127}));
  const Image3D b = nrrd(nrrd_header("type: short\ndimension: 3\nsizes: 2 1 1\nencoding: raw\nendian: big\n") +
                         raw(std::vector<std::int16_t>{-1000, 32767}, true));
  EXPECT_EQ(b.data, (std::vector<float>{-1000, 32767}));
  const Image3D c = nrrd(nrrd_header("type: int\ndimension: 3\nsizes: 1 1 2\nencoding: raw\nendian: little\n") +
                         raw(std::vector<std::int32_t>{-123456, 7}));
  EXPECT_EQ(c.data, (std::vector<float>{-123456, 7}));
}

TEST(Nrrd, EveryTypeSpelling) {
  struct Case {
    const char* spelling;
    int size;
    bool is_float;
  };
  const Case cases[] = {
      {"signed char", 1, false},
      {"int8", 1, false},
      {"int8_t", 1, false},
      {"uchar", 1, false},
      {"unsigned char", 1, false},
      {"uint8", 1, false},
      {"uint8_t", 1, false},
      {"short", 2, false},
      {"short int", 2, false},
      {"signed short", 2, false},
      {"signed short int", 2, false},
      {"int16", 2, false},
      {"int16_t", 2, false},
      {"ushort", 2, false},
      {"unsigned short", 2, false},
      {"unsigned short int", 2, false},
      {"uint16", 2, false},
      {"uint16_t", 2, false},
      {"int", 4, false},
      {"signed int", 4, false},
      {"int32", 4, false},
      {"int32_t", 4, false},
      {"uint", 4, false},
      {"unsigned int", 4, false},
      {"uint32", 4, false},
      {"uint32_t", 4, false},
      {"longlong", 8, false},
      {"long long", 8, false},
      {"long long int", 8, false},
      {"signed long long", 8, false},
      {"signed long long int", 8, false},
      {"int64", 8, false},
      {"int64_t", 8, false},
      {"ulonglong", 8, false},
      {"unsigned long long", 8, false},
      {"unsigned long long int", 8, false},
      {"uint64", 8, false},
      {"uint64_t", 8, false},
      {"float", 4, true},
      {"double", 8, true},
  };
  for (const Case& c : cases) {
    std::string data;
    if (c.is_float && c.size == 4) {
      data = raw(std::vector<float>{1, 2});
    } else if (c.is_float) {
      data = raw(std::vector<double>{1, 2});
    } else {
      for (int v = 1; v <= 2; ++v) {
        std::string b(static_cast<std::size_t>(c.size), '\0');
        b[0] = static_cast<char>(v);  // little endian
        data += b;
      }
    }
    const Image3D img = nrrd(nrrd_header(std::string("type: ") + c.spelling +
                                         "\ndimension: 3\nsizes: 1 2 1\nencoding: raw\nendian: little\n") +
                             data);
    EXPECT_EQ(img.data, (std::vector<float>{1, 2})) << c.spelling;
  }
  // Case and spacing do not matter.
  EXPECT_EQ(nrrd(nrrd_header("type: Unsigned   Char\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n") + "\x09").data,
            std::vector<float>{9});
}

TEST(Nrrd, FloatGzipRotatedGeometryIsExactForLinearFields) {
  const std::array<int, 3> dims{6, 5, 4};
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Matrix3d dirs = rot * Eigen::Vector3d(0.8, 1.1, 1.7).asDiagonal();
  const Eigen::Vector3d origin(-3.5, 2.25, 10);
  const Linear f;
  std::string sd;
  for (int a = 0; a < 3; ++a) sd += " (" + num(dirs(0, a)) + "," + num(dirs(1, a)) + "," + num(dirs(2, a)) + ")";
  const std::string h = nrrd_header("type: float\ndimension: 3\nspace: RAS\nsizes: 6 5 4\nspace directions:" + sd +
                                    "\nspace origin: (" + num(origin[0]) + ", " + num(origin[1]) + ", " +
                                    num(origin[2]) + ")\nencoding: gzip\nendian: little\n");
  const std::vector<float> v = linear_data(dims, origin, dirs, f);
  const Image3D img = nrrd(h + gzip(raw(v)));
  EXPECT_EQ(img.dims, dims);
  EXPECT_TRUE(img.directions.isApprox(dirs, 1e-15));
  EXPECT_TRUE(img.origin.isApprox(origin, 1e-15));
  EXPECT_EQ(img.data, v);
  expect_linear_exact(img, f);
  // "gz" is the same encoding.
  const std::string h2 = nrrd_header("type: float\ndimension: 3\nsizes: 6 5 4\nencoding: gz\nendian: little\n");
  EXPECT_EQ(nrrd(h2 + gzip(raw(v))).data, v);
}

TEST(Nrrd, SpaceDirectionsAndSpacingsGiveTheSameGrid) {
  const std::string data = raw(iota8(8));
  const Image3D a =
      nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nspacings: 0.5 1.5 2\n") + data);
  const Image3D b = nrrd(nrrd_header("type: uint8\ndimension: 3\nspace dimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                                     "space directions: (0.5,0,0) (0,1.5,0) (0,0,2)\n") +
                         data);
  EXPECT_EQ(a.directions, b.directions);
  EXPECT_EQ(a.sample({0.25, 0.75, 1}), b.sample({0.25, 0.75, 1}));
  // Neither: unit voxels at the origin.
  const Image3D c = nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n") + data);
  EXPECT_EQ(c.directions, Eigen::Matrix3d::Identity());
}

TEST(Nrrd, AnatomicalSpacesAreAcceptedButNotConverted) {
  for (const char* space : {"RAS", "LPS", "LAS", "left-posterior-superior", "right-anterior-superior", "scanner-xyz",
                            "3D-right-handed", "3D-left-handed"}) {
    const Image3D img = nrrd(nrrd_header(std::string("type: uint8\ndimension: 3\nspace: ") + space +
                                         "\nsizes: 1 1 1\nencoding: raw\nspace directions: (2,0,0) (0,3,0) "
                                         "(0,0,4)\nspace origin: (1,2,3)\nkinds: domain space domain\n") +
                             "\x01");
    // LPS is not flipped to RAS: coordinates are used as written.
    EXPECT_EQ(img.directions, Eigen::Vector3d(2, 3, 4).asDiagonal().toDenseMatrix()) << space;
    EXPECT_EQ(img.origin, Eigen::Vector3d(1, 2, 3)) << space;
  }
}

TEST(Nrrd, AsciiAndHexEncodings) {
  for (const char* enc : {"ascii", "txt", "text"}) {
    const Image3D img =
        nrrd(nrrd_header(std::string("type: float\ndimension: 3\nsizes: 2 2 1\nencoding: ") + enc + "\n") +
             "1.5 -2\n3e2\t+4\n");
    EXPECT_EQ(img.data, (std::vector<float>{1.5f, -2, 300, 4})) << enc;
  }
  const Image3D h =
      nrrd(nrrd_header("type: uint16\ndimension: 3\nsizes: 2 1 1\nencoding: hex\nendian: big\n") + "01 ff\n0A0b\n");
  EXPECT_EQ(h.data, (std::vector<float>{0x01ff, 0x0a0b}));
}

TEST(Nrrd, CrLfHeader) {
  const std::string f =
      "NRRD0005\r\ntype: uint8\r\ndimension: 3\r\nsizes: 2 1 1\r\nencoding: raw\r\n\r\n" + std::string("\x0a\x0d");
  EXPECT_EQ(nrrd(f).data, (std::vector<float>{10, 13}));
}

TEST(Nrrd, DetachedRawDoubleThroughReadImage) {
  TempDir dir;
  const std::vector<double> v = {0.25, -1, 1e10, 3};
  dir.write("img.raw", raw(v, true));
  const fs::path hdr = dir.write("img.nhdr", nrrd_header("type: double\ndimension: 3\nsizes: 2 2 1\nencoding: raw\n"
                                                         "endian: big\ndata file: img.raw\n"));
  const Image3D img = read_image(hdr);
  EXPECT_EQ(img.data, (std::vector<float>{0.25f, -1, 1e10f, 3}));
  EXPECT_EQ(img.source, hdr.string());
  // Without the final blank line (typical .nhdr) and with teem's "datafile" spelling.
  const std::string h2 =
      "NRRD0004\ntype: double\ndimension: 3\nsizes: 2 2 1\nencoding: raw\nendian: big\ndatafile: img.raw";
  EXPECT_EQ(read_nrrd(h2, "x.nhdr", dir.path()).data, img.data);
  // An absolute data file path is used as is.
  const std::string h3 =
      "NRRD0004\ntype: double\ndimension: 3\nsizes: 2 2 1\nencoding: raw\nendian: big\n"
      "data file: " +
      (dir.path() / "img.raw").string() + "\n";
  EXPECT_EQ(read_nrrd(h3, "x.nhdr", kNowhere).data, img.data);
}

TEST(Nrrd, DetachedGzipByteSkipCountsDecompressedBytes) {
  TempDir dir;
  dir.write("img.raw.gz", gzip("SKIPME" + raw(std::vector<std::uint16_t>{7, 8, 9, 10})));
  const Image3D img =
      read_nrrd(nrrd_header("type: uint16\ndimension: 3\nsizes: 4 1 1\nencoding: gzip\nendian: little\nbyte skip: 6\n"
                            "data file: img.raw.gz\n"),
                "t.nhdr", dir.path());
  EXPECT_EQ(img.data, (std::vector<float>{7, 8, 9, 10}));
}

TEST(Nrrd, ConcatenatedGzipMembers) {
  const std::string d = gzip(raw(iota8(3))) + gzip(std::string("\x03\x04\x05", 3));
  EXPECT_EQ(nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 6 1 1\nencoding: gzip\n") + d).data,
            (std::vector<float>{0, 1, 2, 3, 4, 5}));
}

TEST(Nrrd, LineSkipByteSkipAndByteSkipMinusOne) {
  TempDir dir;
  dir.write("a.raw", "header line one\nline two\nXYZ" + raw(iota8(4)));
  const Image3D a = read_nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 2 1\nencoding: raw\nline skip: 2\n"
                                          "byte skip: 3\ndata file: a.raw\n"),
                              "t.nhdr", dir.path());
  EXPECT_EQ(a.data, (std::vector<float>{0, 1, 2, 3}));
  // -1: the data is the last bytes of the file, whatever precedes it.
  dir.write("b.raw", "some unknown preamble" + raw(std::vector<std::uint16_t>{300, 400}));
  const Image3D b = read_nrrd(nrrd_header("type: uint16\ndimension: 3\nsizes: 1 2 1\nencoding: raw\nendian: little\n"
                                          "byte skip: -1\ndata file: b.raw\n"),
                              "t.nhdr", dir.path());
  EXPECT_EQ(b.data, (std::vector<float>{300, 400}));
  // Attached data honours them too.
  EXPECT_EQ(
      nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: ascii\nline skip: 1\n") + "not data\n5 6\n")
          .data,
      (std::vector<float>{5, 6}));
}

TEST(Nrrd, DecompressionIsCappedByTheHeader) {
  // 8 MiB of zeros for a 2x2x2 image: only what the header needs is inflated.
  const std::string bomb = gzip(std::string(8 << 20, '\0'));
  EXPECT_EQ(nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n") + bomb).data,
            std::vector<float>(8, 0));
  // A header claiming 1024^3 voxels with a small stream fails as short without allocating the whole claim.
  const std::string m = nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 1024 1024 1024\nencoding: gzip\n") +
                                   gzip(std::string(1000, 'x')));
  EXPECT_EQ(m, "t.nrrd: gzip data inflates to 1000 bytes, dims 1024x1024x1024 of uint8 need 1073741824");
}

// ---------------------------------------------------------------------------------------------------------------
// NRRD: every class of malformed header, with its message.

std::string fields3(const std::string& extra, const char* type = "uint8", const char* sizes = "2 1 1") {
  return nrrd_header(std::string("type: ") + type + "\ndimension: 3\nsizes: " + sizes + "\nencoding: raw\n" + extra);
}

TEST(NrrdErrors, MagicAndStructure) {
  EXPECT_EQ(nrrd_error(""), "t.nrrd: empty file, not a NRRD image");
  EXPECT_CONTAINS(nrrd_error("NRRD0009\n"), "t.nrrd:1: not a NRRD file");
  EXPECT_CONTAINS(nrrd_error("P6\n1 1\n255\n"), "t.nrrd:1: not a NRRD file: the first line must be NRRD0001");
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\nthis line has no colon\n\n"),
            "t.nrrd:3: expected 'field: value', got 'this line has no colon'");
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 1 1\nsizes: 2 1 1\nencoding: raw\n\n"),
            "t.nrrd:5: field 'sizes' given twice (first on line 4)");
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n"),
            "t.nrrd: no data: the header has neither a blank line before attached data nor a 'data file' field");
}

TEST(NrrdErrors, RequiredFields) {
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\nsizes: 2 1 1\nencoding: raw\n\n"), "t.nrrd: missing field 'dimension'");
  EXPECT_EQ(nrrd_error("NRRD0004\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n\n"), "t.nrrd: missing field 'type'");
  EXPECT_EQ(nrrd_error("NRRD0004\ndimension: 3\ntype: uint8\nencoding: raw\n\n"), "t.nrrd: missing field 'sizes'");
  EXPECT_EQ(nrrd_error("NRRD0004\ndimension: 3\ntype: uint8\nsizes: 2 1 1\n\n"), "t.nrrd: missing field 'encoding'");
  EXPECT_EQ(nrrd_error(fields3("", "uint16") + "\x01\x02\x03\x04"),
            "t.nrrd: missing field 'endian' (required for uint16 data that is not ascii)");
}

TEST(NrrdErrors, DimensionTypeSizesEncoding) {
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\ndimension: 2\nsizes: 2 2\nencoding: raw\n\n"),
            "t.nrrd:3: dimension 2 is not supported: tensorhap reads scalar 3D images (dimension: 3)");
  EXPECT_CONTAINS(nrrd_error("NRRD0004\ntype: uint8\ndimension: 4\nsizes: 3 2 2 2\nencoding: raw\n\n"),
                  "t.nrrd:3: dimension 4 is not supported");
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\ndimension: three\nsizes: 2 1 1\nencoding: raw\n\n"),
            "t.nrrd:3: dimension: 'three' is not an integer");
  EXPECT_CONTAINS(nrrd_error(fields3("", "complex")), "t.nrrd:2: unknown type 'complex' (expected e.g. uchar");
  EXPECT_CONTAINS(nrrd_error(fields3("", "block")), "t.nrrd:2: type 'block' is not supported");
  EXPECT_EQ(nrrd_error(fields3("", "uint8", "2 1")), "t.nrrd:4: sizes has 2 values, dimension is 3");
  EXPECT_EQ(nrrd_error(fields3("", "uint8", "2 0 1")), "t.nrrd:4: sizes: axis 1 has size 0; every size must be >= 1");
  EXPECT_EQ(nrrd_error(fields3("", "uint8", "2 x 1")), "t.nrrd:4: sizes: 'x' is not an integer");
  EXPECT_CONTAINS(nrrd_error(fields3("", "uint8", "4096 4096 4096")),
                  "t.nrrd:4: sizes: 4096x4096x4096 voxels is more than the 1073741824 supported");
  EXPECT_CONTAINS(nrrd_error(fields3("", "uint8", "99999999999999999999 1 1")), "is not an integer");
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: bzip2\n\n"),
            "t.nrrd:5: encoding bzip2 is not supported (use raw or gzip)");
  EXPECT_EQ(nrrd_error("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: zstd\n\n"),
            "t.nrrd:5: unknown encoding 'zstd' (expected raw, gzip, ascii or hex)");
  EXPECT_EQ(nrrd_error(fields3("endian: middle\n")), "t.nrrd:6: endian must be 'little' or 'big', got 'middle'");
  EXPECT_CONTAINS(nrrd_error(fields3("kinds: RGB-color domain domain\n")),
                  "t.nrrd:6: kinds: axis 0 is 'RGB-color'; tensorhap reads scalar images");
}

TEST(NrrdErrors, Geometry) {
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) (0,1,0) none\n")),
            "t.nrrd:6: space directions: axis 2 is 'none'; all 3 axes must be spatial");
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) (0,1,0)\n")),
            "t.nrrd:6: space directions has 2 vectors, dimension is 3");
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) (0,1) (0,0,1)\n")),
            "t.nrrd:6: space directions: axis 1 has 2 components, the space has 3");
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) [0,1,0] (0,0,1)\n")),
            "t.nrrd:6: space directions: expected '(x,y,z)' or 'none', got '[0,1,0] (0,0,1)'");
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) (0,a,0) (0,0,1)\n")),
            "t.nrrd:6: space directions: 'a' is not a number");
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) (2,0,0) (0,0,1)\n")),
            "t.nrrd:6: the axis directions are linearly dependent (degenerate voxel grid)");
  EXPECT_CONTAINS(nrrd_error(fields3("space directions: (1,0,0) (0,0,0) (0,0,1)\n")),
                  "t.nrrd:6: axis 1 step length 0 is zero, non-finite or out of range");
  EXPECT_CONTAINS(nrrd_error(fields3("spacings: 1 nan 1\n")), "t.nrrd:6: axis 1 step length nan");
  EXPECT_EQ(nrrd_error(fields3("spacings: 1 1\n")), "t.nrrd:6: spacings has 2 values, dimension is 3");
  EXPECT_EQ(nrrd_error(fields3("space directions: (1,0,0) (0,1,0) (0,0,1)\nspacings: 1 1 1\n")),
            "t.nrrd:7: 'space directions' and 'spacings' are both given; NRRD allows only one");
  EXPECT_EQ(nrrd_error(fields3("space origin: (1,2)\n")), "t.nrrd:6: space origin must be one vector '(x,y,z)'");
  EXPECT_CONTAINS(nrrd_error(fields3("space origin: (1,2,inf)\n")), "t.nrrd: the origin must be finite");
  EXPECT_CONTAINS(nrrd_error(fields3("space: martian\n")), "t.nrrd:6: unknown space 'martian'");
  EXPECT_EQ(nrrd_error(fields3("space: RAST\n")), "t.nrrd:6: space 'RAST' has 4 dimensions; 3 are needed");
  EXPECT_EQ(nrrd_error(fields3("space dimension: 2\n")), "t.nrrd:6: space dimension 2 is not supported (3 is needed)");
}

TEST(NrrdErrors, ShortAndBadData) {
  // The message format the scene tools rely on.
  EXPECT_EQ(nrrd_error(fields3("endian: little\n", "uint16", "10 10 10") + std::string(1000, '\0')),
            "t.nrrd: data holds 1000 bytes, dims 10x10x10 of uint16 need 2000");
  EXPECT_EQ(nrrd_error(fields3("byte skip: 4\n", "uint8", "4 1 1") + "abcdef"),
            "t.nrrd: data holds 2 bytes, dims 4x1x1 of uint8 need 4 after skipping 4 bytes");
  EXPECT_EQ(
      nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 4 2 2\nencoding: gzip\n") + gzip(std::string(10, 'a'))),
      "t.nrrd: gzip data inflates to 10 bytes, dims 4x2x2 of uint8 need 16");
  const std::string z = gzip(std::string(4000, 'q'));
  EXPECT_CONTAINS(nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 4000 1 1\nencoding: gzip\n") +
                             z.substr(0, z.size() / 2)),
                  "t.nrrd: gzip data inflates to");
  EXPECT_CONTAINS(
      nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 4 1 1\nencoding: gzip\n") + "this is not gzip at all"),
      "t.nrrd: gzip data is corrupt: ");
  EXPECT_EQ(nrrd_error(nrrd_header("type: float\ndimension: 3\nsizes: 2 2 1\nencoding: ascii\n") + "1 2 3\n"),
            "t.nrrd: ascii data holds 3 values, dims 2x2x1 need 4");
  EXPECT_EQ(nrrd_error(nrrd_header("type: float\ndimension: 3\nsizes: 2 2 1\nencoding: ascii\n") + "1 x1 3 4\n"),
            "t.nrrd: ascii value 2 'x1' is not a number");
  EXPECT_EQ(nrrd_error(nrrd_header("type: float\ndimension: 3\nsizes: 2 1 1\nencoding: ascii\n") + "1 nan\n"),
            "t.nrrd: voxel (1, 0, 0) = nan: grey levels must be finite");
  EXPECT_EQ(nrrd_error(fields3("endian: little\n", "float", "1 2 1") +
                       raw(std::vector<float>{1, std::numeric_limits<float>::infinity()})),
            "t.nrrd: voxel (0, 1, 0) = inf: grey levels must be finite");
  EXPECT_EQ(nrrd_error(fields3("endian: little\n", "double", "1 1 1") + raw(std::vector<double>{1e300})),
            "t.nrrd: voxel (0, 0, 0) = 1e+300 does not fit a float");
  EXPECT_EQ(nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: hex\n") + "0g"),
            "t.nrrd: hex data holds 'g', not a hex digit");
  EXPECT_EQ(nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: hex\n") + "0a"),
            "t.nrrd: hex data holds 1 bytes, dims 2x1x1 of uint8 need 2");
}

TEST(NrrdErrors, SkipsAndDataFiles) {
  EXPECT_EQ(nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: gzip\nbyte skip: -1\n")),
            "t.nrrd:6: byte skip -1 (data at the end of the file) needs raw encoding");
  EXPECT_EQ(nrrd_error(fields3("byte skip: -2\n")), "t.nrrd:6: byte skip must be >= -1");
  EXPECT_EQ(nrrd_error(fields3("line skip: -1\n")), "t.nrrd:6: line skip must be >= 0");
  EXPECT_EQ(nrrd_error(fields3("line skip: 3\n") + "one\ntwo\n"), "t.nrrd: line skip 3 passes the end of the data");
  EXPECT_EQ(nrrd_error(nrrd_header("type: uint8\ndimension: 3\nsizes: 2 1 1\nencoding: ascii\nbyte skip: 9\n") + "1 2"),
            "t.nrrd: byte skip 9 passes the end of the data (3 bytes)");
  EXPECT_EQ(nrrd_error(fields3("data file: missing.raw\n")),
            (kNowhere / "missing.raw").string() + ": cannot open: no such file");
  EXPECT_EQ(nrrd_error(fields3("data file: LIST\n")),
            "t.nrrd:6: data file LIST (one file per slice) is not supported; use a single data file");
  EXPECT_EQ(nrrd_error(fields3("data file: slice%03d.raw 1 10 1\n")),
            "t.nrrd:6: data file formats with a slice pattern are not supported; use a single data file");
  TempDir dir;
  dir.write("short.raw", "ab");
  EXPECT_EQ(error_of([&] {
              read_nrrd(nrrd_header("type: uint8\ndimension: 3\nsizes: 3 1 1\nencoding: raw\ndata file: short.raw\n"),
                        "t.nhdr", dir.path());
            }),
            (dir.path() / "short.raw").string() + ": data holds 2 bytes, dims 3x1x1 of uint8 need 3");
  fs::create_directory(dir.path() / "sub");
  EXPECT_EQ(error_of([&] { read_nrrd(fields3("data file: sub\n"), "t.nhdr", dir.path()); }),
            (dir.path() / "sub").string() + ": cannot read: not a regular file");
}

// ---------------------------------------------------------------------------------------------------------------
// MetaImage.

std::string mha_header(const std::string& fields) { return fields + "ElementDataFile = LOCAL\n"; }

TEST(MetaImage, LocalUint8WithSpacingAndOffset) {
  const Image3D img = mha(mha_header("ObjectType = Image\nNDims = 3\nDimSize = 3 2 2\nElementType = MET_UCHAR\n"
                                     "ElementSpacing = 0.5 1 2\nOffset = 1 2 3\nAnatomicalOrientation = RAI\n") +
                          raw(iota8(12)));
  EXPECT_EQ(img.dims, (std::array<int, 3>{3, 2, 2}));
  ASSERT_EQ(img.data.size(), 12u);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(img.data[static_cast<std::size_t>(i)], i);
  EXPECT_EQ(img.directions, Eigen::Vector3d(0.5, 1, 2).asDiagonal().toDenseMatrix());
  EXPECT_EQ(img.origin, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(img.source, "t.mha");
}

TEST(MetaImage, OriginAndOrientationSynonyms) {
  const std::string base = "NDims = 3\nDimSize = 1 1 1\nElementType = MET_UCHAR\n";
  for (const char* key : {"Offset", "Origin", "Position"})
    EXPECT_EQ(mha(mha_header(base + key + " = 4 5 6\n") + "\x01").origin, Eigen::Vector3d(4, 5, 6)) << key;
  for (const char* key : {"TransformMatrix", "Rotation", "Orientation"})
    EXPECT_EQ(mha(mha_header(base + key + " = 0 1 0 -1 0 0 0 0 1\n") + "\x01").directions.col(0),
              Eigen::Vector3d(0, 1, 0))
        << key;
}

TEST(MetaImage, DetachedShortMsbThroughReadImage) {
  TempDir dir;
  const std::vector<std::int16_t> v = {-300, 2, 1000, -1};
  dir.write("img.raw", raw(v, true));
  const fs::path hdr = dir.write("img.mhd",
                                 "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = True\n"
                                 "CompressedData = False\nDimSize = 1 2 2\nElementType = MET_SHORT\n"
                                 "ElementDataFile = img.raw\n");
  const Image3D img = read_image(hdr);
  EXPECT_EQ(img.data, (std::vector<float>{-300, 2, 1000, -1}));
  // ElementByteOrderMSB alone means the same.
  const std::string h2 =
      "NDims = 3\nDimSize = 1 2 2\nElementType = MET_SHORT\nElementByteOrderMSB = True\n"
      "ElementDataFile = img.raw\n";
  EXPECT_EQ(read_metaimage(h2, "x.mhd", dir.path()).data, img.data);
}

TEST(MetaImage, CompressedLocalFloatWithTransformMatrix) {
  const std::array<int, 3> dims{5, 4, 6};
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(-1.1, Eigen::Vector3d(0.3, -1, 0.2).normalized()).toRotationMatrix();
  const Eigen::Vector3d spacing(0.7, 1.3, 0.9), origin(5, -6, 7);
  const Eigen::Matrix3d dirs = rot * spacing.asDiagonal();
  const Linear f{-4, {0.3, 1.7, -2.2}};
  const std::vector<float> v = linear_data(dims, origin, dirs, f);
  std::string tm;  // ITK order: the direction cosines of axis 0, then axis 1, then axis 2
  for (int a = 0; a < 3; ++a)
    for (int r = 0; r < 3; ++r) tm += " " + num(rot(r, a));
  const std::string z = zlib(raw(v));
  const Image3D img =
      mha("NDims = 3\nDimSize = 5 4 6\nElementType = MET_FLOAT\nElementSpacing = 0.7 1.3 0.9\n"
          "Offset = 5 -6 7\nTransformMatrix =" +
          tm + "\nCenterOfRotation = 0 0 0\nCompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
          "\nElementDataFile = LOCAL\n" + z);
  EXPECT_TRUE(img.directions.isApprox(dirs, 1e-15));
  EXPECT_EQ(img.data, v);
  expect_linear_exact(img, f);
}

TEST(MetaImage, CompressedDetached) {
  TempDir dir;
  dir.write("img.zraw", zlib(raw(std::vector<std::uint32_t>{1, 70000, 3})));
  const fs::path hdr = dir.write("img.mhd",
                                 "NDims = 3\nDimSize = 3 1 1\nElementType = MET_UINT\nCompressedData = True\n"
                                 "ElementDataFile = img.zraw\n");
  EXPECT_EQ(read_image(hdr).data, (std::vector<float>{1, 70000, 3}));
}

TEST(MetaImage, EveryElementType) {
  struct Case {
    const char* type;
    std::string bytes;
  };
  const Case cases[] = {
      {"MET_CHAR", raw(std::vector<std::int8_t>{-1, 2})},
      {"MET_UCHAR", raw(std::vector<std::uint8_t>{255, 2})},
      {"MET_SHORT", raw(std::vector<std::int16_t>{-1, 2})},
      {"MET_USHORT", raw(std::vector<std::uint16_t>{65535, 2})},
      {"MET_INT", raw(std::vector<std::int32_t>{-1, 2})},
      {"MET_UINT", raw(std::vector<std::uint32_t>{65535, 2})},
      {"MET_LONG", raw(std::vector<std::int32_t>{-1, 2})},
      {"MET_ULONG", raw(std::vector<std::uint32_t>{65535, 2})},
      {"MET_LONG_LONG", raw(std::vector<std::int64_t>{-1, 2})},
      {"MET_ULONG_LONG", raw(std::vector<std::uint64_t>{65535, 2})},
      {"MET_FLOAT", raw(std::vector<float>{-1, 2})},
      {"MET_DOUBLE", raw(std::vector<double>{255, 2})},
  };
  for (const Case& c : cases) {
    const Image3D img =
        mha(mha_header(std::string("NDims = 3\nDimSize = 2 1 1\nElementType = ") + c.type + "\n") + c.bytes);
    ASSERT_EQ(img.data.size(), 2u) << c.type;
    EXPECT_TRUE(img.data[0] == -1 || img.data[0] == 255 || img.data[0] == 65535) << c.type << " " << img.data[0];
    EXPECT_EQ(img.data[1], 2) << c.type;
  }
}

TEST(MetaImage, HeaderSizeAndAsciiData) {
  TempDir dir;
  dir.write("h.raw", "16 bytes of junk" + raw(iota8(2)));
  EXPECT_EQ(read_metaimage("NDims = 3\nDimSize = 2 1 1\nElementType = MET_UCHAR\nHeaderSize = 16\n"
                           "ElementDataFile = h.raw\n",
                           "t.mhd", dir.path())
                .data,
            (std::vector<float>{0, 1}));
  dir.write("e.raw", "junk of unknown length" + raw(std::vector<std::uint16_t>{5, 6}));
  EXPECT_EQ(read_metaimage("NDims = 3\nDimSize = 2 1 1\nElementType = MET_USHORT\nHeaderSize = -1\n"
                           "ElementDataFile = e.raw\n",
                           "t.mhd", dir.path())
                .data,
            (std::vector<float>{5, 6}));
  EXPECT_EQ(
      mha(mha_header("NDims = 3\nDimSize = 2 1 1\nElementType = MET_FLOAT\nBinaryData = False\n") + "1.5\n-3\n").data,
      (std::vector<float>{1.5f, -3}));
}

TEST(MetaImage, CrLfHeader) {
  EXPECT_EQ(mha("NDims = 3\r\nDimSize = 2 1 1\r\nElementType = MET_UCHAR\r\nElementDataFile = LOCAL\r\n\x0a\x0d").data,
            (std::vector<float>{10, 13}));
}

TEST(MetaImageErrors, EveryClass) {
  const std::string base = "NDims = 3\nDimSize = 3 2 2\nElementType = MET_UCHAR\n";
  EXPECT_EQ(mha_error(""), "t.mha: empty header, not a MetaImage");
  EXPECT_EQ(mha_error(base), "t.mha: missing ElementDataFile (it must be the last header line)");
  EXPECT_EQ(mha_error("NDims = 3\nthis has no equals sign\n"),
            "t.mha:2: expected 'Key = Value', got 'this has no equals sign'");
  EXPECT_EQ(mha_error("ObjectType = Mesh\n" + mha_header(base)),
            "t.mha:1: ObjectType: 'Mesh' is not supported (only Image)");
  EXPECT_EQ(mha_error(mha_header("NDims = 2\nDimSize = 3 2\nElementType = MET_UCHAR\n")),
            "t.mha:1: NDims: 2 is not supported: tensorhap reads scalar 3D images (NDims = 3)");
  EXPECT_EQ(mha_error(mha_header("DimSize = 3 2 2\nElementType = MET_UCHAR\n")), "t.mha: missing NDims");
  EXPECT_EQ(mha_error(mha_header("NDims = 3\nElementType = MET_UCHAR\n")), "t.mha: missing DimSize");
  EXPECT_EQ(mha_error(mha_header("NDims = 3\nDimSize = 3 2 2\n")), "t.mha: missing ElementType");
  EXPECT_EQ(mha_error(mha_header("NDims = 3\nDimSize = 3 2\nElementType = MET_UCHAR\n")),
            "t.mha:2: DimSize: 2 values, NDims is 3");
  EXPECT_EQ(mha_error(mha_header("NDims = 3\nDimSize = 3 -2 2\nElementType = MET_UCHAR\n")),
            "t.mha:2: DimSize: axis 1 has size -2; every size must be >= 1");
  EXPECT_CONTAINS(mha_error(mha_header("NDims = 3\nDimSize = 3 2 2\nElementType = MET_COMPLEX\n")),
                  "t.mha:3: ElementType: unknown type 'MET_COMPLEX' (expected MET_UCHAR");
  EXPECT_EQ(mha_error(mha_header("NDims = 3\nDimSize = 3 2 2\nElementType = MET_FLOAT_ARRAY\n")),
            "t.mha:3: ElementType: 'MET_FLOAT_ARRAY' is multi-channel; tensorhap reads scalar images");
  EXPECT_EQ(mha_error(mha_header(base + "ElementNumberOfChannels = 3\n")),
            "t.mha:4: ElementNumberOfChannels: 3 channels; tensorhap reads scalar images (1 channel)");
  EXPECT_EQ(mha_error(mha_header(base + "ElementSpacing = 1 1\n")), "t.mha:4: ElementSpacing: 2 values, expected 3");
  EXPECT_EQ(mha_error(mha_header(base + "Offset = 1 q 1\n")), "t.mha:4: Offset: 'q' is not a number");
  EXPECT_EQ(mha_error(mha_header(base + "Offset = 0 0 0\nOrigin = 1 1 1\n")),
            "t.mha:5: Origin repeats Offset from line 4");
  EXPECT_EQ(mha_error(mha_header(base + "TransformMatrix = 1 0 0 0 1 0\n")),
            "t.mha:4: TransformMatrix: 6 values, expected 9");
  EXPECT_EQ(mha_error(mha_header(base + "TransformMatrix = 1 0 0 1 0 0 0 0 1\n")),
            "t.mha:4: the axis directions are linearly dependent (degenerate voxel grid)");
  EXPECT_CONTAINS(mha_error(mha_header(base + "ElementSpacing = 1 0 1\n")), "t.mha: axis 1 step length 0");
  EXPECT_EQ(mha_error(mha_header(base + "BinaryDataByteOrderMSB = maybe\n")),
            "t.mha:4: BinaryDataByteOrderMSB: expected True or False, got 'maybe'");
  EXPECT_EQ(mha_error(mha_header(base + "BinaryDataByteOrderMSB = True\nElementByteOrderMSB = False\n")),
            "t.mha:5: ElementByteOrderMSB: disagrees with BinaryDataByteOrderMSB");
  EXPECT_EQ(mha_error(mha_header(base + "CompressedData = True\nBinaryData = False\n")),
            "t.mha:4: CompressedData: compressed data must be binary (BinaryData = True)");
  EXPECT_EQ(mha_error(mha_header(base + "HeaderSize = 4\n")),
            "t.mha:4: HeaderSize: applies only to a detached ElementDataFile");
  EXPECT_EQ(mha_error(base + "HeaderSize = -2\nElementDataFile = x.raw\n"), "t.mha:4: HeaderSize: must be >= -1");
  EXPECT_EQ(mha_error(base + "ElementDataFile = LIST\nslice1.raw\n"),
            "t.mha:4: ElementDataFile: LIST (one file per slice) is not supported; use a single data file");
  EXPECT_EQ(mha_error(base + "ElementDataFile = s%03d.raw 1 2 1\n"),
            "t.mha:4: ElementDataFile: file patterns are not supported; use a single data file");
  EXPECT_EQ(mha_error(base + "ElementDataFile = gone.raw\n"),
            (kNowhere / "gone.raw").string() + ": cannot open: no such file");
  // Short and corrupt data.
  EXPECT_EQ(mha_error(mha_header(base) + "12345"), "t.mha: data holds 5 bytes, dims 3x2x2 of uint8 need 12");
  EXPECT_EQ(mha_error(mha_header(base + "CompressedData = True\n") + zlib("12345")),
            "t.mha: zlib data inflates to 5 bytes, dims 3x2x2 of uint8 need 12");
  EXPECT_CONTAINS(mha_error(mha_header(base + "CompressedData = True\n") + "garbage, not zlib"),
                  "t.mha: zlib data is corrupt: ");
  EXPECT_EQ(mha_error(mha_header(base + "BinaryData = False\n") + "1 2 3"),
            "t.mha: ascii data holds 3 values, dims 3x2x2 need 12");
}

// ---------------------------------------------------------------------------------------------------------------
// read_image dispatch.

TEST(ReadImage, ExtensionsAndFileErrors) {
  TempDir dir;
  const std::string n = nrrd_header("type: uint8\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n") + "\x2a";
  EXPECT_EQ(read_image(dir.write("a.NRRD", n)).data, std::vector<float>{42});
  EXPECT_EQ(read_image(dir.write("a.img", n)).data, std::vector<float>{42});  // recognised by content
  EXPECT_EQ(
      read_image(dir.write("a.mha", mha_header("NDims = 3\nDimSize = 1 1 1\nElementType = MET_UCHAR\n") + "\x2a")).data,
      std::vector<float>{42});
  const fs::path bad = dir.write("a.png", "\x89PNG");
  EXPECT_EQ(error_of([&] { read_image(bad); }),
            bad.string() + ": unknown image format '.png' (expected .nrrd, .nhdr, .mhd or .mha)");
  EXPECT_EQ(error_of([&] { read_image(dir.path() / "none.nrrd"); }),
            (dir.path() / "none.nrrd").string() + ": cannot open: no such file");
  EXPECT_EQ(error_of([&] { read_image(dir.path()); }), dir.path().string() + ": cannot read: not a regular file");
}

// ---------------------------------------------------------------------------------------------------------------
// Image3D::sample.

Image3D make(const std::array<int, 3>& dims, const Eigen::Vector3d& origin, const Eigen::Matrix3d& dirs,
             const Linear& f) {
  Image3D img;
  img.dims = dims;
  img.origin = origin;
  img.directions = dirs;
  img.data = linear_data(dims, origin, dirs, f);
  return img;
}

TEST(Sample, VoxelCentresGiveVoxelValues) {
  Image3D img;
  img.dims = {3, 4, 2};
  img.origin = {1, -1, 0.5};
  img.directions = Eigen::Vector3d(2, 0.5, 3).asDiagonal();
  for (int i = 0; i < 24; ++i) img.data.push_back(static_cast<float>(i * i % 7));  // not linear
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 3; ++i) {
        bool outside = true;
        const double v = img.sample(img.origin + img.directions * Eigen::Vector3d(i, j, k), &outside);
        EXPECT_EQ(v, img.data[static_cast<std::size_t>(i + 3 * (j + 4 * k))]);
        EXPECT_FALSE(outside);
      }
  // Halfway between two voxels along x: their mean.
  EXPECT_DOUBLE_EQ(img.sample(img.origin + Eigen::Vector3d(1, 0, 0)), 0.5 * (img.data[0] + img.data[1]));
}

TEST(Sample, LinearFieldsAreExactAxisAligned) {
  const Linear f{3, {1.5, -0.25, 4}};
  expect_linear_exact(make({7, 5, 9}, {-2, 3, 1}, Eigen::Vector3d(0.3, 0.9, 0.45).asDiagonal(), f), f);
}

TEST(Sample, LinearFieldsAreExactRotatedAndSheared) {
  const Linear f{-20, {0.5, 2, -1}};
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(2.1, Eigen::Vector3d(-1, 0.5, 2).normalized()).toRotationMatrix();
  expect_linear_exact(make({4, 6, 5}, {10, -4, 2}, rot * Eigen::Vector3d(1.2, 0.6, 0.8).asDiagonal(), f), f);
  Eigen::Matrix3d shear;
  shear << 1, 0.4, 0, 0, 1, -0.3, 0.2, 0, 0.9;
  expect_linear_exact(make({5, 5, 5}, {0, 0, 0}, shear, f), f);
}

TEST(Sample, ClampsOutsideAndSaysSo) {
  const Linear f{0, {1, 10, 100}};
  const Image3D img = make({3, 3, 3}, {0, 0, 0}, Eigen::Matrix3d::Identity(), f);  // grid [0,2]^3
  struct Case {
    Eigen::Vector3d p, clamped;
  };
  const Case cases[] = {
      {{-5, 1, 1}, {0, 1, 1}},   {{7, 1, 1}, {2, 1, 1}},     {{1, -0.5, 1}, {1, 0, 1}}, {{1, 2.5, 1}, {1, 2, 1}},
      {{1, 1, -1e9}, {1, 1, 0}}, {{1, 1, 1e300}, {1, 1, 2}}, {{-1, 9, 3}, {0, 2, 2}},   {{3, -3, -3}, {2, 0, 0}},
  };
  for (const Case& c : cases) {
    bool outside = false;
    EXPECT_NEAR(img.sample(c.p, &outside), f(c.clamped), 1e-5) << c.p.transpose();
    EXPECT_TRUE(outside) << c.p.transpose();
  }
  bool outside = true;
  img.sample({2, 2, 2}, &outside);  // the far corner is inside
  EXPECT_FALSE(outside);
  img.sample({2 + 1e-9, 0, -1e-9}, &outside);  // rounding at the border is not "outside"
  EXPECT_FALSE(outside);
  EXPECT_NO_THROW(img.sample({-1, -1, -1}));  // the flag is optional
}

TEST(Sample, BorderOfARotatedGridIsInside) {
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, 1, 1).normalized()).toRotationMatrix();
  const Image3D img = make({4, 3, 5}, {1, 2, 3}, rot * Eigen::Vector3d(0.3, 0.7, 1.1).asDiagonal(), Linear{});
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d c((corner & 1) ? 3 : 0, (corner & 2) ? 2 : 0, (corner & 4) ? 4 : 0);
    bool outside = true;
    img.sample(img.origin + img.directions * c, &outside);
    EXPECT_FALSE(outside) << corner;
  }
}

TEST(Sample, AxesOfSizeOne) {
  Image3D one;
  one.dims = {1, 1, 1};
  one.data = {7};
  bool outside = true;
  EXPECT_EQ(one.sample({0, 0, 0}, &outside), 7);
  EXPECT_FALSE(outside);
  EXPECT_EQ(one.sample({0.3, -2, 5}, &outside), 7);
  EXPECT_TRUE(outside);
  // A single slice: linear in x and z, constant across y; off the slice plane is clamped onto it.
  const Linear f{1, {2, 0, -3}};
  const Image3D slab = make({4, 1, 3}, {0, 5, 0}, Eigen::Vector3d(0.5, 2, 0.25).asDiagonal(), f);
  EXPECT_NEAR(slab.sample({0.7, 5, 0.3}, &outside), f({0.7, 5, 0.3}), 1e-5);
  EXPECT_FALSE(outside);
  EXPECT_NEAR(slab.sample({0.7, 6, 0.3}, &outside), f({0.7, 5, 0.3}), 1e-5);
  EXPECT_TRUE(outside);
  EXPECT_TRUE(std::isfinite(slab.sample({0.7, 5, 0.3})));
}

TEST(Sample, RejectsInconsistentImagesAndPoints) {
  Image3D img;
  img.dims = {2, 2, 2};
  img.data = {1, 2, 3};
  EXPECT_THROW(img.sample({0, 0, 0}), std::invalid_argument);
  img.dims = {0, 2, 2};
  img.data = {};
  EXPECT_THROW(img.sample({0, 0, 0}), std::invalid_argument);
  img.dims = {1, 1, 1};
  img.data = {1};
  EXPECT_THROW(img.sample({std::nan(""), 0, 0}), std::invalid_argument);
  EXPECT_THROW(img.sample({0, std::numeric_limits<double>::infinity(), 0}), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------------------------
// The demo scene's image.

std::vector<Eigen::Vector3d> liver_nodes() {
  std::ifstream f(std::string(TENSORHAP_TEST_DATA) + "/meshes/liver.msh");
  std::string line;
  std::vector<Eigen::Vector3d> nodes;
  while (std::getline(f, line) && line.rfind("$NOD", 0) != 0) {
  }
  std::size_t n = 0;
  f >> n;
  for (std::size_t i = 0; i < n; ++i) {
    long id;
    Eigen::Vector3d p;
    f >> id >> p[0] >> p[1] >> p[2];
    nodes.push_back(p);
  }
  return nodes;
}

TEST(LiverImage, CoversTheLiverMeshWithAStiffInclusion) {
  const Image3D img = read_image(std::string(TENSORHAP_SOURCE_DIR) + "/config/images/liver_grey.nrrd");
  EXPECT_EQ(img.dims, (std::array<int, 3>{32, 24, 24}));
  const auto nodes = liver_nodes();
  ASSERT_EQ(nodes.size(), 181u);
  double lo = 1e9, hi = -1e9;
  for (const auto& p : nodes) {
    bool outside = true;
    const double g = img.sample(p, &outside);
    EXPECT_FALSE(outside) << p.transpose();
    lo = std::min(lo, g);
    hi = std::max(hi, g);
  }
  EXPECT_GE(lo, 0);
  EXPECT_LE(hi, 255);
  float vmin = 255, vmax = 0;
  for (float v : img.data) {
    vmin = std::min(vmin, v);
    vmax = std::max(vmax, v);
  }
  EXPECT_LT(vmin, 50);   // the soft vessel
  EXPECT_GT(vmax, 200);  // the stiff inclusion
}

}  // namespace
