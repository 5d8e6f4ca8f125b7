// hil_can_replay: checks a candump recording of a whole-loop HIL run against the in-process computation.
//
// The recording holds what the drives sent (boot-ups, SDO responses, TPDO feedback, heartbeats) and what the master
// sent (NMT, SDO requests, RPDO1 torque commands, SYNC). This program rebuilds tensorhapd's pipeline exactly as the
// daemon does (the same rig file, scene tools, bank, controller and CanRig), but over a transport that plays the
// drives' recorded frames back in their recorded order, then runs:
//   1. the start-up, fed with the recorded frames, until the master is running;
//   2. one controller step per recorded SYNC, at the tick's deadline, with exactly the drives' frames that were on
//      the bus before that tick's first command frame;
// and compares every RPDO1 the replayed master sends with the one on the bus: the controlword exactly, the target
// torque (per mille of rated torque) within `--tolerance` (default 1, the quantization step). The drives' side is
// not modelled at all: whatever they answered is taken from the recording, so this checks that the commands on the
// wire are what the in-process controller computes from the feedback on the wire.
//
// A tick's deadline is not on the bus: it is rebuilt tick by tick from when the previous tick ended and when this
// one sent its first command (the loop skips whole periods when it wakes more than a period late); where that is
// ambiguous by a period the tick is tried both ways, and how often that was needed is reported. The controller's dt
// enters only its safety filters (slew and passivity limits), so a wrong reconstruction shows only where those bind.
//
//   hil_can_replay --config hil.toml --scene liver.toml --bank liver.bank --log bus.log [--csv replay.csv]
//                  [--tolerance 1]
// Exit 0 when every compared command matched; 1 on a mismatch or unusable recording (one line saying why).
#include <time.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "tensorhap/bank/bank.h"
#include "tensorhap/can/can_rig.h"
#include "tensorhap/canopen/object_dictionary.h"
#include "tensorhap/canopen/pdo.h"
#include "tensorhap/rt/controller.h"
#include "tensorhapd/config.h"

namespace fs = std::filesystem;
using namespace tensorhap;
namespace cob = canopen::cob;

namespace {

std::int64_t monotonic_ns() noexcept {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

struct Recorded {
  std::int64_t t_us;
  canopen::CanFrame frame;
  std::size_t line;
};

// candump -L lines: "(1734567890.123456) vcan0 181#0F00000000000000". Error frames (CAN_ERR_FLAG, 8 hex digits)
// and remote frames are reported: this replay covers runs without injected bus errors.
std::vector<Recorded> read_candump(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot open");
  std::vector<Recorded> out;
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    const auto where = [&] { return path.string() + ":" + std::to_string(n) + ": "; };
    long long sec = 0, usec = 0;
    char iface[32], body[64];
    if (std::sscanf(line.c_str(), "(%lld.%lld) %31s %63s", &sec, &usec, iface, body) != 4)
      throw std::runtime_error(where() + "not a candump -L line: " + line);
    const std::string b = body;
    const auto hash = b.find('#');
    if (hash == std::string::npos) throw std::runtime_error(where() + "no '#': " + line);
    if (hash != 3)
      throw std::runtime_error(where() + "not an 11-bit data frame (error or extended frame): " + line +
                               ": this replay covers runs without bus errors");
    Recorded r{};
    r.t_us = sec * 1'000'000 + usec;
    r.line = n;
    r.frame.id = static_cast<std::uint32_t>(std::stoul(b.substr(0, 3), nullptr, 16));
    const std::string data = b.substr(hash + 1);
    if (!data.empty() && data[0] == 'R') throw std::runtime_error(where() + "remote frame: " + line);
    if (data.size() % 2 != 0 || data.size() > 16) throw std::runtime_error(where() + "bad data: " + line);
    r.frame.len = static_cast<std::uint8_t>(data.size() / 2);
    for (std::size_t i = 0; i < r.frame.len; ++i)
      r.frame.data[i] = static_cast<std::uint8_t>(std::stoul(data.substr(2 * i, 2), nullptr, 16));
    out.push_back(r);
  }
  return out;
}

// The drives' frames, released in recorded order up to a mark; what the master sends is kept for comparison.
class ReplayTransport final : public can::Transport {
 public:
  can::TxResult send(const canopen::CanFrame& f) noexcept override {
    sent_.push_back(f);
    return can::TxResult::kSent;
  }
  bool receive(canopen::CanFrame* out) noexcept override {
    if (next_ >= queue_.size()) return false;
    *out = queue_[next_++];
    return true;
  }
  can::BusCondition bus() noexcept override { return can::BusCondition::kOk; }
  void wait(std::int64_t) override {}
  const char* name() const noexcept override { return "replay"; }

  void deliver(const canopen::CanFrame& f) { queue_.push_back(f); }
  std::size_t undelivered() const { return queue_.size() - next_; }
  std::vector<canopen::CanFrame> take_sent() { return std::exchange(sent_, {}); }
  /// Forgets what was delivered and not received, and what was sent (a tick tried again).
  void clear() {
    queue_.clear();
    next_ = 0;
    sent_.clear();
  }

 private:
  std::vector<canopen::CanFrame> queue_;
  std::size_t next_ = 0;
  std::vector<canopen::CanFrame> sent_;
};

// The rig the controller sees: the CanRig, with the commands optionally scaled (--scale-commands, a self-test: a
// replay of a wrong computation must fail).
class ScaledRig final : public rt::Rig {
 public:
  ScaledRig(can::CanRig& rig, double scale) : rig_(rig), scale_(scale) {}
  void start(std::int64_t t_ns) override { rig_.start(t_ns); }
  bool read(std::int64_t t_ns, rt::RigState* state) noexcept override { return rig_.read(t_ns, state); }
  bool write(std::int64_t t_ns, const rt::RigCommand& cmd) noexcept override {
    rt::RigCommand c = cmd;
    c.motor_torque *= scale_;
    return rig_.write(t_ns, c);
  }
  void stop() noexcept override { rig_.stop(); }
  const char* name() const noexcept override { return rig_.name(); }

 private:
  can::CanRig& rig_;
  double scale_;
};

int run(int argc, char** argv) {
  CLI::App app{"hil_can_replay: the bus's torque commands against the in-process computation from its feedback"};
  fs::path config_path, scene_path, bank_path, log_path, csv_path;
  int tolerance = 1;
  double scale = 1.0;
  app.add_option("--config", config_path, "the rig file the run used")->required();
  app.add_option("--scene", scene_path, "the scene")->required();
  app.add_option("--bank", bank_path, "the bank the run mapped")->required();
  app.add_option("--log", log_path, "candump -L recording")->required();
  app.add_option("--csv", csv_path, "per-command comparison (tick,node,controlword,wire,replay)");
  app.add_option("--tolerance", tolerance, "allowed |torque difference|, per mille of rated torque");
  app.add_option("--scale-commands", scale, "self-test: scale the replayed controller's torques (must then fail)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  // ---- tensorhapd's pipeline, as apps/tensorhapd/main.cc builds it.
  const daemon::RigConfig cfg = daemon::load_rig_config(config_path);
  if (cfg.rig_kind != "can") throw std::runtime_error(config_path.string() + ": rig.kind is not \"can\"");
  const daemon::SceneTools scene_tools = daemon::load_scene_tools(scene_path);
  const bank::Bank bank = bank::Bank::open(bank_path, /*populate=*/false);
  const rt::ContactModel model(bank);
  const std::vector<rt::ToolSpec> specs = daemon::tool_specs(scene_tools, cfg);
  const rt::ControllerConfig cc = daemon::controller_config(cfg, scene_tools);
  const rt::ContactSolver solver(model, cfg.contact, specs);
  const std::unique_ptr<rt::Device> device = rt::make_device(cfg.device);
  auto transport_owner = std::make_unique<ReplayTransport>();
  ReplayTransport& bus = *transport_owner;
  can::CanRig rig(cfg.can, std::move(transport_owner));
  ScaledRig seen(rig, scale);
  const rt::Controller controller(*device, seen, solver, cc, &monotonic_ns);
  auto state = std::make_unique<rt::ControllerState>(model, cfg.safety);

  // ---- Who sent what: the master's frames are NMT, SYNC, RPDOs, SDO requests and its own heartbeat; of the rest,
  // the master's socket only receives what its kernel filters pass (make_socketcan_transport).
  const can::MasterConfig& mc = cfg.can.master;
  const std::uint32_t master_hb = cob::heartbeat(mc.master_node_id);
  std::vector<std::uint32_t> listened;
  std::vector<canopen::PdoCodec> codecs;
  for (const can::DriveConfig& d : mc.drives) {
    for (std::uint32_t id : {cob::tpdo(1, d.node_id), cob::tpdo(2, d.node_id), cob::emcy(d.node_id),
                             cob::sdo_tx(d.node_id), cob::heartbeat(d.node_id)})
      listened.push_back(id);
    codecs.emplace_back(canopen::PdoCodecConfig{d.node_id, mc.torque_actual_mapped});
  }
  // Only this network's objects: a frame on another node's RPDO id (cangen's 0x456 is RPDO3 of node 0x56) is
  // neither the master's nor for it.
  auto is_master = [&](std::uint32_t id) {
    if (id == cob::kNmtId || id == cob::kSyncId || id == master_hb) return true;
    for (const can::DriveConfig& d : mc.drives)
      if (id == cob::rpdo(1, d.node_id) || id == cob::rpdo(2, d.node_id) || id == cob::rpdo(3, d.node_id) ||
          id == cob::rpdo(4, d.node_id) || id == cob::sdo_rx(d.node_id))
        return true;
    return false;
  };
  auto rpdo1_drive = [&](std::uint32_t id) -> int {
    for (std::size_t i = 0; i < mc.drives.size(); ++i)
      if (id == cob::rpdo(1, mc.drives[i].node_id)) return static_cast<int>(i);
    return -1;
  };

  const std::vector<Recorded> log = read_candump(log_path);
  auto first_nmt = std::find_if(log.begin(), log.end(), [](const Recorded& r) { return r.frame.id == cob::kNmtId; });
  if (first_nmt == log.end()) throw std::runtime_error(log_path.string() + ": no NMT frame: the master never started");
  std::size_t i = static_cast<std::size_t>(first_nmt - log.begin());

  // ---- 1. The start-up, fed frame by frame.
  rig.begin_startup(log[i].t_us);
  can::MasterPhase phase = rig.master().phase();
  std::size_t startup_master_frames = 0;
  for (++i; i < log.size() && phase != can::MasterPhase::kRunning; ++i) {
    const Recorded& r = log[i];
    if (is_master(r.frame.id))
      ++startup_master_frames;
    else if (std::find(listened.begin(), listened.end(), r.frame.id) != listened.end())
      bus.deliver(r.frame);
    phase = rig.startup_step(r.t_us);
    if (phase == can::MasterPhase::kFailed)
      throw std::runtime_error(log_path.string() + ":" + std::to_string(r.line) +
                               ": the replayed start-up failed: " + rig.master().error());
  }
  if (phase != can::MasterPhase::kRunning)
    throw std::runtime_error(log_path.string() + ": the replayed start-up never reached running");
  (void)bus.take_sent();
  std::printf("replay: start-up reached running at %s:%zu after %zu master frames\n", log_path.c_str(), log[i - 1].line,
              startup_master_frames);

  // ---- 2. The loop: group the rest into ticks, each ending with its SYNC. The daemon's stop() (controlword 0 to
  // every drive, a SYNC, NMT pre-operational) ends the comparison; so does a recording that stops mid-tick.
  struct Tick {
    std::size_t first;              // index of the tick's first master frame
    std::size_t sync;               // index of its SYNC
    std::vector<std::size_t> rpdo;  // per drive: index of its RPDO1, or npos
  };
  std::vector<Tick> ticks;
  {
    Tick t{std::string::npos, 0, std::vector<std::size_t>(mc.drives.size(), std::string::npos)};
    for (std::size_t k = i; k < log.size(); ++k) {
      const std::uint32_t id = log[k].frame.id;
      if (id == cob::kNmtId) break;  // stop(): NMT pre-operational
      if (!is_master(id) || id == master_hb) continue;
      if (t.first == std::string::npos) t.first = k;
      const int d = rpdo1_drive(id);
      if (d >= 0) t.rpdo[static_cast<std::size_t>(d)] = k;
      if (id == cob::kSyncId) {
        t.sync = k;
        ticks.push_back(t);
        t = Tick{std::string::npos, 0, std::vector<std::size_t>(mc.drives.size(), std::string::npos)};
      }
    }
  }
  // The stop() group: every controlword 0 (disable voltage), sent after the loop's last tick.
  if (!ticks.empty()) {
    bool all_zero = true;
    for (std::size_t d = 0; d < mc.drives.size(); ++d) {
      const std::size_t k = ticks.back().rpdo[d];
      canopen::DriveCommand c{};
      all_zero = all_zero && k != std::string::npos &&
                 codecs[d].decode_command(log[k].frame, c) == canopen::PdoResult::kRpdo1 && c.controlword == 0;
    }
    if (all_zero) ticks.pop_back();
  }
  if (ticks.size() < 10)
    throw std::runtime_error(log_path.string() + ": only " + std::to_string(ticks.size()) +
                             " loop ticks recorded after the start-up");

  const std::int64_t period_us = mc.sync_period_us;
  const std::int64_t t0_us = log[ticks.front().sync].t_us;
  std::ofstream csv;
  if (!csv_path.empty()) {
    csv.open(csv_path);
    csv << "tick,k,t_s,node,controlword_wire,controlword_replay,torque_wire,torque_replay,held_back,x_m,y_m,z_m\n";
  }
  std::size_t compared = 0, cw_mismatch = 0, torque_mismatch = 0, missing = 0, nonzero = 0;
  std::size_t late_ticks = 0, late_frames = 0;
  std::int64_t late_max_us = 0;
  int max_diff = 0;
  // The ticks' deadlines, one tick after the other as the loop makes them: tick n wakes no earlier than its
  // natural deadline d(n-1) + T and than the end of tick n-1 (its SYNC), and no later than its first command; the
  // loop skips m whole periods when it wakes m or more periods after the natural deadline. The estimate takes the
  // latest of the three bounds; a wake near a period boundary after a stall stays ambiguous by one period, so a
  // tick that does not reproduce the wire is also tried one period either side (counted and reported).
  std::int64_t deadline_us = log[ticks.front().first].t_us;
  std::size_t skipped = 0, dt_corrected = 0;
  std::vector<std::int64_t> lateness_us;
  std::size_t fed = i;
  std::vector<std::size_t> pending;  // the drives' frames on the bus before this tick's commands, not yet delivered
  std::string first_problem;

  // One tick under one hypothesis: the first `take` pending frames were in the socket when read() drained it.
  struct Outcome {
    std::vector<canopen::DriveCommand> cmd;
    std::vector<bool> have;
    bool matches = false;
    int max_diff = 0;
  };
  auto try_tick = [&](const Tick& t, std::int64_t t_ns, std::size_t take) {
    for (std::size_t m = 0; m < take; ++m) bus.deliver(log[pending[m]].frame);
    controller.step(t_ns, false, state.get());
    const std::vector<canopen::CanFrame> sent = bus.take_sent();
    Outcome o{std::vector<canopen::DriveCommand>(mc.drives.size()), std::vector<bool>(mc.drives.size()), true, 0};
    for (std::size_t d = 0; d < mc.drives.size(); ++d) {
      const auto mine = std::find_if(sent.begin(), sent.end(), [&](const canopen::CanFrame& f) {
        return f.id == cob::rpdo(1, mc.drives[d].node_id);
      });
      o.have[d] = mine != sent.end() && t.rpdo[d] != std::string::npos;
      if (!o.have[d]) {
        o.matches = false;
        continue;
      }
      canopen::DriveCommand wire{};
      codecs[d].decode_command(log[t.rpdo[d]].frame, wire);
      codecs[d].decode_command(*mine, o.cmd[d]);
      const int diff = std::abs(int{wire.target_torque_per_mille} - int{o.cmd[d].target_torque_per_mille});
      o.max_diff = std::max(o.max_diff, diff);
      if (wire.controlword != o.cmd[d].controlword || diff > tolerance) o.matches = false;
    }
    return o;
  };

  for (std::size_t n = 0; n < ticks.size(); ++n) {
    const Tick& t = ticks[n];
    for (; fed < t.first; ++fed)
      if (!is_master(log[fed].frame.id) &&
          std::find(listened.begin(), listened.end(), log[fed].frame.id) != listened.end())
        pending.push_back(fed);
    std::int64_t m = 0;  // whole periods skipped before this tick, estimated
    if (n > 0) {
      const std::int64_t natural = deadline_us + period_us;
      const std::int64_t wake = std::max({natural, log[ticks[n - 1].sync].t_us, log[t.first].t_us});
      m = (wake - natural) / period_us;
    }

    // read() drains what is in the socket when the tick starts; a frame that arrived while the tick computed (the
    // guest is slow: a few ms) was on the bus before the tick's commands but is read by the next tick. The drain
    // takes a prefix of the arrivals, so try every prefix, longest first, and keep the first that reproduces the
    // wire, with the estimated deadline first and then one period either side; if none does, the estimate with
    // every arrival is the mismatch reported.
    const can::CanRig::Snapshot rig0 = rig.snapshot();
    const rt::ControllerState state0 = *state;
    auto deadline_for = [&](std::int64_t skip) { return n == 0 ? deadline_us : deadline_us + (1 + skip) * period_us; };
    Outcome o;
    std::size_t take = pending.size();
    std::int64_t chosen = m;
    bool found = false;
    for (std::int64_t skip : {m, m - 1, m + 1}) {
      if (skip < 0 || (n == 0 && skip != m)) continue;
      for (take = pending.size();; --take) {
        o = try_tick(t, deadline_for(skip) * 1000, take);
        if (o.matches) break;
        rig.restore(rig0);
        *state = state0;
        bus.clear();
        if (take == 0) break;
      }
      if (o.matches) {
        chosen = skip;
        found = true;
        break;
      }
    }
    if (!found) {  // nothing matched: report the natural hypothesis
      take = pending.size();
      chosen = m;
      o = try_tick(t, deadline_for(m) * 1000, take);
    }
    if (chosen != m) ++dt_corrected;
    const std::int64_t k_deadline_us = deadline_for(chosen);
    if (n > 0) skipped += static_cast<std::size_t>(chosen);
    deadline_us = k_deadline_us;
    lateness_us.push_back(log[t.sync].t_us - deadline_us);
    const std::int64_t k = (deadline_us - log[ticks.front().first].t_us) / period_us;
    if (take < pending.size()) {
      ++late_ticks;
      late_frames += pending.size() - take;
      late_max_us = std::max(late_max_us, log[t.first].t_us - log[pending[take]].t_us);
    }
    // What read() did not take (more than max_frames_per_read) waits for the next tick, as in the socket.
    const std::size_t consumed = take - bus.undelivered();
    pending.erase(pending.begin(), pending.begin() + static_cast<std::ptrdiff_t>(consumed));
    bus.clear();

    for (std::size_t d = 0; d < mc.drives.size(); ++d) {
      const std::uint8_t node = mc.drives[d].node_id;
      if (!o.have[d]) {
        ++missing;
        if (first_problem.empty())
          first_problem = "tick " + std::to_string(n) + " node " + std::to_string(node) + ": RPDO1 missing";
        continue;
      }
      canopen::DriveCommand wire{};
      codecs[d].decode_command(log[t.rpdo[d]].frame, wire);
      const canopen::DriveCommand& replay = o.cmd[d];
      ++compared;
      if (wire.target_torque_per_mille != 0) ++nonzero;
      const int diff = std::abs(int{wire.target_torque_per_mille} - int{replay.target_torque_per_mille});
      max_diff = std::max(max_diff, diff);
      const bool cw_bad = wire.controlword != replay.controlword;
      cw_mismatch += cw_bad;
      torque_mismatch += diff > tolerance;
      if ((cw_bad || diff > tolerance) && first_problem.empty()) {
        char buf[200];
        std::snprintf(buf, sizeof buf,
                      "tick %zu (%s:%zu) node %u: wire controlword 0x%04X torque %d, replay 0x%04X torque %d", n,
                      log_path.c_str(), log[t.rpdo[d]].line, node, wire.controlword, wire.target_torque_per_mille,
                      replay.controlword, replay.target_torque_per_mille);
        first_problem = buf;
      }
      if (csv.is_open())
        csv << n << ',' << k << ',' << 1e-6 * static_cast<double>(log[t.sync].t_us - t0_us) << ',' << int{node} << ','
            << wire.controlword << ',' << replay.controlword << ',' << wire.target_torque_per_mille << ','
            << replay.target_torque_per_mille << ',' << (pending.size()) << ',' << state->sample.x_device_m[0] << ','
            << state->sample.x_device_m[1] << ',' << state->sample.x_device_m[2] << '\n';
    }
  }
  std::printf(
      "replay: %zu loop ticks (%zu deadlines skipped), %zu RPDO1 compared (%zu with torque != 0): controlword "
      "mismatches %zu, torque |wire - replay| max %d per mille (tolerance %d), over tolerance %zu, missing %zu\n",
      ticks.size(), skipped, compared, nonzero, cw_mismatch, max_diff, tolerance, torque_mismatch, missing);
  std::printf(
      "replay: %zu ticks read frames that arrived while they computed (%zu frames, the oldest %.1f ms before the "
      "tick's first command)\n",
      late_ticks, late_frames, 1e-3 * static_cast<double>(late_max_us));
  std::sort(lateness_us.begin(), lateness_us.end());
  {
    const can::MasterCounters& mcnt = rig.master().counters();
    std::printf(
        "replay: the replayed master received %llu frames (tpdo %llu, heartbeat %llu, emcy %llu, sdo %llu, "
        "malformed %llu)\n",
        static_cast<unsigned long long>(mcnt.frames_in), static_cast<unsigned long long>(mcnt.tpdo),
        static_cast<unsigned long long>(mcnt.heartbeats), static_cast<unsigned long long>(mcnt.emcy),
        static_cast<unsigned long long>(mcnt.sdo), static_cast<unsigned long long>(mcnt.malformed));
  }
  std::printf("replay: %zu ticks matched only with their deadline one period from the estimate\n", dt_corrected);
  std::printf("replay: SYNC after its reconstructed deadline: median %.1f ms, max %.1f ms (period %.1f ms)\n",
              1e-3 * static_cast<double>(lateness_us[lateness_us.size() / 2]),
              1e-3 * static_cast<double>(lateness_us.back()), 1e-3 * static_cast<double>(period_us));
  if (state->safety.faults())
    std::printf("replay: note: the replayed controller latched faults %u\n", state->safety.faults());
  if (!first_problem.empty()) std::printf("replay: first problem: %s\n", first_problem.c_str());
  const bool ok = cw_mismatch == 0 && torque_mismatch == 0 && missing == 0 && nonzero > 0;
  if (nonzero == 0) std::printf("FAILED: no command with a torque: nothing was compared\n");
  std::printf("%s: the torque commands on the bus %s the in-process computation from the bus's feedback\n",
              ok ? "PASSED" : "FAILED", ok ? "match" : "do not match");
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hil_can_replay: %s\n", e.what());
    return 1;
  }
}
