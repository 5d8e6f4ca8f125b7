// Errors raised by the offline tools on bad input.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

namespace tensorhap {

/// Bad user input (mesh, scene, image, command line). The message is one line and names the file and, where it
/// applies, the line, node or element: "liver.msh:42: element 17 (id 18) references unknown node id 9000".
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// "file:line: what" (line 0 means "no line": "file: what").
inline std::string where(const std::string& file, std::size_t line, const std::string& what) {
  if (line == 0) return file + ": " + what;
  return file + ":" + std::to_string(line) + ": " + what;
}

}  // namespace tensorhap
