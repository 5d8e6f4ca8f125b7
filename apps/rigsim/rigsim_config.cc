#include "rigsim/rigsim_config.h"

#include <toml++/toml.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

namespace tensorhap::rigsim_app {
namespace {

using daemon::ConfigError;

// Keys of [rig.can] as tensorhapd's kind = "can" reads them; the ones rigsim does not need are accepted and ignored.
const std::set<std::string> kCanKeys = {"interface",
                                        "master_node_id",
                                        "node_ids",
                                        "counts_per_motor_rev",
                                        "offset_rad",
                                        "rated_torque_mNm",
                                        "max_torque_per_mille",
                                        "master_heartbeat_period_ms",
                                        "master_heartbeat_timeout_ms",
                                        "drive_heartbeat_period_ms",
                                        "drive_heartbeat_timeout_ms",
                                        "pdo_timeout_cycles",
                                        "abort_connection_option",
                                        "quick_stop_option",
                                        "fault_reaction_option",
                                        "velocity_pdo",
                                        "torque_actual_pdo",
                                        "deadman_drive",
                                        "deadman_statusword_bit",
                                        "sdo_timeout_ms",
                                        "boot_timeout_ms",
                                        "start_timeout_ms",
                                        "enable_timeout_ms",
                                        "bus_off_recovery",
                                        "bitrate",
                                        "send_busy_fault_streak",
                                        "max_frames_per_read",
                                        "velocity_filter_hz"};

struct Ctx {
  std::string file;
  [[noreturn]] void fail(const toml::node& n, const std::string& key, const std::string& what) const {
    throw ConfigError(file + ":" + std::to_string(n.source().begin.line) + ": " + key + ": " + what);
  }
};

double number(const Ctx& c, const toml::node& n, const std::string& key) {
  if (!n.is_number()) c.fail(n, key, "expected a number");
  const double v = n.is_integer() ? static_cast<double>(n.as_integer()->get()) : n.as_floating_point()->get();
  if (!std::isfinite(v)) c.fail(n, key, "expected a finite number");
  return v;
}

rt::Vec3 vec3(const Ctx& c, const toml::node& n, const std::string& key) {
  const toml::array* a = n.as_array();
  if (!a || a->size() != 3) c.fail(n, key, "expected an array of 3 numbers (one per joint)");
  rt::Vec3 v;
  for (int i = 0; i < 3; ++i)
    v[i] = number(c, *a->get(static_cast<std::size_t>(i)), key + "[" + std::to_string(i) + "]");
  return v;
}

std::int64_t integer(const Ctx& c, const toml::node& n, const std::string& key, std::int64_t lo, std::int64_t hi) {
  if (!n.is_integer()) c.fail(n, key, "expected an integer");
  const std::int64_t v = n.as_integer()->get();
  if (v < lo || v > hi)
    c.fail(n, key, "got " + std::to_string(v) + " (expected " + std::to_string(lo) + ".." + std::to_string(hi) + ")");
  return v;
}

void parse_can(const Ctx& c, const toml::table& t, CanSection* out) {
  const std::string n = "rig.can";
  for (auto&& [k, v] : t)
    if (!kCanKeys.count(std::string(k.str())))
      c.fail(v, n + "." + std::string(k.str()), "unknown key (see docs/config.md for [rig.can])");
  if (const toml::node* v = t.get("interface")) {
    if (!v->is_string() || v->as_string()->get().empty())
      c.fail(*v, n + ".interface", "expected a name like \"vcan0\"");
    out->interface = v->as_string()->get();
  }
  const toml::node* ids = t.get("node_ids");
  if (!ids) c.fail(t, n + ".node_ids", "missing (expected the drives' node ids, one per joint, e.g. [1, 2, 3])");
  const toml::array* a = ids->as_array();
  if (!a || a->size() != static_cast<std::size_t>(rt::kJoints)) c.fail(*ids, n + ".node_ids", "expected 3 node ids");
  for (int j = 0; j < rt::kJoints; ++j) {
    out->node_ids[j] = static_cast<std::uint8_t>(
        integer(c, *a->get(static_cast<std::size_t>(j)), n + ".node_ids[" + std::to_string(j) + "]", 1, 127));
    for (int k = 0; k < j; ++k)
      if (out->node_ids[k] == out->node_ids[j]) c.fail(*ids, n + ".node_ids", "node ids must be distinct");
  }
  const toml::node* cpr = t.get("counts_per_motor_rev");
  if (!cpr) c.fail(t, n + ".counts_per_motor_rev", "missing (encoder counts per motor revolution, per joint)");
  out->counts_per_motor_rev = vec3(c, *cpr, n + ".counts_per_motor_rev");
  const toml::node* rated = t.get("rated_torque_mNm");
  if (!rated) c.fail(t, n + ".rated_torque_mNm", "missing (the drives' 0x6076, per joint)");
  out->rated_torque_mNm = vec3(c, *rated, n + ".rated_torque_mNm");
  if (const toml::node* v = t.get("offset_rad")) out->offset_rad = vec3(c, *v, n + ".offset_rad");
  if (const toml::node* v = t.get("max_torque_per_mille"))
    out->max_torque_per_mille = vec3(c, *v, n + ".max_torque_per_mille");
  for (int j = 0; j < rt::kJoints; ++j) {
    const std::string idx = "[" + std::to_string(j) + "]";
    if (!(out->counts_per_motor_rev[j] > 0)) c.fail(*cpr, n + ".counts_per_motor_rev" + idx, "must be > 0");
    if (!(out->rated_torque_mNm[j] >= 1 && out->rated_torque_mNm[j] <= 4294967295.0 &&
          out->rated_torque_mNm[j] == std::floor(out->rated_torque_mNm[j])))
      c.fail(*rated, n + ".rated_torque_mNm" + idx, "must be a whole number of mN m >= 1 (0x6076 is u32)");
    const double m = out->max_torque_per_mille[j];
    if (!(m >= 1 && m <= 32767 && m == std::floor(m)))
      c.fail(*t.get("max_torque_per_mille"), n + ".max_torque_per_mille" + idx, "must be whole, 1..32767");
  }
  if (const toml::node* v = t.get("deadman_drive"))
    out->deadman_drive = static_cast<int>(integer(c, *v, n + ".deadman_drive", -1, rt::kJoints - 1));
  if (const toml::node* v = t.get("deadman_statusword_bit")) {
    out->deadman_statusword_bit = static_cast<int>(integer(c, *v, n + ".deadman_statusword_bit", 8, 15));
    if (out->deadman_statusword_bit != 8 && out->deadman_statusword_bit < 14)
      c.fail(*v, n + ".deadman_statusword_bit", "expected 8, 14 or 15 (the manufacturer-specific bits)");
  }
}

std::string read_file(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw ConfigError(path.string() + ": cannot open the rig file");
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace

RigsimConfig parse_rigsim_config(const std::string& text, const std::filesystem::path& path) {
  toml::table root;
  try {
    root = toml::parse(text, path.string());
  } catch (const toml::parse_error& e) {
    throw ConfigError(path.string() + ":" + std::to_string(e.source().begin.line) + ": " +
                      std::string(e.description()));
  }
  const Ctx c{path.string()};
  RigsimConfig out;
  // Lines tensorhapd's parser must not see: [rig.can] (header and entries) and rig.kind (a "can" rig is the
  // master's business; here the same file describes what is simulated). They are blanked, not removed, so that the
  // parser's messages keep their line numbers.
  std::set<std::size_t> blank;
  const toml::table* rig = root["rig"].as_table();
  const toml::node* can_node = rig ? rig->get("can") : nullptr;
  if (rig == nullptr || can_node == nullptr)
    throw ConfigError(path.string() +
                      ": rig.can: missing (tensorhap-rigsim needs a [rig.can] table: interface, "
                      "node_ids, counts_per_motor_rev, rated_torque_mNm, ...)");
  if (!can_node->is_table()) c.fail(*can_node, "rig.can", "expected a table");
  parse_can(c, *can_node->as_table(), &out.can);
  std::vector<std::string> lines;
  {
    std::istringstream in(text);
    std::string l;
    while (std::getline(in, l)) lines.push_back(l);
  }
  auto blank_range = [&](const toml::source_region& a, const toml::source_region& b) {
    for (std::size_t l = a.begin.line; l <= b.end.line && l >= 1; ++l) blank.insert(l);
  };
  for (auto&& [k, v] : *can_node->as_table()) blank_range(k.source(), v.source());
  for (auto&& [k, v] : *rig) {
    if (k.str() == "kind") blank_range(k.source(), v.source());
    if (k.str() == "can") {
      const std::size_t l = k.source().begin.line;  // [rig.can] header (or a dotted/inline can = ... line)
      if (l >= 1 && l <= lines.size()) blank.insert(l);
    }
  }
  std::string filtered;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (blank.count(i + 1) != 0) {
      const std::string& l = lines[i];
      const std::size_t s = l.find_first_not_of(" \t");
      // Never blank a table header other than [rig.can] (a source region that ran past its own line).
      if (s != std::string::npos && l[s] == '[' && l.compare(s, 9, "[rig.can]") != 0) {
        filtered += l + "\n";
        continue;
      }
      filtered += "\n";
    } else {
      filtered += lines[i] + "\n";
    }
  }
  out.rig = daemon::parse_rig_config(filtered, path);
  return out;
}

RigsimConfig load_rigsim_config(const std::filesystem::path& path) {
  return parse_rigsim_config(read_file(path), path);
}

rigsim::RigSimulationConfig simulation_config(const RigsimConfig& config, const rt::Device& device,
                                              const std::vector<std::uint8_t>& only_nodes) {
  for (std::uint8_t id : only_nodes) {
    bool known = false;
    for (std::uint8_t n : config.can.node_ids) known = known || n == id;
    if (!known)
      throw std::invalid_argument("--nodes: node " + std::to_string(id) + " is not in rig.can.node_ids of " +
                                  config.rig.path.string());
  }
  rigsim::RigSimulationConfig rc;
  int joint = 0;
  for (int j = 0; j < rt::kJoints; ++j) {
    const std::uint8_t id = config.can.node_ids[j];
    bool wanted = only_nodes.empty();
    for (std::uint8_t n : only_nodes) wanted = wanted || n == id;
    canopen::JointScalingConfig& s = rc.joints[j];
    s.counts_per_motor_rev = config.can.counts_per_motor_rev[j];
    s.gear_ratio = device.transmission().gear_ratio[j];
    s.direction = device.transmission().direction[j] < 0 ? -1 : 1;
    s.offset_rad = config.can.offset_rad[j];
    s.rated_torque_Nm = config.can.rated_torque_mNm[j] / 1000.0;
    s.max_torque_per_mille = static_cast<std::int32_t>(config.can.max_torque_per_mille[j]);
    if (!wanted) continue;
    // RigSimulation pairs nodes[i] with joint i: a subset must keep the joint order, so nodes are only dropped
    // from the end. (A missing joint in the middle would shift the others.)
    if (joint != j)
      throw std::invalid_argument("--nodes: simulating node " + std::to_string(id) + " (joint " + std::to_string(j) +
                                  ") needs the nodes of the joints before it too");
    rigsim::DriveNodeConfig n;
    n.node_id = id;
    n.rated_torque_mNm = static_cast<std::uint32_t>(config.can.rated_torque_mNm[j]);
    n.max_torque_per_mille = static_cast<std::uint16_t>(config.can.max_torque_per_mille[j]);
    n.serial = 0x52530000U + id;  // "RS" + node
    if (config.can.deadman_drive == j) n.deadman_statusword_bit = config.can.deadman_statusword_bit;
    rc.nodes.push_back(n);
    ++joint;
  }
  return rc;
}

std::vector<std::uint8_t> parse_node_list(const std::string& text) {
  std::vector<std::uint8_t> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    const std::string tok = text.substr(start, end - start);
    char* stop = nullptr;
    const long v = tok.empty() ? 0 : std::strtol(tok.c_str(), &stop, 10);
    if (tok.empty() || stop != tok.c_str() + tok.size() || v < 1 || v > 127)
      throw std::invalid_argument("--nodes: bad token '" + tok + "' (expected node ids 1..127, e.g. 1,2,3)");
    for (std::uint8_t o : out)
      if (o == v) throw std::invalid_argument("--nodes: node " + tok + " is given twice");
    out.push_back(static_cast<std::uint8_t>(v));
    start = end + 1;
  }
  return out;
}

}  // namespace tensorhap::rigsim_app
