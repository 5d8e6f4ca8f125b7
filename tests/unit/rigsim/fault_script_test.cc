// Fault scripts: parsing of good lines and one-line errors naming the bad token; then each fault's effect on the
// bus through RigSimulation (heartbeat stop, PDO drop / delay, EMCY, drive fault with a persisting cause, garbage,
// controller error frames, reboot, die), timed by the script.
#include "tensorhap/rigsim/fault_script.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "malloc_guard.h"
#include "rigsim_fixture.h"
#include "tensorhap/canopen/cia402.h"
#include "tensorhap/canopen/emcy.h"
#include "tensorhap/canopen/pdo.h"

namespace tensorhap::rigsim::test {
namespace {

namespace od = canopen::od;
using canopen::DriveState;

std::string error_of(const std::string& line) {
  try {
    parse_fault_line(line, "--fault");
  } catch (const FaultScriptError& e) {
    return e.what();
  }
  return "";
}

TEST(FaultScript, ParsesEveryKind) {
  FaultEvent e = parse_fault_line("2.0 heartbeat-stop node=2", "x");
  EXPECT_EQ(e.t_s, 2.0);
  EXPECT_EQ(e.kind, FaultKind::kHeartbeatStop);
  EXPECT_EQ(e.node, 2);
  EXPECT_TRUE(std::isinf(e.duration_s));
  e = parse_fault_line("  0.5\tpdo-drop node=1 for=0.25 dir=both # comment", "x");
  EXPECT_EQ(e.kind, FaultKind::kPdoDrop);
  EXPECT_EQ(e.duration_s, 0.25);
  EXPECT_EQ(e.direction, PdoDirection::kBoth);
  e = parse_fault_line("1 pdo-delay node=3 by=0.004 for=inf", "x");
  EXPECT_EQ(e.delay_s, 0.004);
  EXPECT_TRUE(std::isinf(e.duration_s));
  e = parse_fault_line("3 emcy node=127 code=0x5000 reg=0x81", "x");
  EXPECT_EQ(e.code, 0x5000);
  EXPECT_EQ(e.error_register, 0x81);
  e = parse_fault_line("3 emcy node=1", "x");
  EXPECT_EQ(e.code, 0x1000);
  e = parse_fault_line("4 drive-fault node=1", "x");
  EXPECT_EQ(e.code, 0x2310);
  EXPECT_EQ(e.duration_s, 0.0);
  e = parse_fault_line("4 drive-fault node=1 code=4210 for=1.5", "x");
  EXPECT_EQ(e.code, 4210);
  e = parse_fault_line("5 garbage count=3 seed=0xBEEF", "x");
  EXPECT_EQ(e.count, 3U);
  EXPECT_EQ(e.seed, 0xBEEFU);
  EXPECT_EQ(e.node, 0);
  EXPECT_EQ(parse_fault_line("6 bus-off", "x").kind, FaultKind::kBusOff);
  EXPECT_EQ(parse_fault_line("6 error-passive", "x").kind, FaultKind::kErrorPassive);
  EXPECT_EQ(parse_fault_line("6 error-active", "x").kind, FaultKind::kErrorActive);
  EXPECT_EQ(parse_fault_line("7 reboot node=2", "x").kind, FaultKind::kReboot);
  EXPECT_EQ(parse_fault_line("8 die", "x").kind, FaultKind::kDie);
}

TEST(FaultScript, DescribeReadsBack) {
  for (const char* line :
       {"2 heartbeat-stop node=2 for=1.5", "0.5 pdo-drop node=1 for=inf dir=rx", "1 pdo-delay node=3 by=0.004 for=2",
        "3 emcy node=4 code=0x5000 reg=0x81", "4 drive-fault node=1 code=0x2310 for=0.5",
        "5 garbage node=2 count=3 seed=9", "6 bus-off", "8 die"}) {
    const FaultEvent e = parse_fault_line(line, "x");
    EXPECT_EQ(describe(e), line);
    const FaultEvent again = parse_fault_line(describe(e), "x");
    EXPECT_EQ(again.kind, e.kind);
    EXPECT_EQ(again.node, e.node);
  }
}

TEST(FaultScript, BadLinesNameTheBadToken) {
  EXPECT_EQ(error_of("2.0 heartbeat-stop nod=2"),
            "--fault: bad token 'nod=2' (expected node=, for= for heartbeat-stop)");
  EXPECT_EQ(error_of("x heartbeat-stop node=2"), "--fault: bad token 'x' (expected seconds >= 0)");
  EXPECT_EQ(error_of("-1 die"), "--fault: bad token '-1' (expected seconds >= 0)");
  EXPECT_NE(error_of("1 explode").find("bad token 'explode' (expected a fault kind: heartbeat-stop"),
            std::string::npos);
  EXPECT_EQ(error_of("1 heartbeat-stop node=0"), "--fault: bad token 'node=0' (expected an integer in 1..127)");
  EXPECT_EQ(error_of("1 heartbeat-stop node=128"), "--fault: bad token 'node=128' (expected an integer in 1..127)");
  EXPECT_EQ(error_of("1 heartbeat-stop node=2x"), "--fault: bad token 'node=2x' (expected an integer in 1..127)");
  EXPECT_EQ(error_of("1 heartbeat-stop node=2 for=soon"),
            "--fault: bad token 'for=soon' (expected seconds >= 0 or inf)");
  EXPECT_EQ(error_of("1 pdo-drop node=2 dir=up"), "--fault: bad token 'dir=up' (expected dir=tx, dir=rx or dir=both)");
  EXPECT_EQ(error_of("1 emcy node=2 code=0x10000"),
            "--fault: bad token 'code=0x10000' (expected an integer in 0..65535)");
  EXPECT_EQ(error_of("1 bus-off node=2"), "--fault: bad token 'node=2' (expected no keys for bus-off)");
  EXPECT_EQ(error_of("1 heartbeat-stop"), "--fault: heartbeat-stop needs node=N (expected node=, for=)");
  EXPECT_EQ(error_of("1 pdo-delay node=1"), "--fault: pdo-delay needs by=S (expected node=, by=, for=)");
  EXPECT_EQ(error_of("1 pdo-delay node=1 by=0"), "--fault: bad token 'by=0' (expected a delay > 0 s)");
  EXPECT_EQ(error_of("1"), "--fault: fault at 1 s has no kind");
  EXPECT_EQ(error_of("   # only a comment"), "--fault: empty fault (expected '<t_s> <kind> [key=value ...]')");
  EXPECT_EQ(error_of("1 reboot node"), "--fault: bad token 'node' (expected node= for reboot)");
}

TEST(FaultScript, ScriptsSkipCommentsSortByTimeAndNameTheLine) {
  const auto events = parse_fault_script("# faults\n\n3 die\n1 bus-off   # first\n2 reboot node=1\n", "f.txt");
  ASSERT_EQ(events.size(), 3U);
  EXPECT_EQ(events[0].kind, FaultKind::kBusOff);
  EXPECT_EQ(events[1].kind, FaultKind::kReboot);
  EXPECT_EQ(events[2].kind, FaultKind::kDie);
  try {
    parse_fault_script("1 bus-off\n\n2 reboot nude=1\n", "f.txt");
    FAIL();
  } catch (const FaultScriptError& e) {
    EXPECT_EQ(std::string(e.what()), "f.txt:3: bad token 'nude=1' (expected node= for reboot)");
  }
  EXPECT_THROW(load_fault_script("/nonexistent/faults.txt"), FaultScriptError);
}

// ---- Effects, through the simulation.

RigBench with_faults(const std::string& script) {
  const std::vector<FaultEvent> faults = parse_fault_script(script, "test");
  return RigBench([faults](const rt::Device&, drivers::SimRigConfig&, RigSimulationConfig& rc) { rc.faults = faults; });
}

// Runs a 1 kHz cycle (SYNC each ms) for `ms` milliseconds, returning everything sent.
std::vector<OutFrame> run(RigBench& r, int ms, std::vector<std::int64_t>* times = nullptr) {
  std::vector<OutFrame> all;
  for (int i = 0; i < ms; ++i) {
    r.t += kMs;
    r.poll();
    r.send(canopen::make_sync_frame());
    for (const OutFrame& f : r.take()) {
      all.push_back(f);
      if (times) times->push_back(r.t);
    }
  }
  return all;
}

TEST(FaultEffects, UnknownNodeIsRejected) {
  EXPECT_THROW(with_faults("1 heartbeat-stop node=9"), std::invalid_argument);
}

TEST(FaultEffects, HeartbeatStopForADuration) {
  RigBench r = with_faults("0.2 heartbeat-stop node=2 for=0.3");
  r.start();
  for (std::uint8_t n = 1; n <= 3; ++n) ASSERT_TRUE(r.write<std::uint16_t>(n, od::kProducerHeartbeatTime, 0, 50));
  r.take();
  const std::int64_t t0 = kT0;
  std::vector<std::int64_t> times;
  const auto out = run(r, 800 - static_cast<int>((r.t - t0) / kMs), &times);
  int n2_inside = 0, n2_after = 0, n1 = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double s = static_cast<double>(times[i] - t0) * 1e-9;
    if (out[i].frame.id == canopen::cob::heartbeat(2)) {
      if (s > 0.2 && s < 0.5) ++n2_inside;
      if (s >= 0.5) ++n2_after;
    }
    if (out[i].frame.id == canopen::cob::heartbeat(1) && s > 0.2 && s < 0.5) ++n1;
  }
  EXPECT_EQ(n2_inside, 0);
  EXPECT_GE(n2_after, 5);
  EXPECT_GE(n1, 5);
}

TEST(FaultEffects, PdoDropTxAndRx) {
  RigBench r = with_faults("0.01 pdo-drop node=1 for=0.02\n0.05 pdo-drop node=2 dir=rx for=0.02");
  r.start();
  r.send(nmt(canopen::NmtCommand::kStart, 0));
  r.take();
  // tx: node 1's TPDOs are gone for 20 SYNCs, node 3's are not.
  std::vector<std::int64_t> times;
  const auto out = run(r, 40, &times);
  int n1 = 0, n3 = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double s = static_cast<double>(times[i] - kT0) * 1e-9;
    if (s > 0.0105 && s < 0.0295) {
      n1 += out[i].frame.id == canopen::cob::tpdo(1, 1);
      n3 += out[i].frame.id == canopen::cob::tpdo(1, 3);
    }
  }
  EXPECT_EQ(n1, 0);
  EXPECT_GE(n3, 18);
  EXPECT_EQ(r.sim->tpdos_dropped(), 40U);  // 20 SYNCs x TPDO1 + TPDO2
  // rx: node 2 ignores its RPDOs inside the window.
  while (r.t < kT0 + 55 * kMs) run(r, 1);
  const canopen::PdoCodec c2({2, false});
  r.send(c2.pack_command({canopen::controlword::kShutdown, 0}));
  run(r, 2);
  EXPECT_EQ(r.sim->find_node(2)->drive_state(), DriveState::kSwitchOnDisabled);
  EXPECT_GT(r.sim->rpdos_dropped(), 0U);
  while (r.t < kT0 + 75 * kMs) run(r, 1);
  r.send(c2.pack_command({canopen::controlword::kShutdown, 0}));
  run(r, 2);
  EXPECT_EQ(r.sim->find_node(2)->drive_state(), DriveState::kReadyToSwitchOn);
}

TEST(FaultEffects, PdoDelayHoldsTpdosBack) {
  RigBench r = with_faults("0.01 pdo-delay node=3 by=0.005 for=0.01");
  r.start();
  r.send(nmt(canopen::NmtCommand::kStart, 0));
  r.take();
  while (r.t < kT0 + 12 * kMs) run(r, 1);
  // A SYNC now: node 3's TPDOs appear 5 ms later, node 1's at once.
  r.t += kMs;
  r.send(canopen::make_sync_frame());
  auto now = r.take();
  EXPECT_EQ(frames_with_id(now, canopen::cob::tpdo(1, 1)).size(), 1U);
  EXPECT_TRUE(frames_with_id(now, canopen::cob::tpdo(1, 3)).empty());
  EXPECT_LE(r.sim->next_event_ns(), r.t + 5 * kMs);
  r.t += 5 * kMs;
  r.poll();
  EXPECT_GE(frames_with_id(r.take(), canopen::cob::tpdo(1, 3)).size(), 1U);
  EXPECT_GT(r.sim->tpdos_delayed(), 0U);
}

TEST(FaultEffects, EmcyAsScripted) {
  RigBench r = with_faults("0.002 emcy node=2 code=0x5000 reg=0x81");
  r.start();
  r.take();
  const auto out = run(r, 3);
  const auto e = frames_with_id(out, canopen::cob::emcy(2));
  ASSERT_EQ(e.size(), 1U);
  canopen::Emcy em;
  ASSERT_EQ(canopen::decode_emcy(e[0], em), canopen::EmcyResult::kOk);
  EXPECT_EQ(em.error_code, 0x5000);
  EXPECT_EQ(em.error_register, 0x81);
  EXPECT_EQ(r.sim->find_node(2)->drive_state(), DriveState::kSwitchOnDisabled) << "no state change";
}

TEST(FaultEffects, DriveFaultResistsResetWhileTheCausePersists) {
  RigBench r = with_faults("0.05 drive-fault node=1 code=0x2310 for=0.1");
  r.start();
  for (std::uint16_t cw : {canopen::controlword::kShutdown, canopen::controlword::kSwitchOnCommand,
                           canopen::controlword::kEnableOperation})
    ASSERT_TRUE(r.write<std::uint16_t>(1, od::kControlword, 0, cw));
  r.take();
  while (r.t < kT0 + 60 * kMs) {
    const auto out = run(r, 1);
    for (const CanFrame& f : frames_with_id(out, canopen::cob::emcy(1))) {
      canopen::Emcy em;
      ASSERT_EQ(canopen::decode_emcy(f, em), canopen::EmcyResult::kOk);
      EXPECT_EQ(em.error_code, 0x2310);
      EXPECT_EQ(em.error_register, canopen::error_register::kGeneric | canopen::error_register::kCurrent);
    }
  }
  EXPECT_EQ(r.sim->find_node(1)->stats().emcys, 1U);
  EXPECT_EQ(r.sim->find_node(1)->drive_state(), DriveState::kFault);
  EXPECT_EQ(r.read<std::uint16_t>(1, 0x603F, 0), 0x2310);
  EXPECT_EQ(r.read<std::uint8_t>(1, od::kErrorRegister, 0), 0x03);
  ASSERT_TRUE(r.write<std::uint16_t>(1, od::kControlword, 0, 0x0000));
  ASSERT_TRUE(r.write<std::uint16_t>(1, od::kControlword, 0, canopen::controlword::kFaultReset));
  EXPECT_EQ(r.sim->find_node(1)->drive_state(), DriveState::kFault) << "cause still there";
  while (r.t < kT0 + 160 * kMs) run(r, 1);
  r.take();
  ASSERT_TRUE(r.write<std::uint16_t>(1, od::kControlword, 0, 0x0000));
  ASSERT_TRUE(r.write<std::uint16_t>(1, od::kControlword, 0, canopen::controlword::kFaultReset));
  EXPECT_EQ(r.sim->find_node(1)->drive_state(), DriveState::kSwitchOnDisabled);
  EXPECT_EQ(r.read<std::uint16_t>(1, 0x603F, 0), 0);
}

TEST(FaultEffects, GarbageIsRejectedByTheMasterDecodersAndReproducible) {
  RigBench r = with_faults("0.001 garbage node=2 count=25 seed=7\n0.002 garbage count=25 seed=7");
  r.start();
  r.take();
  auto out = run(r, 1);
  ASSERT_EQ(out.size(), 25U);
  const canopen::PdoCodec codec({2, false});
  for (const OutFrame& f : out) {
    canopen::DriveFeedback fb;
    canopen::Heartbeat hb;
    canopen::Emcy em;
    const canopen::PdoResult p = codec.decode_feedback(f.frame, fb);
    const bool rejected =
        p == canopen::PdoResult::kBadLength ||
        (f.frame.id == canopen::cob::heartbeat(2) &&
         canopen::decode_heartbeat(f.frame, hb) == canopen::NmtResult::kBadState) ||
        (f.frame.id == canopen::cob::emcy(2) && canopen::decode_emcy(f.frame, em) == canopen::EmcyResult::kBadLength) ||
        (f.frame.id == canopen::cob::sdo_tx(2) && f.frame.len != 8);
    EXPECT_TRUE(rejected) << std::hex << f.frame.id << " len " << int(f.frame.len);
  }
  out = run(r, 1);
  ASSERT_EQ(out.size(), 25U);
  for (const OutFrame& f : out) {
    EXPECT_NE(f.frame.id, 0U);
    EXPECT_NE(f.frame.id, canopen::cob::kSyncId);
    EXPECT_LE(f.frame.id, 0x7FFU);
    EXPECT_LE(f.frame.len, 8);
  }
  RigBench again = with_faults("0.002 garbage count=25 seed=7");
  again.start();
  again.take();
  const auto repeat = run(again, 2);
  ASSERT_EQ(repeat.size(), 25U);
  for (std::size_t i = 0; i < 25; ++i) EXPECT_EQ(std::memcmp(&repeat[i].frame, &out[i].frame, sizeof(CanFrame)), 0);
}

TEST(FaultEffects, ControllerErrorFrames) {
  RigBench r = with_faults("0.001 error-passive\n0.002 bus-off\n0.003 error-active");
  r.start();
  r.take();
  const auto out = run(r, 3);
  ASSERT_EQ(out.size(), 3U);
  for (const OutFrame& f : out) {
    EXPECT_TRUE(f.error_frame);
    EXPECT_EQ(f.frame.len, can_error::kDlc);
  }
  EXPECT_EQ(out[0].frame.id, can_error::kControllerClass);
  EXPECT_EQ(out[0].frame.data[1], can_error::kCrtlRxPassive | can_error::kCrtlTxPassive);
  EXPECT_EQ(out[1].frame.id, can_error::kBusOffClass);
  EXPECT_EQ(out[2].frame.id, can_error::kControllerClass);
  EXPECT_EQ(out[2].frame.data[1], can_error::kCrtlActive);
}

TEST(FaultEffects, RebootAndDie) {
  RigBench r = with_faults("0.01 reboot node=3\n0.02 die");
  r.start();
  r.send(nmt(canopen::NmtCommand::kStart, 0));
  ASSERT_TRUE(r.write<std::uint16_t>(3, od::kMaxTorque, 0, 10));
  r.take();
  while (r.t < kT0 + 11 * kMs) {
    for (const OutFrame& f : run(r, 1)) {
      if (f.frame.id == canopen::cob::heartbeat(3)) {
        EXPECT_EQ(f.frame.data[0], 0x00) << "boot-up";
      }
    }
  }
  EXPECT_EQ(r.sim->find_node(3)->nmt_state(), canopen::NmtState::kPreOperational);
  EXPECT_EQ(r.sim->find_node(3)->stats().boot_ups, 2U);
  EXPECT_EQ(r.read<std::uint16_t>(3, od::kMaxTorque, 0), 1600) << "power-on value";
  EXPECT_EQ(r.sim->find_node(1)->nmt_state(), canopen::NmtState::kOperational);
  EXPECT_FALSE(r.sim->die_requested());
  while (r.t < kT0 + 21 * kMs) run(r, 1);
  EXPECT_TRUE(r.sim->die_requested());
  EXPECT_EQ(r.sim->faults_applied(), 2U);
  EXPECT_TRUE(run(r, 5).empty()) << "a dead simulator sends nothing";
}

TEST(FaultEffects, NoAllocationWhileFaultsApply) {
  RigBench r = with_faults(
      "0.01 heartbeat-stop node=1 for=0.1\n0.02 pdo-drop node=2 for=0.05 dir=both\n0.03 pdo-delay node=3 by=0.002 "
      "for=0.1\n0.04 emcy node=1\n0.05 drive-fault node=2 for=0.05\n0.06 garbage count=50\n0.07 bus-off\n0.08 reboot "
      "node=1");
  r.start();
  ASSERT_TRUE(r.write<std::uint16_t>(1, od::kProducerHeartbeatTime, 0, 10));
  r.send(nmt(canopen::NmtCommand::kStart, 0));
  const CanFrame sync = canopen::make_sync_frame();
  OutFrame o;
  tensorhap::test::NoAllocScope no_alloc;
  for (int i = 0; i < 300; ++i) {
    r.t += kMs;
    r.sim->poll(r.t);
    r.sim->on_frame(sync, r.t);
    while (r.sim->outbox().pop(o)) {
    }
  }
  EXPECT_EQ(r.sim->faults_applied(), 8U);
}

}  // namespace
}  // namespace tensorhap::rigsim::test
