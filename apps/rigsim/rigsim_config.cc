#include "rigsim/rigsim_config.h"

#include <toml++/toml.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace tensorhap::rigsim_app {
namespace {

std::string read_file(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw daemon::ConfigError(path.string() + ": cannot open the rig file");
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace

RigsimConfig parse_rigsim_config(const std::string& text, const std::filesystem::path& path) {
  const std::string missing = path.string() +
                              ": rig.can: missing (tensorhap-rigsim simulates the drives of a rig with [rig] kind = "
                              "\"can\" and a [rig.can] table: interface, node_ids, counts_per_motor_rev, "
                              "rated_torque_mNm, ...)";
  // Said first, before whatever else the file lacks: without [rig.can] there is nothing to simulate.
  try {
    if (!toml::parse(text, path.string())["rig"]["can"].is_table()) throw daemon::ConfigError(missing);
  } catch (const toml::parse_error&) {
    // tensorhapd's parser reports it with its line below
  }
  RigsimConfig out;
  out.rig = daemon::parse_rig_config(text, path);  // file:line:key messages for every table, [rig.can] included
  if (out.rig.rig_kind != "can") throw daemon::ConfigError(missing);
  return out;
}

RigsimConfig load_rigsim_config(const std::filesystem::path& path) {
  return parse_rigsim_config(read_file(path), path);
}

rigsim::RigSimulationConfig simulation_config(const RigsimConfig& config, const std::vector<std::uint8_t>& only_nodes) {
  const can::MasterConfig& m = config.rig.can.master;
  for (std::uint8_t id : only_nodes) {
    bool known = false;
    for (const can::DriveConfig& d : m.drives) known = known || d.node_id == id;
    if (!known)
      throw std::invalid_argument("--nodes: node " + std::to_string(id) + " is not in rig.can.node_ids of " +
                                  config.rig.path.string());
  }
  rigsim::RigSimulationConfig rc;
  int joint = 0;
  for (int j = 0; j < rt::kJoints; ++j) {
    const can::DriveConfig& d = m.drives[static_cast<std::size_t>(j)];
    const std::uint8_t id = d.node_id;
    bool wanted = only_nodes.empty();
    for (std::uint8_t n : only_nodes) wanted = wanted || n == id;
    rc.joints[static_cast<std::size_t>(j)] = d.scaling;  // the master's scaling: both sides agree by construction
    if (!wanted) continue;
    // RigSimulation pairs nodes[i] with joint i: a subset must keep the joint order, so nodes are only dropped
    // from the end. (A missing joint in the middle would shift the others.)
    if (joint != j)
      throw std::invalid_argument("--nodes: simulating node " + std::to_string(id) + " (joint " + std::to_string(j) +
                                  ") needs the nodes of the joints before it too");
    rigsim::DriveNodeConfig n;
    n.node_id = id;
    n.rated_torque_mNm = static_cast<std::uint32_t>(std::llround(d.scaling.rated_torque_Nm * 1000));
    n.max_torque_per_mille = static_cast<std::uint16_t>(d.scaling.max_torque_per_mille);
    n.serial = 0x52530000U + id;  // "RS" + node
    if (m.deadman_drive == j) n.deadman_statusword_bit = m.deadman_statusword_bit;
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
