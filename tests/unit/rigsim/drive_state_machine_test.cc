// The drive-side CiA 402 state machine: every transition of the CiA 402 table from the controlword, the statusword
// patterns (checked with the master's decode_statusword), the fault-reset edge, quick stop and fault reaction
// option codes, and the master's next_controlword walking it up.
#include "tensorhap/rigsim/drive_state_machine.h"

#include <gtest/gtest.h>

#include "malloc_guard.h"
#include "tensorhap/canopen/cia402.h"

namespace tensorhap::rigsim {
namespace {

using canopen::DriveState;
namespace cw = canopen::controlword;

constexpr std::int64_t kMs = 1'000'000;

// A machine driven to `target` along the ordinary path (quick stop option 2).
DriveStateMachine at(DriveState target, std::int16_t qs = 2) {
  DriveStateMachine m;
  m.reset();
  m.process(0, true, qs, 2);
  if (target == DriveState::kSwitchOnDisabled) return m;
  m.on_controlword(cw::kShutdown, qs, 0);
  if (target == DriveState::kReadyToSwitchOn) return m;
  m.on_controlword(cw::kSwitchOnCommand, qs, 0);
  if (target == DriveState::kSwitchedOn) return m;
  m.on_controlword(cw::kEnableOperation, qs, 0);
  if (target == DriveState::kOperationEnabled) return m;
  if (target == DriveState::kQuickStopActive) {
    m.on_controlword(cw::kQuickStop, qs, 0);
    return m;
  }
  m.raise_fault(0, false);
  if (target == DriveState::kFaultReactionActive) return m;
  m.process(1, true, qs, 2);
  return m;  // fault
}

TEST(DriveStateMachine, DecodesControlwordCommands) {
  EXPECT_EQ(decode_controlword(0x0006), DriveCommandKind::kShutdown);
  EXPECT_EQ(decode_controlword(0x0007), DriveCommandKind::kSwitchOn);
  EXPECT_EQ(decode_controlword(0x000F), DriveCommandKind::kEnableOperation);
  EXPECT_EQ(decode_controlword(0x0000), DriveCommandKind::kDisableVoltage);
  EXPECT_EQ(decode_controlword(0x000D), DriveCommandKind::kDisableVoltage);  // bit 1 low wins
  EXPECT_EQ(decode_controlword(0x0002), DriveCommandKind::kQuickStop);
  EXPECT_EQ(decode_controlword(0x000B), DriveCommandKind::kQuickStop);
  EXPECT_EQ(decode_controlword(0x0080), DriveCommandKind::kFaultReset);
  EXPECT_EQ(decode_controlword(0x008F), DriveCommandKind::kFaultReset);
}

TEST(DriveStateMachine, Transitions0And1AtPowerOn) {
  DriveStateMachine m;
  m.reset();
  EXPECT_EQ(m.state(), DriveState::kNotReadyToSwitchOn);
  EXPECT_EQ(canopen::decode_statusword(m.statusword()), DriveState::kNotReadyToSwitchOn);
  EXPECT_EQ(m.on_controlword(cw::kShutdown, 2, 0), 0);  // ignored until the self-test is done
  EXPECT_EQ(m.process(0, true, 2, 2), 1);
  EXPECT_EQ(m.state(), DriveState::kSwitchOnDisabled);
}

struct Row {
  DriveState from;
  std::uint16_t controlword;
  int transition;
  DriveState to;
};

TEST(DriveStateMachine, EveryControlwordTransitionOfTheTable) {
  const Row rows[] = {
      {DriveState::kSwitchOnDisabled, cw::kShutdown, 2, DriveState::kReadyToSwitchOn},
      {DriveState::kReadyToSwitchOn, cw::kSwitchOnCommand, 3, DriveState::kSwitchedOn},
      {DriveState::kSwitchedOn, cw::kEnableOperation, 4, DriveState::kOperationEnabled},
      {DriveState::kOperationEnabled, cw::kSwitchOnCommand, 5, DriveState::kSwitchedOn},  // disable operation
      {DriveState::kSwitchedOn, cw::kShutdown, 6, DriveState::kReadyToSwitchOn},
      {DriveState::kReadyToSwitchOn, cw::kDisableVoltage, 7, DriveState::kSwitchOnDisabled},
      {DriveState::kReadyToSwitchOn, cw::kQuickStop, 7, DriveState::kSwitchOnDisabled},
      {DriveState::kOperationEnabled, cw::kShutdown, 8, DriveState::kReadyToSwitchOn},
      {DriveState::kOperationEnabled, cw::kDisableVoltage, 9, DriveState::kSwitchOnDisabled},
      {DriveState::kSwitchedOn, cw::kDisableVoltage, 10, DriveState::kSwitchOnDisabled},
      {DriveState::kSwitchedOn, cw::kQuickStop, 10, DriveState::kSwitchOnDisabled},
      {DriveState::kOperationEnabled, cw::kQuickStop, 11, DriveState::kQuickStopActive},
      {DriveState::kQuickStopActive, cw::kDisableVoltage, 12, DriveState::kSwitchOnDisabled},
      {DriveState::kReadyToSwitchOn, cw::kEnableOperation, 4, DriveState::kOperationEnabled},  // 3 + 4 at once
  };
  for (const Row& r : rows) {
    DriveStateMachine m = at(r.from);
    ASSERT_EQ(m.state(), r.from);
    EXPECT_EQ(m.on_controlword(r.controlword, 2, 5 * kMs), r.transition)
        << canopen::to_string(r.from) << " cw 0x" << std::hex << r.controlword;
    EXPECT_EQ(m.state(), r.to) << canopen::to_string(r.from) << " cw 0x" << std::hex << r.controlword;
    EXPECT_EQ(canopen::decode_statusword(m.statusword()), r.to);
  }
}

TEST(DriveStateMachine, CommandsWithoutATransitionChangeNothing) {
  const Row rows[] = {
      {DriveState::kSwitchOnDisabled, cw::kSwitchOnCommand, 0, DriveState::kSwitchOnDisabled},
      {DriveState::kSwitchOnDisabled, cw::kEnableOperation, 0, DriveState::kSwitchOnDisabled},
      {DriveState::kSwitchOnDisabled, cw::kQuickStop, 0, DriveState::kSwitchOnDisabled},
      {DriveState::kSwitchedOn, cw::kSwitchOnCommand, 0, DriveState::kSwitchedOn},
      {DriveState::kOperationEnabled, cw::kEnableOperation, 0, DriveState::kOperationEnabled},
      {DriveState::kQuickStopActive, cw::kEnableOperation, 0, DriveState::kQuickStopActive},  // option 2: no 16
      {DriveState::kQuickStopActive, cw::kShutdown, 0, DriveState::kQuickStopActive},
      {DriveState::kFault, cw::kEnableOperation, 0, DriveState::kFault},
      {DriveState::kFault, cw::kShutdown, 0, DriveState::kFault},
      {DriveState::kFaultReactionActive, cw::kFaultReset, 0, DriveState::kFaultReactionActive},
      {DriveState::kOperationEnabled, cw::kFaultReset, 0, DriveState::kOperationEnabled},  // not in fault
  };
  for (const Row& r : rows) {
    DriveStateMachine m = at(r.from);
    EXPECT_EQ(m.on_controlword(r.controlword, 2, 0), 0) << canopen::to_string(r.from);
    EXPECT_EQ(m.state(), r.to) << canopen::to_string(r.from) << " cw 0x" << std::hex << r.controlword;
  }
}

TEST(DriveStateMachine, FaultTransitions13To15AndTheResetEdge) {
  for (DriveState from : {DriveState::kSwitchOnDisabled, DriveState::kReadyToSwitchOn, DriveState::kSwitchedOn,
                          DriveState::kOperationEnabled, DriveState::kQuickStopActive}) {
    DriveStateMachine m = at(from);
    EXPECT_EQ(m.raise_fault(10 * kMs, false), 13) << canopen::to_string(from);
    EXPECT_EQ(m.state(), DriveState::kFaultReactionActive);
    EXPECT_EQ(canopen::decode_statusword(m.statusword()), DriveState::kFaultReactionActive);
    EXPECT_FALSE(m.torque_enabled());
    EXPECT_EQ(m.raise_fault(11 * kMs, false), 0);  // already reacting
  }
  DriveStateMachine m = at(DriveState::kFaultReactionActive);
  // Option 2 (quick stop ramp): done at standstill, or after the stop timeout.
  EXPECT_EQ(m.process(1 * kMs, false, 2, 2), 0);
  EXPECT_EQ(m.process(2 * kMs, true, 2, 2), 14);
  EXPECT_EQ(canopen::decode_statusword(m.statusword()), DriveState::kFault);
  // Bit 7 already high when entering fault: no edge. Low then high: transition 15.
  EXPECT_EQ(m.on_controlword(cw::kFaultReset, 2, 3 * kMs), 15);
  EXPECT_EQ(m.state(), DriveState::kSwitchOnDisabled);

  DriveStateMachine h = at(DriveState::kFault);
  h.on_controlword(cw::kFaultReset, 2, 0);  // (at() left bit 7 low)
  EXPECT_EQ(h.state(), DriveState::kSwitchOnDisabled);
  DriveStateMachine k = at(DriveState::kOperationEnabled);
  k.on_controlword(0x008F, 2, 0);  // bit 7 high while not in fault
  k.raise_fault(0, false);
  k.process(1, true, 2, 2);
  EXPECT_EQ(k.on_controlword(0x0080, 2, 2), 0) << "bit 7 held high is not an edge";
  EXPECT_EQ(k.on_controlword(0x0000, 2, 3), 0);
  EXPECT_EQ(k.on_controlword(0x0080, 2, 4), 15);
}

TEST(DriveStateMachine, PersistentFaultResistsResetUntilCleared) {
  DriveStateMachine m = at(DriveState::kOperationEnabled);
  m.raise_fault(0, true);
  m.process(0, true, 2, 0);
  ASSERT_EQ(m.state(), DriveState::kFault);
  EXPECT_EQ(m.on_controlword(cw::kFaultReset, 2, 1), 0);
  EXPECT_EQ(m.state(), DriveState::kFault);
  m.clear_fault_cause();
  m.on_controlword(0, 2, 2);
  EXPECT_EQ(m.on_controlword(cw::kFaultReset, 2, 3), 15);
}

TEST(DriveStateMachine, FaultReactionTimesOutWithoutStandstill) {
  DriveStateMachine m = at(DriveState::kFaultReactionActive);
  m.raise_fault(0, false);
  EXPECT_EQ(m.next_deadline_ns(), m.stop_timeout_ns);
  EXPECT_EQ(m.process(m.stop_timeout_ns - 1, false, 2, 2), 0);
  EXPECT_EQ(m.process(m.stop_timeout_ns, false, 2, 2), 14);
  DriveStateMachine z = at(DriveState::kFaultReactionActive);
  EXPECT_EQ(z.process(0, false, 2, 0), 14) << "option 0 (disable drive) ends at once";
}

TEST(DriveStateMachine, QuickStopOptionCodes) {
  // 0: no ramp, quick stop ends in switch on disabled at once (11 then 12).
  DriveStateMachine a = at(DriveState::kOperationEnabled, 0);
  EXPECT_EQ(a.on_controlword(cw::kQuickStop, 0, 0), 12);
  EXPECT_EQ(a.state(), DriveState::kSwitchOnDisabled);
  // 1..4: quick stop active until standstill (or timeout), then 12.
  for (std::int16_t opt : {1, 2, 3, 4}) {
    DriveStateMachine b = at(DriveState::kQuickStopActive, opt);
    ASSERT_EQ(b.state(), DriveState::kQuickStopActive);
    EXPECT_FALSE(b.torque_enabled());
    EXPECT_EQ(canopen::decode_statusword(b.statusword()), DriveState::kQuickStopActive);
    EXPECT_EQ(b.process(1, false, opt, 2), 0);
    EXPECT_EQ(b.process(2, true, opt, 2), 12);
    EXPECT_EQ(b.state(), DriveState::kSwitchOnDisabled);
  }
  // 5..8: stays in quick stop active; enable operation returns (16).
  for (std::int16_t opt : {5, 6, 7, 8}) {
    DriveStateMachine c = at(DriveState::kQuickStopActive, opt);
    EXPECT_EQ(c.process(1, true, opt, 2), 0);
    EXPECT_EQ(c.process(10'000 * kMs, true, opt, 2), 0);
    EXPECT_EQ(c.state(), DriveState::kQuickStopActive);
    EXPECT_EQ(c.on_controlword(cw::kEnableOperation, opt, 2), 16);
    EXPECT_EQ(c.state(), DriveState::kOperationEnabled);
  }
}

TEST(DriveStateMachine, StatuswordCarriesRemoteAndLimit) {
  DriveStateMachine m = at(DriveState::kOperationEnabled);
  EXPECT_EQ(m.statusword(), 0x0237);
  EXPECT_EQ(m.statusword(true) & canopen::statusword::kInternalLimitActive, canopen::statusword::kInternalLimitActive);
  EXPECT_EQ(at(DriveState::kSwitchOnDisabled).statusword(), 0x0240);
  EXPECT_EQ(at(DriveState::kReadyToSwitchOn).statusword(), 0x0221);
  EXPECT_EQ(at(DriveState::kFault).statusword(), 0x0208);
}

TEST(DriveStateMachine, MasterNextControlwordReachesOperationEnabledAndResetsFaults) {
  DriveStateMachine m;
  m.reset();
  m.process(0, true, 2, 2);
  std::uint16_t previous = 0;
  tensorhap::test::NoAllocScope no_alloc;
  for (int i = 0; i < 10 && m.state() != DriveState::kOperationEnabled; ++i) {
    previous = canopen::next_controlword(canopen::decode_statusword(m.statusword()),
                                         canopen::DriveGoal::kEnableOperation, previous);
    m.on_controlword(previous, 2, i);
  }
  EXPECT_EQ(m.state(), DriveState::kOperationEnabled);
  m.raise_fault(100, false);
  m.process(101, true, 2, 2);
  for (int i = 0; i < 10 && m.state() == DriveState::kFault; ++i) {
    previous = canopen::next_controlword(canopen::decode_statusword(m.statusword()), canopen::DriveGoal::kFaultReset,
                                         previous);
    m.on_controlword(previous, 2, 200 + i);
  }
  EXPECT_EQ(m.state(), DriveState::kSwitchOnDisabled);
}

}  // namespace
}  // namespace tensorhap::rigsim
