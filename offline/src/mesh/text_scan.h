// Private helpers shared by the mesh readers: a tokenizer that tracks line numbers, number parsing with
// std::from_chars, message helpers, and bounds for reserves taken from counts in the file.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

namespace tensorhap::mesh::detail {

/// Throws InputError("name:line: what").
[[noreturn]] void fail(const std::string& name, std::size_t line, const std::string& what);

/// A token for a message: in quotes, cut to 40 characters, control and non-ASCII bytes shown as '?'.
std::string quote(std::string_view s);

/// Whole-token integer (an optional leading '+' is allowed). False on any other text or on overflow.
bool parse_int(std::string_view s, std::int64_t& out);
/// Whole-token real. Accepts "nan"/"inf" (callers reject them with a message that says so).
bool parse_real(std::string_view s, double& out);

bool iequals(std::string_view a, std::string_view b);
bool istarts_with(std::string_view s, std::string_view prefix);
std::string lower(std::string_view s);
std::string_view trim(std::string_view s);

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

/// How many items to reserve for a count read from a file: never more than the rest of the input could hold
/// (each item needs at least min_bytes bytes), so a corrupt count cannot make us allocate gigabytes.
inline std::size_t capped(std::int64_t count, std::size_t remaining_bytes, std::size_t min_bytes) {
  if (count <= 0) return 0;
  const std::size_t most = remaining_bytes / (min_bytes ? min_bytes : 1) + 1;
  return static_cast<std::uint64_t>(count) < most ? static_cast<std::size_t>(count) : most;
}

/// Node positions are std::uint32_t in Mesh; counts in files are checked against this.
inline constexpr std::int64_t kMaxCount = 0xfffffffeLL;

inline bool fits_i32(std::int64_t v) { return v >= INT32_MIN && v <= INT32_MAX; }

/// A cell/array name that holds region tags ("tag", "region", "gmsh:physical", "medit:ref", "CellEntityIds", ...).
bool is_tag_name(std::string_view name);

/// The whitespace-separated fields of one line.
class Fields {
 public:
  Fields() = default;
  Fields(std::string_view text, std::size_t line, bool comma_is_space)
      : s_(text), line_(line), comma_(comma_is_space) {}

  /// Next field; empty when the line has no more.
  std::string_view next() {
    while (pos_ < s_.size() && sep(s_[pos_])) ++pos_;
    const std::size_t b = pos_;
    while (pos_ < s_.size() && !sep(s_[pos_])) ++pos_;
    return s_.substr(b, pos_ - b);
  }
  /// The line after the fields already taken, without surrounding blanks.
  std::string_view rest() const { return trim(s_.substr(pos_)); }
  std::string_view text() const { return trim(s_); }
  std::size_t line() const { return line_; }

 private:
  bool sep(char c) const { return is_space(c) || (comma_ && c == ','); }
  std::string_view s_;
  std::size_t pos_ = 0, line_ = 0;
  bool comma_ = false;
};

/// Walks a text either token by token (free-format files: VTK, MEDIT) or line by line (Gmsh, TetGen, Vega),
/// always knowing the line it is on. A comment character, when given, hides the rest of its line.
class Cursor {
 public:
  Cursor(std::string_view text, std::string name, char comment = '\0', bool comma_is_space = false)
      : s_(text), name_(std::move(name)), comment_(comment), comma_(comma_is_space) {
    if (s_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // a UTF-8 byte order mark (Windows editors write one)
  }

  /// Next token, crossing line ends; empty at the end of the input.
  std::string_view next() {
    skip_blanks();
    const std::size_t b = pos_;
    while (pos_ < s_.size() && !sep(s_[pos_]) && !is_comment(s_[pos_])) ++pos_;
    // At the end, name the last line of the file rather than the empty one after its final newline.
    line_ = b < s_.size() || s_.empty() || s_.back() != '\n' || cur_line_ == 1 ? cur_line_ : cur_line_ - 1;
    return s_.substr(b, pos_ - b);
  }
  /// The token next() would return, without taking it.
  std::string_view peek() {
    const std::size_t p = pos_, cl = cur_line_, l = line_;
    const std::string_view t = next();
    pos_ = p, cur_line_ = cl, line_ = l;
    return t;
  }
  /// True when another token follows on the current line.
  bool more_on_line() const {
    std::size_t i = pos_;
    while (i < s_.size() && s_[i] != '\n' && sep(s_[i])) ++i;
    return i < s_.size() && s_[i] != '\n' && !is_comment(s_[i]);
  }
  /// The next line that holds a field (blank and comment-only lines are skipped); false at the end.
  bool next_line(Fields& out) {
    std::string_view l;
    while (raw_line(l)) {
      if (comment_ != '\0') l = l.substr(0, std::min(l.find(comment_), l.size()));
      if (!trim(l).empty() && !(comma_ && only_commas(l))) {
        out = Fields(l, line_, comma_);
        return true;
      }
    }
    return false;
  }
  /// The rest of the current line as is (may be empty); false at the end of the input.
  bool raw_line(std::string_view& out) {
    if (pos_ >= s_.size()) return false;
    const std::size_t e = std::min(s_.find('\n', pos_), s_.size());
    out = s_.substr(pos_, e - pos_);
    line_ = cur_line_;
    pos_ = e < s_.size() ? e + 1 : e;
    if (e < s_.size()) ++cur_line_;
    return true;
  }
  /// True when only blanks and comments remain.
  bool at_end() {
    skip_blanks();
    return pos_ >= s_.size();
  }

  /// Line of the last token or line handed out (the line the input ended on once it has).
  std::size_t line() const { return line_ ? line_ : cur_line_; }
  std::size_t remaining() const { return s_.size() - pos_; }
  const std::string& name() const { return name_; }
  [[noreturn]] void fail(const std::string& what) const { detail::fail(name_, line(), what); }
  [[noreturn]] void fail_at(std::size_t line, const std::string& what) const { detail::fail(name_, line, what); }

 private:
  bool sep(char c) const { return is_space(c) || (comma_ && c == ','); }
  bool is_comment(char c) const { return comment_ != '\0' && c == comment_; }
  bool only_commas(std::string_view l) const {
    for (char c : l)
      if (!sep(c)) return false;
    return true;
  }
  void skip_blanks() {
    while (pos_ < s_.size()) {
      const char c = s_[pos_];
      if (c == '\n') {
        ++cur_line_;
        ++pos_;
      } else if (sep(c)) {
        ++pos_;
      } else if (is_comment(c)) {
        while (pos_ < s_.size() && s_[pos_] != '\n') ++pos_;
      } else {
        break;
      }
    }
    line_ = cur_line_;
  }

  std::string_view s_;
  std::size_t pos_ = 0;
  std::size_t cur_line_ = 1;  // line at pos_
  std::size_t line_ = 0;      // line of the last token handed out
  std::string name_;
  char comment_;
  bool comma_;
};

/// The next field as an integer. `what` names the field in messages: a string, or a callable made into one only
/// when the field is bad (so the happy path builds no strings).
template <class What>
std::int64_t int_field(const Cursor& c, Fields& f, const What& what) {
  const std::string_view t = f.next();
  std::int64_t v = 0;
  if (!t.empty() && parse_int(t, v)) return v;
  std::string w;
  if constexpr (std::is_invocable_v<What>) {
    w = what();
  } else {
    w = what;
  }
  if (t.empty()) c.fail("line ends before " + w);
  c.fail("expected " + w + ", got " + quote(t));
}

/// The three coordinates of a node record (what = "node 12 (id 13)"): a missing, malformed or non-finite one
/// fails with the cursor's file and line. Shared by the readers whose node records are "id x y z ...".
inline Eigen::Vector3d read_xyz(const Cursor& c, Fields& f, const std::string& what) {
  Eigen::Vector3d x;
  for (int k = 0; k < 3; ++k) {
    const std::string_view t = f.next();
    if (t.empty()) c.fail(what + " has " + std::to_string(k) + " coordinates, expected 3");
    if (!parse_real(t, x[k])) c.fail(what + ": expected a coordinate, got " + quote(t));
    if (!std::isfinite(x[k])) c.fail(what + " has a non-finite coordinate " + quote(t));
  }
  return x;
}

}  // namespace tensorhap::mesh::detail
