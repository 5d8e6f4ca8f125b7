// read_mesh (dispatch by extension), read_file_bytes, and the helpers of text_scan.h.
#include "tensorhap/mesh/io.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <system_error>

#include "tensorhap/util/error.h"
#include "text_scan.h"

namespace tensorhap::mesh {

namespace detail {

void fail(const std::string& name, std::size_t line, const std::string& what) {
  throw InputError(where(name, line, what));
}

std::string quote(std::string_view s) {
  constexpr std::size_t kMax = 40;
  std::string q = "'";
  for (std::size_t i = 0; i < s.size() && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    q += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (s.size() > kMax) q += "...";
  return q + "'";
}

bool parse_int(std::string_view s, std::int64_t& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool parse_real(std::string_view s, double& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.front() == '+') return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out, std::chars_format::general);
  if (r.ptr != s.data() + s.size()) return false;
  if (r.ec == std::errc()) return true;
  if (r.ec != std::errc::result_out_of_range) return false;
  // from_chars leaves the value alone on overflow and underflow; strtod tells them apart (1e-400 -> 0,
  // 1e400 -> inf, which the callers reject as non-finite).
  const std::string copy(s);
  out = std::strtod(copy.c_str(), nullptr);
  return true;
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const char x = a[i] >= 'A' && a[i] <= 'Z' ? static_cast<char>(a[i] - 'A' + 'a') : a[i];
    const char y = b[i] >= 'A' && b[i] <= 'Z' ? static_cast<char>(b[i] - 'A' + 'a') : b[i];
    if (x != y) return false;
  }
  return true;
}

bool istarts_with(std::string_view s, std::string_view prefix) {
  return s.size() >= prefix.size() && iequals(s.substr(0, prefix.size()), prefix);
}

std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return r;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

bool is_tag_name(std::string_view name) {
  const std::string n = lower(name);
  return n.find("tag") != std::string::npos || n.find("region") != std::string::npos || n == "gmsh:physical" ||
         n == "medit:ref" || n == "cellentityids" || n == "material" || n == "materialid" || n == "material_id" ||
         n == "materials" || n == "ref";
}

}  // namespace detail

namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

}  // namespace

std::string read_file_bytes(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(where(name, 0, "is a directory, not a file"));
  errno = 0;
  std::unique_ptr<std::FILE, FileCloser> f(std::fopen(path.c_str(), "rb"));
  if (!f) throw InputError(where(name, 0, std::string("cannot open file: ") + std::strerror(errno)));
  // Read straight into a buffer of the file's size (growing by appends copies a large mesh several times);
  // keep reading past that size in case the file grew meanwhile or the size is unknown (pipes).
  std::string data;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  data.resize(ec ? 0 : static_cast<std::size_t>(size));
  std::size_t got = std::fread(data.data(), 1, data.size(), f.get());
  char buf[1 << 16];
  if (got == data.size()) {
    for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, f.get())) > 0;) {
      data.resize(got);
      data.append(buf, n);
      got += n;
    }
  }
  data.resize(got);
  if (std::ferror(f.get())) throw InputError(where(name, 0, std::string("cannot read file: ") + std::strerror(errno)));
  return data;
}

Mesh read_mesh(const std::filesystem::path& path) {
  const std::string name = path.string();
  const std::string ext = detail::lower(path.extension().string());
  Mesh m;
  if (ext == ".msh") {
    m = read_gmsh(read_file_bytes(path), name);
  } else if (ext == ".vtk") {
    m = read_vtk_legacy(read_file_bytes(path), name);
  } else if (ext == ".vtu") {
    m = read_vtu(read_file_bytes(path), name);
  } else if (ext == ".veg") {
    m = read_vega(read_file_bytes(path), name);
  } else if (ext == ".mesh") {
    m = read_medit(read_file_bytes(path), name);
  } else if (ext == ".node" || ext == ".ele") {
    // TetGen keeps a mesh in sibling files: x.node (points), x.ele (tets), optionally x.face (boundary markers).
    // Keep the extension's case for the siblings (x.NODE -> x.ELE).
    const bool upper = path.extension().string() != ext;
    auto sibling = [&](std::string e) {
      if (upper)
        for (char& c : e)
          if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
      std::filesystem::path p = path;
      p.replace_extension(e);
      return p;
    };
    const std::filesystem::path node = sibling(".node"), ele = sibling(".ele"), face = sibling(".face");
    auto need = [&](const std::filesystem::path& p, const char* what) {
      std::error_code ec;
      if (!std::filesystem::exists(p, ec))
        throw InputError(
            where(name, 0,
                  std::string("a TetGen mesh needs its ") + what + " file " + p.string() + ", which does not exist"));
      return read_file_bytes(p);
    };
    const std::string node_text = need(node, ".node");
    const std::string ele_text = need(ele, ".ele");
    std::error_code ec;
    const std::string face_text = std::filesystem::exists(face, ec) ? read_file_bytes(face) : std::string();
    std::filesystem::path base = path;
    base.replace_extension();
    m = read_tetgen(node_text, ele_text, face_text, base.string());
  } else {
    throw InputError(where(name, 0,
                           "unknown mesh file extension " + detail::quote(path.extension().string()) +
                               " (known: .msh, .vtk, .vtu, .node/.ele, .veg, .mesh)"));
  }
  m.source = name;
  return m;
}

}  // namespace tensorhap::mesh
