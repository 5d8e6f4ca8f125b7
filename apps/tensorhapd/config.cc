#include "tensorhapd/config.h"

#include <toml++/toml.h>

#include <Eigen/Geometry>

#include <cctype>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <type_traits>

#include "tensorhap/drivers/sim_rig.h"

namespace tensorhap::daemon {
namespace {

using rt::Mat3;
using rt::Vec3;

// Messages: "<file>:<line>: <key>: <what is wrong> (expected ...)". Validators of the rt structs name their fields
// their own way ("RtConfig.priority", "sim.q0[1]"); `rename` maps those names to the config keys, and `line_of`
// remembers where each key was given, so their messages get the same file:line prefix and the key the file uses.
struct Ctx {
  std::string file;
  std::map<std::string, std::string> rename;  // validator's field name -> config key
  std::map<std::string, int> line_of;         // config key -> line it was given on

  static int line(const toml::node& n) { return static_cast<int>(n.source().begin.line); }
  std::string at(int line_no) const { return line_no > 0 ? file + ":" + std::to_string(line_no) : file; }
  std::string at(const toml::node& n) const { return at(line(n)); }
  [[noreturn]] void fail(const toml::node& n, const std::string& key, const std::string& what) const {
    throw ConfigError(at(n) + ": " + key + ": " + what);
  }
  void given(const std::string& key, const toml::node& n) { line_of[key] = line(n); }

  // Rewrites a validator's message into config keys and prefixes the line of the first key in it that the file
  // gave (else `fallback_line`).
  [[noreturn]] void rethrow(const std::exception& e, int fallback_line) const {
    const std::string msg = e.what();
    std::string out;
    int line_no = 0;
    std::size_t i = 0;
    auto ident = [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; };
    while (i < msg.size()) {
      if (!(std::isalpha(static_cast<unsigned char>(msg[i])) || msg[i] == '_') || (i > 0 && ident(msg[i - 1]))) {
        out += msg[i++];
        continue;
      }
      std::size_t j = i;
      while (j < msg.size() && (ident(msg[j]) || msg[j] == '.' || msg[j] == '[' || msg[j] == ']')) ++j;
      while (j > i && msg[j - 1] == '.') --j;
      std::string token = msg.substr(i, j - i);
      // Try the whole token, then without one trailing index ("device.limits.q_min[1]").
      std::string base = token, index;
      if (!rename.count(base) && !line_of.count(base) && base.back() == ']') {
        const std::size_t b = base.rfind('[');
        if (b != std::string::npos && b > 0) {
          index = base.substr(b);
          base = base.substr(0, b);
        }
      }
      const auto r = rename.find(base);
      const std::string key = r != rename.end() ? r->second : base;
      if (r != rename.end() || line_of.count(key)) token = key + index;
      if (line_no == 0) {
        const auto l = line_of.find(key);
        if (l != line_of.end()) line_no = l->second;
      }
      out += token;
      i = j;
    }
    throw ConfigError(at(line_no > 0 ? line_no : fallback_line) + ": " + out);
  }
};

const char* type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a floating-point number";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::table:
      return "a table";
    default:
      return "a date/time";
  }
}

std::string join(const std::set<std::string>& names) {
  std::string list;
  for (const auto& a : names) list += (list.empty() ? "" : ", ") + a;
  return list;
}

std::string dotted(const std::string& table, const std::string& key) { return table.empty() ? key : table + "." + key; }

std::string fmt_num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

void reject_unknown(const Ctx& c, const toml::table& t, const std::string& table_name,
                    std::initializer_list<const char*> allowed) {
  const std::set<std::string> ok(allowed.begin(), allowed.end());
  for (auto&& [k, v] : t) {
    const std::string key(k.str());
    if (!ok.count(key)) c.fail(v, dotted(table_name, key), "unknown key (expected one of: " + join(ok) + ")");
  }
}

const toml::table* opt_table(const Ctx& c, const toml::table& parent, const std::string& parent_name,
                             const std::string& key) {
  const toml::node* n = parent.get(key);
  if (!n) return nullptr;
  if (!n->is_table()) c.fail(*n, dotted(parent_name, key), std::string("got ") + type_name(*n) + " (expected a table)");
  return n->as_table();
}

double number(const Ctx& c, const toml::node& n, const std::string& key, bool allow_inf = false) {
  if (!n.is_number()) c.fail(n, key, std::string("got ") + type_name(n) + " (expected a number)");
  const double v = n.is_integer() ? static_cast<double>(n.as_integer()->get()) : n.as_floating_point()->get();
  if (std::isnan(v) || (std::isinf(v) && !(allow_inf && v > 0)))
    c.fail(n, key, "got " + std::to_string(v) + " (expected a finite number)");
  return v;
}

Vec3 vec3(const Ctx& c, const toml::node& n, const std::string& key) {
  const toml::array* a = n.as_array();
  if (!a) c.fail(n, key, std::string("got ") + type_name(n) + " (expected an array of 3 numbers)");
  if (a->size() != 3)
    c.fail(n, key, "got an array of " + std::to_string(a->size()) + " (expected an array of 3 numbers)");
  Vec3 v;
  for (int i = 0; i < 3; ++i)
    v[i] = number(c, *a->get(static_cast<std::size_t>(i)), key + "[" + std::to_string(i) + "]");
  return v;
}

std::int64_t integer(const Ctx& c, const toml::node& n, const std::string& key, std::int64_t lo, std::int64_t hi) {
  if (!n.is_integer()) c.fail(n, key, std::string("got ") + type_name(n) + " (expected an integer)");
  const std::int64_t v = n.as_integer()->get();
  if (v < lo || v > hi)
    c.fail(n, key,
           "got " + std::to_string(v) + " (expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi) +
               ")");
  return v;
}

bool boolean(const Ctx& c, const toml::node& n, const std::string& key) {
  if (!n.is_boolean()) c.fail(n, key, std::string("got ") + type_name(n) + " (expected true or false)");
  return n.as_boolean()->get();
}

std::string string(const Ctx& c, const toml::node& n, const std::string& key) {
  if (!n.is_string()) c.fail(n, key, std::string("got ") + type_name(n) + " (expected a string)");
  return n.as_string()->get();
}

// A string that must be one of `choices`; returns its index.
int choice(const Ctx& c, const toml::node& n, const std::string& key, std::initializer_list<const char*> choices) {
  const std::string s = string(c, n, key);
  std::string expected;
  int i = 0;
  for (const char* ch : choices) {
    if (s == ch) return i;
    expected +=
        (i == 0 ? "\"" : (i + 1 == static_cast<int>(choices.size()) ? " or \"" : ", \"")) + std::string(ch) + "\"";
    ++i;
  }
  c.fail(n, key, "got \"" + s + "\" (expected " + expected + ")");
}

// Optional readers: leave *out alone when the key is absent; record where it was given.
void opt(Ctx& c, const toml::table& t, const std::string& tname, const char* key, double* out) {
  if (const toml::node* n = t.get(key)) {
    *out = number(c, *n, dotted(tname, key));
    c.given(dotted(tname, key), *n);
  }
}
void opt(Ctx& c, const toml::table& t, const std::string& tname, const char* key, Vec3* out) {
  if (const toml::node* n = t.get(key)) {
    *out = vec3(c, *n, dotted(tname, key));
    c.given(dotted(tname, key), *n);
  }
}
void opt(Ctx& c, const toml::table& t, const std::string& tname, const char* key, bool* out) {
  if (const toml::node* n = t.get(key)) {
    *out = boolean(c, *n, dotted(tname, key));
    c.given(dotted(tname, key), *n);
  }
}
template <typename Int>
void opt_int(Ctx& c, const toml::table& t, const std::string& tname, const char* key, Int* out) {
  if (const toml::node* n = t.get(key)) {
    static_assert(sizeof(Int) < 8 || std::is_signed_v<Int>, "the range must fit an int64");
    constexpr std::int64_t lo = static_cast<std::int64_t>(std::numeric_limits<Int>::min());
    constexpr std::int64_t hi = static_cast<std::int64_t>(std::numeric_limits<Int>::max());
    *out = static_cast<Int>(integer(c, *n, dotted(tname, key), lo, hi));
    c.given(dotted(tname, key), *n);
  }
}

int table_line(const toml::table* t) { return t ? Ctx::line(*t) : 0; }

toml::table parse_toml(const std::string& text, const std::filesystem::path& path) {
  try {
    return toml::parse(text, path.string());
  } catch (const toml::parse_error& e) {
    throw ConfigError(path.string() + ":" + std::to_string(e.source().begin.line) + ": " +
                      std::string(e.description()));
  }
}

std::string read_file(const std::filesystem::path& path, const char* what) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw ConfigError(path.string() + ": cannot open the " + what);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// ---- [realtime]
void parse_realtime(Ctx& c, const toml::table& root, rt::RtConfig* r) {
  c.rename.insert({{"RtConfig.policy", "realtime.policy"},
                   {"RtConfig.priority", "realtime.priority"},
                   {"RtConfig.cpu", "realtime.cpu"},
                   {"RtConfig.rate_hz", "realtime.rate_hz"},
                   {"RtConfig.overrun_fault_streak", "realtime.overrun_fault_streak"},
                   {"RtConfig.stack_prefault_bytes", "realtime.stack_prefault_bytes"}});
  const toml::table* t = opt_table(c, root, "", "realtime");
  if (t) {
    const std::string n = "realtime";
    reject_unknown(c, *t, n,
                   {"policy", "priority", "cpu", "rate_hz", "overrun_fault_streak", "stack_prefault_bytes",
                    "lock_memory", "dma_latency"});
    if (const toml::node* p = t->get("policy")) {
      r->policy = choice(c, *p, "realtime.policy", {"enforce", "ignore"}) == 0 ? rt::RealtimePolicy::kEnforce
                                                                               : rt::RealtimePolicy::kIgnore;
      c.given("realtime.policy", *p);
    }
    opt_int(c, *t, n, "priority", &r->priority);
    opt_int(c, *t, n, "cpu", &r->cpu);
    opt(c, *t, n, "rate_hz", &r->rate_hz);
    opt_int(c, *t, n, "overrun_fault_streak", &r->overrun_fault_streak);
    std::int64_t prefault = static_cast<std::int64_t>(r->stack_prefault_bytes);
    opt_int(c, *t, n, "stack_prefault_bytes", &prefault);
    if (prefault < 0) c.fail(*t->get("stack_prefault_bytes"), "realtime.stack_prefault_bytes", "must be >= 0");
    r->stack_prefault_bytes = static_cast<std::size_t>(prefault);
    opt(c, *t, n, "lock_memory", &r->lock_memory);
    opt(c, *t, n, "dma_latency", &r->dma_latency);
  }
  try {
    r->validate();
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, table_line(t));
  }
}

// ---- [device], [device.phantom] / [device.gantry], [device.transmission], [device.limits]
std::unique_ptr<rt::Device> parse_device(Ctx& c, const toml::table& root, rt::DeviceConfig* d) {
  c.rename.insert(
      {{"device.limits.q_min", "device.limits.q_min_rad"}, {"device.limits.q_max", "device.limits.q_max_rad"}});
  const toml::table* t = opt_table(c, root, "", "device");
  rt::DeviceKind kind = rt::DeviceKind::kPhantom;
  if (t) {
    reject_unknown(c, *t, "device", {"kind", "phantom", "gantry", "transmission", "limits", "max_stiffness_N_per_m"});
    if (const toml::node* k = t->get("kind")) {
      kind =
          choice(c, *k, "device.kind", {"phantom", "gantry"}) == 0 ? rt::DeviceKind::kPhantom : rt::DeviceKind::kGantry;
      c.given("device.kind", *k);
    }
  }
  *d = kind == rt::DeviceKind::kPhantom ? rt::default_phantom_config() : rt::default_gantry_config();
  if (t) {
    const char* other = kind == rt::DeviceKind::kPhantom ? "gantry" : "phantom";
    if (const toml::node* o = t->get(other))
      c.fail(*o, std::string("device.") + other,
             std::string("given, but device.kind is \"") + (kind == rt::DeviceKind::kPhantom ? "phantom" : "gantry") +
                 "\" (expected [device." + (kind == rt::DeviceKind::kPhantom ? "phantom" : "gantry") + "])");
    if (const toml::table* p = opt_table(c, *t, "device", "phantom")) {
      const std::string n = "device.phantom";
      reject_unknown(c, *p, n, {"l1_m", "l2_m", "offset_m", "elbow_min_rad", "elbow_max_rad"});
      opt(c, *p, n, "l1_m", &d->phantom.l1_m);
      opt(c, *p, n, "l2_m", &d->phantom.l2_m);
      opt(c, *p, n, "offset_m", &d->phantom.offset_m);
      opt(c, *p, n, "elbow_min_rad", &d->phantom.elbow_min_rad);
      opt(c, *p, n, "elbow_max_rad", &d->phantom.elbow_max_rad);
    }
    if (const toml::table* g = opt_table(c, *t, "device", "gantry")) {
      const std::string n = "device.gantry";
      reject_unknown(c, *g, n, {"radius_m", "offset_m"});
      opt(c, *g, n, "radius_m", &d->gantry.radius_m);
      opt(c, *g, n, "offset_m", &d->gantry.offset_m);
    }
    if (const toml::table* tr = opt_table(c, *t, "device", "transmission")) {
      const std::string n = "device.transmission";
      reject_unknown(c, *tr, n, {"gear_ratio", "direction"});
      opt(c, *tr, n, "gear_ratio", &d->transmission.gear_ratio);
      opt(c, *tr, n, "direction", &d->transmission.direction);
    }
    if (const toml::node* k = t->get("max_stiffness_N_per_m")) {
      opt(c, *t, "device", "max_stiffness_N_per_m", &d->max_stiffness_N_per_m);
      const double ceiling = rt::max_stiffness_ceiling(kind);
      if (!(d->max_stiffness_N_per_m > 0) || !(d->max_stiffness_N_per_m <= ceiling))
        c.fail(*k, "device.max_stiffness_N_per_m",
               "must be in (0, " + fmt_num(ceiling) + "] N/m (the " +
                   (kind == rt::DeviceKind::kPhantom ? "phantom" : "gantry") + "'s ceiling), got " +
                   fmt_num(d->max_stiffness_N_per_m));
    }
    if (const toml::table* l = opt_table(c, *t, "device", "limits")) {
      const std::string n = "device.limits";
      reject_unknown(c, *l, n, {"q_min_rad", "q_max_rad"});
      opt(c, *l, n, "q_min_rad", &d->limits.q_min);
      opt(c, *l, n, "q_max_rad", &d->limits.q_max);
    }
  }
  try {
    return rt::make_device(*d);
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, table_line(t));
  }
}

Mat3 rotation_zyx_deg(const Vec3& zyx_deg) {
  const double k = std::numbers::pi / 180.0;
  const Eigen::AngleAxisd z(k * zyx_deg[0], Vec3::UnitZ()), y(k * zyx_deg[1], Vec3::UnitY()),
      x(k * zyx_deg[2], Vec3::UnitX());
  return (z * y * x).toRotationMatrix();
}

// ---- [mount]: p_scene = R * p_device + t
void parse_mount(Ctx& c, const toml::table& root, RigConfig* cfg) {
  const toml::table* t = opt_table(c, root, "", "mount");
  if (!t) return;
  reject_unknown(c, *t, "mount", {"rotation", "rotation_deg", "translation_m"});
  const toml::node* rows = t->get("rotation");
  const toml::node* deg = t->get("rotation_deg");
  if (rows && deg) c.fail(*deg, "mount.rotation_deg", "given together with mount.rotation (expected one of the two)");
  if (rows) {
    const toml::array* a = rows->as_array();
    if (!a || a->size() != 3)
      c.fail(*rows, "mount.rotation", "expected 3 rows of 3 numbers, [[r00, r01, r02], [r10, ...], [r20, ...]]");
    for (int i = 0; i < 3; ++i)
      cfg->R_scene_device.row(i) =
          vec3(c, *a->get(static_cast<std::size_t>(i)), "mount.rotation[" + std::to_string(i) + "]").transpose();
    c.given("mount.rotation", *rows);
  }
  if (deg) {
    cfg->R_scene_device = rotation_zyx_deg(vec3(c, *deg, "mount.rotation_deg"));
    c.given("mount.rotation_deg", *deg);
    c.rename["mount.rotation"] = "mount.rotation_deg";
  }
  opt(c, *t, "mount", "translation_m", &cfg->t_scene_device_m);
  rt::ControllerConfig cc;
  cc.R_scene_device = cfg->R_scene_device;
  cc.t_scene_device_m = cfg->t_scene_device_m;
  try {
    cc.validate(0);
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, table_line(t));
  }
}

// ---- [safety], [safety.passivity]
void parse_safety(Ctx& c, const toml::table& root, rt::DeviceKind kind, rt::SafetyConfig* s) {
  // The validator names the other side of the box without its "safety." prefix.
  c.rename.insert({{"workspace_min_m", "safety.workspace_min_m"}, {"workspace_max_m", "safety.workspace_max_m"}});
  const rt::WorkspaceBox box = rt::default_workspace_box(kind);
  s->workspace_min_m = box.min_m;
  s->workspace_max_m = box.max_m;
  const toml::table* t = opt_table(c, root, "", "safety");
  if (t) {
    const std::string n = "safety";
    reject_unknown(c, *t, n,
                   {"max_force_N", "max_motor_torque_Nm", "max_torque_rate_Nm_per_s", "workspace_min_m",
                    "workspace_max_m", "rig_timeout_ticks", "passivity"});
    opt(c, *t, n, "max_force_N", &s->max_force_N);
    opt(c, *t, n, "max_motor_torque_Nm", &s->max_motor_torque_Nm);
    opt(c, *t, n, "max_torque_rate_Nm_per_s", &s->max_torque_rate_Nm_per_s);
    opt(c, *t, n, "workspace_min_m", &s->workspace_min_m);
    opt(c, *t, n, "workspace_max_m", &s->workspace_max_m);
    opt_int(c, *t, n, "rig_timeout_ticks", &s->rig_timeout_ticks);
    if (const toml::table* p = opt_table(c, *t, n, "passivity")) {
      const std::string pn = "safety.passivity";
      reject_unknown(c, *p, pn, {"enabled", "max_damping_Ns_per_m", "min_speed_m_s", "device_friction_N"});
      opt(c, *p, pn, "enabled", &s->passivity.enabled);
      opt(c, *p, pn, "max_damping_Ns_per_m", &s->passivity.max_damping_Ns_per_m);
      opt(c, *p, pn, "min_speed_m_s", &s->passivity.min_speed_m_s);
      opt(c, *p, pn, "device_friction_N", &s->passivity.device_friction_N);
    }
  }
  try {
    s->validate();
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, table_line(t));
  }
}

// ---- [contact]
void parse_contact(Ctx& c, const toml::table& root, rt::ContactConfig* k) {
  const toml::table* t = opt_table(c, root, "", "contact");
  if (t) {
    const std::string n = "contact";
    reject_unknown(c, *t, n,
                   {"law", "mu", "sticky_mu", "max_points", "max_iterations", "regularization", "face_compliance",
                    "footprint_samples", "entry_ticks", "budget_us"});
    if (const toml::node* l = t->get("law")) {
      const int i = choice(c, *l, "contact.law", {"sticky", "frictionless", "coulomb"});
      k->law = i == 0 ? rt::ContactLaw::kSticky : i == 1 ? rt::ContactLaw::kFrictionless : rt::ContactLaw::kCoulomb;
      c.given("contact.law", *l);
    }
    opt(c, *t, n, "mu", &k->mu);
    opt(c, *t, n, "sticky_mu", &k->sticky_mu);
    opt_int(c, *t, n, "max_points", &k->max_points);
    opt_int(c, *t, n, "max_iterations", &k->max_iterations);
    opt(c, *t, n, "regularization", &k->regularization);
    opt(c, *t, n, "face_compliance", &k->face_compliance);
    opt(c, *t, n, "footprint_samples", &k->footprint_samples);
    opt_int(c, *t, n, "entry_ticks", &k->entry_ticks);
    opt(c, *t, n, "budget_us", &k->budget_us);
  }
  try {
    k->validate();
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, table_line(t));
  }
}

// ---- [rig], [rig.sim], [[rig.sim.hand]], rig.sim.enable
// [rig.can]: the bus, the drives (one per joint; gear ratio and direction are the device's transmission), the
// heartbeats, the drives' own reactions. Times in ms in the file.
void parse_rig_can(Ctx& c, const toml::table& t, const RigConfig& rig, can::CanRigConfig* out) {
  const std::string n = "rig.can";
  reject_unknown(c, t, n,
                 {"interface",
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
                  "fd",
                  "send_busy_fault_streak",
                  "max_frames_per_read",
                  "velocity_filter_hz"});
  can::CanRigConfig& cc = *out;
  can::MasterConfig& m = cc.master;
  if (const toml::node* v = t.get("interface")) {
    cc.interface = string(c, *v, n + ".interface");
    c.given(n + ".interface", *v);
  }
  opt_int(c, t, n, "master_node_id", &m.master_node_id);
  const toml::node* ids = t.get("node_ids");
  if (!ids)
    c.fail(t, n + ".node_ids", "missing (expected the drives' CANopen node ids, one per joint, e.g. [1, 2, 3])");
  const toml::array* ida = ids->as_array();
  if (!ida || ida->size() != static_cast<std::size_t>(rt::kJoints))
    c.fail(*ids, n + ".node_ids", "expected an array of " + std::to_string(rt::kJoints) + " node ids (one per joint)");
  c.given(n + ".node_ids", *ids);
  const Vec3 cpr = [&] {
    Vec3 v = Vec3::Constant(-1);
    opt(c, t, n, "counts_per_motor_rev", &v);
    if (!t.get("counts_per_motor_rev"))
      c.fail(t, n + ".counts_per_motor_rev", "missing (encoder counts per motor revolution, per joint)");
    return v;
  }();
  Vec3 offset = Vec3::Zero(), rated = Vec3::Constant(-1), maxpm = Vec3::Constant(1000);
  opt(c, t, n, "offset_rad", &offset);
  opt(c, t, n, "rated_torque_mNm", &rated);
  if (!t.get("rated_torque_mNm")) c.fail(t, n + ".rated_torque_mNm", "missing (the drives' 0x6076, per joint)");
  opt(c, t, n, "max_torque_per_mille", &maxpm);
  m.drives.clear();
  for (int j = 0; j < rt::kJoints; ++j) {
    const std::string idx = "[" + std::to_string(j) + "]";
    can::DriveConfig d;
    d.node_id =
        static_cast<std::uint8_t>(integer(c, *ida->get(static_cast<std::size_t>(j)), n + ".node_ids" + idx, 1, 127));
    d.scaling.counts_per_motor_rev = cpr(j);
    d.scaling.gear_ratio = rig.device.transmission.gear_ratio(j);
    d.scaling.direction = rig.device.transmission.direction(j) < 0 ? -1 : 1;
    d.scaling.offset_rad = offset(j);
    if (!(rated(j) >= 1 && rated(j) <= 4294967295.0 && rated(j) == std::floor(rated(j))))
      c.fail(*t.get("rated_torque_mNm"), n + ".rated_torque_mNm" + idx,
             "got " + std::to_string(rated(j)) + " (expected a whole number of mN m >= 1: 0x6076 is a u32)");
    d.scaling.rated_torque_Nm = rated(j) / 1000.0;
    if (maxpm(j) != std::floor(maxpm(j)))
      c.fail(*t.get("max_torque_per_mille"), n + ".max_torque_per_mille" + idx, "must be whole per mille");
    d.scaling.max_torque_per_mille = static_cast<std::int32_t>(maxpm(j));
    m.drives.push_back(d);
    c.rename[n + ".drives[" + std::to_string(j) + "].node_id"] = n + ".node_ids" + idx;
    c.given(n + ".node_ids" + idx, *ids);
  }
  auto ms = [&](const char* key, std::int64_t* us) {
    std::int64_t v = *us / 1000;
    opt_int(c, t, n, key, &v);
    *us = v * 1000;
  };
  ms("master_heartbeat_period_ms", &m.master_heartbeat_period_us);
  ms("master_heartbeat_timeout_ms", &m.master_heartbeat_timeout_us);
  ms("drive_heartbeat_period_ms", &m.drive_heartbeat_period_us);
  ms("drive_heartbeat_timeout_ms", &m.drive_heartbeat_timeout_us);
  ms("sdo_timeout_ms", &m.sdo_timeout_us);
  ms("boot_timeout_ms", &m.boot_timeout_us);
  ms("start_timeout_ms", &m.start_timeout_us);
  ms("enable_timeout_ms", &m.enable_timeout_us);
  for (const char* k : {"master_heartbeat_period", "master_heartbeat_timeout", "drive_heartbeat_period",
                        "drive_heartbeat_timeout", "sdo_timeout", "boot_timeout", "start_timeout", "enable_timeout"})
    c.rename[n + "." + k + "_us"] = n + "." + k + "_ms";
  opt_int(c, t, n, "pdo_timeout_cycles", &m.pdo_timeout_cycles);
  opt_int(c, t, n, "abort_connection_option", &m.abort_connection_option);
  opt_int(c, t, n, "quick_stop_option", &m.quick_stop_option);
  opt_int(c, t, n, "fault_reaction_option", &m.fault_reaction_option);
  opt(c, t, n, "velocity_pdo", &m.velocity_pdo);
  opt(c, t, n, "torque_actual_pdo", &m.torque_actual_mapped);
  c.rename[n + ".torque_actual_mapped"] = n + ".torque_actual_pdo";
  opt_int(c, t, n, "deadman_drive", &m.deadman_drive);
  opt_int(c, t, n, "deadman_statusword_bit", &m.deadman_statusword_bit);
  if (const toml::node* v = t.get("bus_off_recovery")) {
    m.bus_off_recovery = choice(c, *v, n + ".bus_off_recovery", {"latch", "restart"}) == 0
                             ? can::BusOffRecovery::kLatch
                             : can::BusOffRecovery::kRestart;
    c.given(n + ".bus_off_recovery", *v);
  }
  opt_int(c, t, n, "bitrate", &m.bitrate);
  opt(c, t, n, "fd", &cc.fd);
  opt_int(c, t, n, "send_busy_fault_streak", &cc.send_busy_fault_streak);
  opt_int(c, t, n, "max_frames_per_read", &cc.max_frames_per_read);
  opt(c, t, n, "velocity_filter_hz", &cc.velocity_filter_hz);
  // One SYNC per tick.
  const double period_us = 1e6 / rig.realtime.rate_hz;
  if (std::fabs(period_us - std::round(period_us)) > 1e-6) {
    const auto l = c.line_of.find("realtime.rate_hz");
    throw ConfigError(c.at(l != c.line_of.end() ? l->second : Ctx::line(t)) +
                      ": realtime.rate_hz: the loop period 1e6 / rate_hz = " + std::to_string(period_us) +
                      " us is not a whole number of us (with rig.kind = \"can\" the SYNC period is the loop period)");
  }
  m.sync_period_us = static_cast<std::int64_t>(std::llround(period_us));
  c.rename[n + ".sync_period_us"] = "realtime.rate_hz";
  try {
    cc.validate();
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, Ctx::line(t));
  }
}

void parse_rig(Ctx& c, const toml::table& root, const rt::Device& device, RigConfig* cfg) {
  cfg->sim = drivers::default_sim_config(device.kind());
  c.rename.insert({{"sim.q0", "rig.sim.q0_rad"}, {"sim.qd0", "rig.sim.qd0_rad_s"}});
  for (const char* f : {"joint_inertia_kg_m2", "handle_mass_kg", "viscous_damping_Nms", "coulomb_friction_Nm",
                        "breakaway_friction_Nm", "gravity_m_s2", "encoder_counts_per_rev", "velocity_filter_hz",
                        "motor_torque_limit_Nm", "physics_rate_hz", "hand_stiffness_N_m", "hand_damping_Ns_m"})
    c.rename[std::string("sim.") + f] = std::string("rig.sim.") + f;
  const toml::table* t = opt_table(c, root, "", "rig");
  if (!t) {
    cfg->rig_kind = "sim";
  } else {
    reject_unknown(c, *t, "rig", {"kind", "sim", "can"});
    if (const toml::node* k = t->get("kind")) {
      cfg->rig_kind = choice(c, *k, "rig.kind", {"sim", "can"}) == 0 ? "sim" : "can";
      c.given("rig.kind", *k);
    }
    const toml::table* ct = opt_table(c, *t, "rig", "can");
    if (cfg->rig_kind == "can" && !ct)
      c.fail(*t, "rig.can", "rig.kind = \"can\" needs a [rig.can] table (interface, node_ids, ...: docs/config.md)");
    if (cfg->rig_kind == "can") parse_rig_can(c, *ct, *cfg, &cfg->can);
  }
  const toml::table* s = t ? opt_table(c, *t, "rig", "sim") : nullptr;
  if (s) {
    const std::string n = "rig.sim";
    reject_unknown(
        c, *s, n,
        {"joint_inertia_kg_m2", "handle_mass_kg", "viscous_damping_Nms", "coulomb_friction_Nm", "breakaway_friction_Nm",
         "gravity_m_s2", "q0_rad", "qd0_rad_s", "encoder_counts_per_rev", "velocity_filter_hz", "motor_torque_limit_Nm",
         "physics_rate_hz", "hand_stiffness_N_m", "hand_damping_Ns_m", "hand", "enable"});
    drivers::SimRigConfig& sc = cfg->sim;
    opt(c, *s, n, "joint_inertia_kg_m2", &sc.joint_inertia_kg_m2);
    opt(c, *s, n, "handle_mass_kg", &sc.handle_mass_kg);
    opt(c, *s, n, "viscous_damping_Nms", &sc.viscous_damping_Nms);
    opt(c, *s, n, "coulomb_friction_Nm", &sc.coulomb_friction_Nm);
    opt(c, *s, n, "breakaway_friction_Nm", &sc.breakaway_friction_Nm);
    opt(c, *s, n, "gravity_m_s2", &sc.gravity_m_s2);
    opt(c, *s, n, "q0_rad", &sc.q0);
    opt(c, *s, n, "qd0_rad_s", &sc.qd0);
    opt(c, *s, n, "encoder_counts_per_rev", &sc.encoder_counts_per_rev);
    opt(c, *s, n, "velocity_filter_hz", &sc.velocity_filter_hz);
    opt(c, *s, n, "motor_torque_limit_Nm", &sc.motor_torque_limit_Nm);
    opt(c, *s, n, "physics_rate_hz", &sc.physics_rate_hz);
    opt(c, *s, n, "hand_stiffness_N_m", &sc.hand_stiffness_N_m);
    opt(c, *s, n, "hand_damping_Ns_m", &sc.hand_damping_Ns_m);

    if (const toml::node* h = s->get("hand")) {
      const toml::array* a = h->as_array();
      if (!a || !a->is_array_of_tables())
        c.fail(*h, "rig.sim.hand", "expected an array of tables ([[rig.sim.hand]] with t_s and x_m)");
      for (std::size_t k = 0; k < a->size(); ++k) {
        const toml::table& w = *a->get(k)->as_table();
        const std::string wn = "rig.sim.hand[" + std::to_string(k) + "]";
        reject_unknown(c, w, "rig.sim.hand", {"t_s", "x_m"});
        const toml::node* ts = w.get("t_s");
        const toml::node* xm = w.get("x_m");
        if (!ts || !xm) c.fail(w, wn, std::string("needs ") + (ts ? "x_m" : "t_s") + " (expected t_s and x_m)");
        drivers::HandWaypoint wp;
        wp.t_s = number(c, *ts, wn + ".t_s");
        wp.x_device_m = vec3(c, *xm, wn + ".x_m");
        const std::string vn = "sim.hand_waypoints[" + std::to_string(k) + "]";
        c.rename[vn + ".t_s"] = wn + ".t_s";
        c.rename[vn + ".x_device_m"] = wn + ".x_m";
        c.given(wn + ".t_s", *ts);
        c.given(wn + ".x_m", *xm);
        sc.hand_waypoints.push_back(wp);
      }
    }
    if (const toml::node* e = s->get("enable")) {
      const toml::array* a = e->as_array();
      if (!a) c.fail(*e, "rig.sim.enable", std::string("got ") + type_name(*e) + " (expected [[t0, t1], ...] in s)");
      sc.enable_held.clear();
      for (std::size_t k = 0; k < a->size(); ++k) {
        const toml::node& iv = *a->get(k);
        const std::string in = "rig.sim.enable[" + std::to_string(k) + "]";
        const toml::array* p = iv.as_array();
        if (!p || p->empty() || p->size() > 2)
          c.fail(iv, in, "expected [t0, t1] or [t0] (seconds after start; t1 = inf or omitted: held from t0 on)");
        drivers::TimeInterval ti;
        ti.begin_s = number(c, *p->get(0), in + "[0]");
        if (p->size() == 2) {
          const toml::node& end = *p->get(1);
          if (end.is_string() && end.as_string()->get() == "inf") {
            ti.end_s = std::numeric_limits<double>::infinity();
          } else if (end.is_string()) {
            c.fail(end, in + "[1]", "got \"" + end.as_string()->get() + "\" (expected a number or \"inf\")");
          } else {
            ti.end_s = number(c, end, in + "[1]", /*allow_inf=*/true);
          }
        }
        if (!(ti.end_s > ti.begin_s))
          c.fail(iv, in,
                 "t1 = " + std::to_string(ti.end_s) + " is not after t0 = " + std::to_string(ti.begin_s) +
                     " (expected t1 > t0)");
        c.given(in, iv);
        sc.enable_held.push_back(ti);
      }
    }
  }
  try {
    const drivers::SimRig check(device, cfg->sim);
  } catch (const std::invalid_argument& e) {
    c.rethrow(e, table_line(s));
  }
}

// ---- [telemetry]
void parse_telemetry(Ctx& c, const toml::table& root, rt::TelemetryConfig* tc) {
  const toml::table* t = opt_table(c, root, "", "telemetry");
  if (!t) return;
  reject_unknown(c, *t, "telemetry", {"name", "capacity"});
  if (const toml::node* n = t->get("name")) {
    tc->name = string(c, *n, "telemetry.name");
    if (tc->name.size() < 2 || tc->name.size() > 255 || tc->name[0] != '/' ||
        tc->name.find('/', 1) != std::string::npos)
      c.fail(*n, "telemetry.name",
             "got \"" + tc->name + "\" (expected a POSIX shm name: '/' then 1..254 characters without '/')");
  }
  if (const toml::node* n = t->get("capacity")) {
    constexpr std::int64_t kMax = std::int64_t{1} << 24;
    const std::int64_t v = integer(c, *n, "telemetry.capacity", 1, kMax);
    if ((v & (v - 1)) != 0)
      c.fail(*n, "telemetry.capacity",
             "got " + std::to_string(v) + " (expected a power of two, 1.." + std::to_string(kMax) + ")");
    tc->capacity = static_cast<std::uint64_t>(v);
  }
}

// ---- [[tool]] of a scene file
ToolConfig parse_tool(const Ctx& c, const toml::table& t, std::size_t index) {
  const std::string tn = "tool[" + std::to_string(index) + "]";
  reject_unknown(c, t, "tool", {"name", "shape", "radius_m", "length_m", "axis", "mount", "offset_m", "tip_m"});
  ToolConfig tool;
  const toml::node* name = t.get("name");
  if (!name) c.fail(t, tn, "needs 'name' (expected a name such as \"probe\")");
  tool.name = string(c, *name, tn + ".name");
  if (tool.name.empty()) c.fail(*name, tn + ".name", "is empty (expected a name such as \"probe\")");
  const std::string& k = tn;

  if (const toml::node* s = t.get("shape"))
    tool.spec.shape =
        choice(c, *s, k + ".shape", {"sphere", "capsule"}) == 0 ? rt::ToolShape::kSphere : rt::ToolShape::kCapsule;
  const bool capsule = tool.spec.shape == rt::ToolShape::kCapsule;

  const toml::node* r = t.get("radius_m");
  if (!r) c.fail(t, k, "needs 'radius_m' (expected the tool radius in m, e.g. 0.005)");
  tool.spec.radius_m = number(c, *r, k + ".radius_m");
  // An upper bound catches a radius written in mm.
  if (!(tool.spec.radius_m > 0 && tool.spec.radius_m <= 0.1))
    c.fail(*r, k + ".radius_m", "got " + std::to_string(tool.spec.radius_m) + " (expected 0 < radius_m <= 0.1 m)");

  const toml::node* len = t.get("length_m");
  const toml::node* axis = t.get("axis");
  if (!capsule && (len || axis))
    c.fail(len ? *len : *axis, k + (len ? ".length_m" : ".axis"), "only for shape = \"capsule\" (this is a sphere)");
  if (capsule) {
    if (!len) c.fail(t, k, "needs 'length_m' (expected the capsule's shaft length in m)");
    tool.spec.length_m = number(c, *len, k + ".length_m");
    if (!(tool.spec.length_m > 0 && tool.spec.length_m <= 0.5))
      c.fail(*len, k + ".length_m", "got " + std::to_string(tool.spec.length_m) + " (expected 0 < length_m <= 0.5 m)");
    if (axis) {
      const Vec3 a = vec3(c, *axis, k + ".axis");
      if (!(a.norm() > 1e-9)) c.fail(*axis, k + ".axis", "is zero (expected a direction, from the tip up the shaft)");
      tool.spec.axis = a.normalized();
    }
  }

  int mount = 0;
  if (const toml::node* m = t.get("mount")) mount = choice(c, *m, k + ".mount", {"device", "fixed"});
  const toml::node* offset = t.get("offset_m");
  const toml::node* tip = t.get("tip_m");
  if (mount == 0) {
    tool.mount.kind = rt::ToolMount::Kind::kDevice;
    if (tip) c.fail(*tip, k + ".tip_m", "only for mount = \"fixed\" (expected offset_m, device frame)");
    if (offset) tool.mount.offset_device_m = vec3(c, *offset, k + ".offset_m");
  } else {
    tool.mount.kind = rt::ToolMount::Kind::kFixed;
    if (offset) c.fail(*offset, k + ".offset_m", "only for mount = \"device\" (expected tip_m, scene frame)");
    if (!tip) c.fail(t, k, "needs 'tip_m' for mount = \"fixed\" (expected the tip position in m, scene frame)");
    tool.mount.tip_scene_m = vec3(c, *tip, k + ".tip_m");
  }
  return tool;
}

}  // namespace

RigConfig parse_rig_config(const std::string& text, const std::filesystem::path& path) {
  Ctx c{path.string(), {}, {}};
  const toml::table root = parse_toml(text, path);
  reject_unknown(c, root, "", {"name", "realtime", "device", "mount", "safety", "contact", "rig", "telemetry"});
  RigConfig cfg;
  cfg.path = path;
  cfg.name = root.get("name") ? string(c, *root.get("name"), "name") : path.stem().string();
  parse_realtime(c, root, &cfg.realtime);
  const std::unique_ptr<rt::Device> device = parse_device(c, root, &cfg.device);
  parse_mount(c, root, &cfg);
  parse_safety(c, root, cfg.device.kind, &cfg.safety);
  parse_contact(c, root, &cfg.contact);
  parse_rig(c, root, *device, &cfg);
  parse_telemetry(c, root, &cfg.telemetry);
  return cfg;
}

RigConfig load_rig_config(const std::filesystem::path& path) {
  return parse_rig_config(read_file(path, "rig file"), path);
}

SceneTools parse_scene_tools(const std::string& text, const std::filesystem::path& scene_path) {
  const Ctx c{scene_path.string(), {}, {}};
  const toml::table root = parse_toml(text, scene_path);
  SceneTools out;
  out.scene_path = scene_path;
  const toml::node* n = root.get("tool");
  if (!n)
    throw ConfigError(c.file + ": tool: the scene has no [[tool]] table (expected 1.." + std::to_string(rt::kMaxTools) +
                      " tools for tensorhapd, docs/config.md)");
  const toml::array* a = n->as_array();
  if (!a || !a->is_array_of_tables() || a->empty())
    c.fail(*n, "tool", std::string("got ") + type_name(*n) + " (expected [[tool]] tables)");
  if (a->size() > static_cast<std::size_t>(rt::kMaxTools))
    c.fail(*a->get(rt::kMaxTools), "tool",
           "more than " + std::to_string(rt::kMaxTools) + " tools (expected 1.." + std::to_string(rt::kMaxTools) + ")");
  for (std::size_t i = 0; i < a->size(); ++i) {
    const toml::table& t = *a->get(i)->as_table();
    ToolConfig tool = parse_tool(c, t, i);
    for (const ToolConfig& prev : out.tools)
      if (prev.name == tool.name)
        c.fail(*t.get("name"), "tool[" + std::to_string(i) + "].name",
               "\"" + tool.name + "\" is used twice (expected unique tool names)");
    out.tools.push_back(std::move(tool));
  }
  return out;
}

SceneTools load_scene_tools(const std::filesystem::path& scene_path) {
  return parse_scene_tools(read_file(scene_path, "scene file"), scene_path);
}

rt::ControllerConfig controller_config(const RigConfig& rig, const SceneTools& tools) {
  rt::ControllerConfig cc;
  cc.R_scene_device = rig.R_scene_device;
  cc.t_scene_device_m = rig.t_scene_device_m;
  if (tools.tools.size() > static_cast<std::size_t>(rt::kMaxTools))
    throw ConfigError(tools.scene_path.string() + ": tool: more than " + std::to_string(rt::kMaxTools) + " tools");
  for (std::size_t i = 0; i < tools.tools.size(); ++i) cc.mounts[i] = tools.tools[i].mount;
  try {
    cc.validate(static_cast<int>(tools.tools.size()));
  } catch (const std::invalid_argument& e) {
    throw ConfigError(rig.path.string() + ": " + e.what());
  }
  return cc;
}

std::vector<rt::ToolSpec> tool_specs(const SceneTools& tools, const RigConfig& rig) {
  std::vector<rt::ToolSpec> specs;
  for (const ToolConfig& t : tools.tools) {
    specs.push_back(t.spec);
    // A tool on the handle is coupled to it through the device's stiffest stable spring; a fixed tool is where it is.
    if (t.mount.kind == rt::ToolMount::Kind::kDevice) specs.back().coupling_N_per_m = rig.device.max_stiffness_N_per_m;
  }
  return specs;
}

}  // namespace tensorhap::daemon
