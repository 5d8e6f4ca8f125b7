#include "tensorhap/rigsim/fault_script.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace tensorhap::rigsim {
namespace {

struct KindInfo {
  const char* name;
  FaultKind kind;
  const char* keys;  // allowed keys, space separated
  bool needs_node;
};

constexpr KindInfo kKinds[] = {
    {"heartbeat-stop", FaultKind::kHeartbeatStop, "node for", true},
    {"pdo-drop", FaultKind::kPdoDrop, "node for dir", true},
    {"pdo-delay", FaultKind::kPdoDelay, "node by for", true},
    {"emcy", FaultKind::kEmcy, "node code reg", true},
    {"drive-fault", FaultKind::kDriveFault, "node code for", true},
    {"garbage", FaultKind::kGarbage, "node count seed", false},
    {"bus-off", FaultKind::kBusOff, "", false},
    {"error-passive", FaultKind::kErrorPassive, "", false},
    {"error-active", FaultKind::kErrorActive, "", false},
    {"reboot", FaultKind::kReboot, "node", true},
    {"die", FaultKind::kDie, "", false},
};

std::vector<std::string_view> tokens(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= line.size() || line[i] == '#') break;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r' && line[j] != '#') ++j;
    out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

std::string expected_keys(const KindInfo& k) {
  std::string s;
  std::istringstream in(k.keys);
  std::string key;
  while (in >> key) s += (s.empty() ? "" : ", ") + key + "=";
  return s.empty() ? "no keys" : s;
}

[[noreturn]] void bad(const std::string& where, std::string_view token, const std::string& why) {
  throw FaultScriptError(where + ": bad token '" + std::string(token) + "' (" + why + ")");
}

double parse_seconds(const std::string& where, std::string_view token, std::string_view value, bool allow_inf) {
  const std::string v(value);
  if (allow_inf && v == "inf") return std::numeric_limits<double>::infinity();
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || errno != 0 || !std::isfinite(d) || d < 0)
    bad(where, token, std::string("expected seconds >= 0") + (allow_inf ? " or inf" : ""));
  return d;
}

std::uint64_t parse_uint(const std::string& where, std::string_view token, std::string_view value, std::uint64_t lo,
                         std::uint64_t hi) {
  const std::string v(value);
  char* end = nullptr;
  errno = 0;
  const bool digits = !v.empty() && v[0] != '-' && v[0] != '+';
  const unsigned long long u = digits ? std::strtoull(v.c_str(), &end, 0) : 0;
  if (!digits || end != v.c_str() + v.size() || errno != 0 || u < lo || u > hi)
    bad(where, token, "expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi));
  return u;
}

}  // namespace

const char* to_string(FaultKind kind) noexcept {
  for (const KindInfo& k : kKinds)
    if (k.kind == kind) return k.name;
  return "unknown";
}

FaultEvent parse_fault_line(std::string_view line, const std::string& where) {
  const std::vector<std::string_view> tok = tokens(line);
  if (tok.empty()) throw FaultScriptError(where + ": empty fault (expected '<t_s> <kind> [key=value ...]')");
  FaultEvent e;
  e.t_s = parse_seconds(where, tok[0], tok[0], false);
  if (tok.size() < 2) throw FaultScriptError(where + ": fault at " + std::string(tok[0]) + " s has no kind");
  const KindInfo* info = nullptr;
  for (const KindInfo& k : kKinds)
    if (tok[1] == k.name) info = &k;
  if (info == nullptr) {
    std::string all;
    for (const KindInfo& k : kKinds) all += (all.empty() ? "" : ", ") + std::string(k.name);
    bad(where, tok[1], "expected a fault kind: " + all);
  }
  e.kind = info->kind;
  if (e.kind == FaultKind::kDriveFault) e.duration_s = 0.0;
  if (e.kind == FaultKind::kEmcy) e.code = 0x1000;
  if (e.kind == FaultKind::kDriveFault) e.code = 0x2310;
  bool have_by = false;
  for (std::size_t i = 2; i < tok.size(); ++i) {
    const std::string_view t = tok[i];
    const std::size_t eq = t.find('=');
    const std::string key(t.substr(0, eq));
    std::istringstream allowed(info->keys);
    std::string a;
    bool ok = false;
    while (allowed >> a) ok = ok || a == key;
    if (eq == std::string_view::npos || !ok)
      bad(where, t, std::string("expected ") + expected_keys(*info) + " for " + info->name);
    const std::string_view value = t.substr(eq + 1);
    if (key == "node") {
      e.node = static_cast<std::uint8_t>(parse_uint(where, t, value, 1, 127));
    } else if (key == "for") {
      e.duration_s = parse_seconds(where, t, value, true);
    } else if (key == "by") {
      e.delay_s = parse_seconds(where, t, value, false);
      if (!(e.delay_s > 0)) bad(where, t, "expected a delay > 0 s");
      have_by = true;
    } else if (key == "dir") {
      if (value == "tx") {
        e.direction = PdoDirection::kTx;
      } else if (value == "rx") {
        e.direction = PdoDirection::kRx;
      } else if (value == "both") {
        e.direction = PdoDirection::kBoth;
      } else {
        bad(where, t, "expected dir=tx, dir=rx or dir=both");
      }
    } else if (key == "code") {
      e.code = static_cast<std::uint16_t>(parse_uint(where, t, value, 0, 0xFFFF));
    } else if (key == "reg") {
      e.error_register = static_cast<std::uint8_t>(parse_uint(where, t, value, 0, 0xFF));
    } else if (key == "count") {
      e.count = static_cast<std::uint32_t>(parse_uint(where, t, value, 1, 100000));
    } else if (key == "seed") {
      e.seed = static_cast<std::uint32_t>(parse_uint(where, t, value, 0, 0xFFFFFFFFULL));
    }
  }
  if (info->needs_node && e.node == 0)
    throw FaultScriptError(where + ": " + info->name + " needs node=N (expected " + expected_keys(*info) + ")");
  if (e.kind == FaultKind::kPdoDelay && !have_by)
    throw FaultScriptError(where + ": pdo-delay needs by=S (expected " + expected_keys(*info) + ")");
  return e;
}

std::vector<FaultEvent> parse_fault_script(std::string_view text, const std::string& source) {
  std::vector<FaultEvent> events;
  std::size_t start = 0;
  int line_no = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find('\n', start), text.size());
    ++line_no;
    const std::string_view line = text.substr(start, end - start);
    if (!tokens(line).empty()) events.push_back(parse_fault_line(line, source + ":" + std::to_string(line_no)));
    start = end + 1;
  }
  std::stable_sort(events.begin(), events.end(),
                   [](const FaultEvent& a, const FaultEvent& b) { return a.t_s < b.t_s; });
  return events;
}

std::vector<FaultEvent> load_fault_script(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw FaultScriptError(path.string() + ": cannot open the fault script");
  std::ostringstream ss;
  ss << f.rdbuf();
  return parse_fault_script(ss.str(), path.string());
}

std::string describe(const FaultEvent& e) {
  std::ostringstream s;
  s << e.t_s << ' ' << to_string(e.kind);
  auto hex = [](unsigned v) {
    std::ostringstream h;
    h << "0x" << std::hex << v;
    return h.str();
  };
  auto secs = [](double d) {
    if (std::isinf(d)) return std::string("inf");
    std::ostringstream o;
    o << d;
    return o.str();
  };
  if (e.node != 0) s << " node=" << static_cast<int>(e.node);
  switch (e.kind) {
    case FaultKind::kHeartbeatStop:
      s << " for=" << secs(e.duration_s);
      break;
    case FaultKind::kPdoDrop:
      s << " for=" << secs(e.duration_s)
        << (e.direction == PdoDirection::kTx   ? " dir=tx"
            : e.direction == PdoDirection::kRx ? " dir=rx"
                                               : " dir=both");
      break;
    case FaultKind::kPdoDelay:
      s << " by=" << secs(e.delay_s) << " for=" << secs(e.duration_s);
      break;
    case FaultKind::kEmcy:
      s << " code=" << hex(e.code) << " reg=" << hex(e.error_register);
      break;
    case FaultKind::kDriveFault:
      s << " code=" << hex(e.code) << " for=" << secs(e.duration_s);
      break;
    case FaultKind::kGarbage:
      s << " count=" << e.count << " seed=" << e.seed;
      break;
    default:
      break;
  }
  return s.str();
}

}  // namespace tensorhap::rigsim
