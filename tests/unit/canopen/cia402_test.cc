// CiA 402 statusword decode and the controlword walk between states.
#include "tensorhap/canopen/cia402.h"

#include <gtest/gtest.h>

#include <vector>

#include "malloc_guard.h"

namespace tensorhap::canopen {
namespace {

TEST(Cia402, DecodeStatuswordPatterns) {
  // CiA 402-2 statusword table: x = don't care. Values as typical drives report them (bit 4 voltage enabled,
  // bit 9 remote set where it would be).
  EXPECT_EQ(decode_statusword(0x0000), DriveState::kNotReadyToSwitchOn);  // xxxx xxxx x0xx 0000
  EXPECT_EQ(decode_statusword(0x0040), DriveState::kSwitchOnDisabled);    // x1xx 0000
  EXPECT_EQ(decode_statusword(0x0250), DriveState::kSwitchOnDisabled);    // with remote, voltage bits
  EXPECT_EQ(decode_statusword(0x0021), DriveState::kReadyToSwitchOn);     // x01x 0001
  EXPECT_EQ(decode_statusword(0x0231), DriveState::kReadyToSwitchOn);
  EXPECT_EQ(decode_statusword(0x0023), DriveState::kSwitchedOn);  // x01x 0011
  EXPECT_EQ(decode_statusword(0x0233), DriveState::kSwitchedOn);
  EXPECT_EQ(decode_statusword(0x0027), DriveState::kOperationEnabled);  // x01x 0111
  EXPECT_EQ(decode_statusword(0x1637), DriveState::kOperationEnabled);  // + target reached, remote, bit 12
  EXPECT_EQ(decode_statusword(0x0007), DriveState::kQuickStopActive);   // x00x 0111
  EXPECT_EQ(decode_statusword(0x0217), DriveState::kQuickStopActive);
  EXPECT_EQ(decode_statusword(0x000F), DriveState::kFaultReactionActive);  // x0xx 1111
  EXPECT_EQ(decode_statusword(0x002F), DriveState::kFaultReactionActive);
  EXPECT_EQ(decode_statusword(0x0008), DriveState::kFault);  // x0xx 1000
  EXPECT_EQ(decode_statusword(0x0228), DriveState::kFault);
  EXPECT_EQ(decode_statusword(0x0041), DriveState::kUnknown);  // switch-on-disabled bit with ready: no state
  EXPECT_EQ(decode_statusword(0x0001), DriveState::kUnknown);  // ready without quick stop bit
  EXPECT_EQ(decode_statusword(0x0068), DriveState::kUnknown);
  EXPECT_STREQ(to_string(DriveState::kOperationEnabled), "operation enabled");
}

TEST(Cia402, ControlwordCommandValues) {
  // CiA 402-2 device control commands (bits 7, 3..0).
  EXPECT_EQ(controlword::kShutdown, 0x06);
  EXPECT_EQ(controlword::kSwitchOnCommand, 0x07);
  EXPECT_EQ(controlword::kEnableOperation, 0x0F);
  EXPECT_EQ(controlword::kDisableVoltage, 0x00);
  EXPECT_EQ(controlword::kQuickStop, 0x02);
  EXPECT_EQ(controlword::kFaultReset, 0x80);
}

// A drive that follows the CiA 402 transitions its controlword commands, enough to walk the master against.
class FakeDrive {
 public:
  std::uint16_t statusword() const { return sw_; }
  bool fault_present = false;  // while true, a fault reset leaves the drive in Fault
  void trip() { sw_ = 0x0008 | 0x0200; }
  void command(std::uint16_t cw) {
    const DriveState s = decode_statusword(sw_);
    const bool reset_edge = (cw & 0x80) != 0 && (last_ & 0x80) == 0;
    last_ = cw;
    if (s == DriveState::kFault) {
      if (reset_edge && !fault_present) set(DriveState::kSwitchOnDisabled);
      return;
    }
    const std::uint16_t low = cw & 0x0F;
    const bool disable_voltage = (low & 0x02) == 0;                  // xxxx xx0x
    const bool quick_stop = (low & 0x06) == 0x02;                    // xxxx x01x
    if (disable_voltage) return set(DriveState::kSwitchOnDisabled);  // 7, 9, 10, 12
    switch (s) {
      case DriveState::kSwitchOnDisabled:
        if ((low & 0x07) == 0x06) set(DriveState::kReadyToSwitchOn);  // 2
        break;
      case DriveState::kReadyToSwitchOn:
        if (quick_stop)
          set(DriveState::kSwitchOnDisabled);  // 7
        else if (low == 0x07)
          set(DriveState::kSwitchedOn);  // 3
        else if (low == 0x0F)
          set(DriveState::kOperationEnabled);  // 3 + 4 (allowed by some drives)
        break;
      case DriveState::kSwitchedOn:
        if (quick_stop)
          set(DriveState::kSwitchOnDisabled);  // 10
        else if (low == 0x0F)
          set(DriveState::kOperationEnabled);  // 4
        else if ((low & 0x07) == 0x06)
          set(DriveState::kReadyToSwitchOn);  // 6
        break;
      case DriveState::kOperationEnabled:
        if (quick_stop)
          set(DriveState::kQuickStopActive);  // 11
        else if (low == 0x07)
          set(DriveState::kSwitchedOn);  // 5
        else if ((low & 0x07) == 0x06)
          set(DriveState::kReadyToSwitchOn);  // 8
        break;
      default:
        break;
    }
  }

 private:
  void set(DriveState s) {
    switch (s) {
      case DriveState::kSwitchOnDisabled:
        sw_ = 0x0250;
        break;
      case DriveState::kReadyToSwitchOn:
        sw_ = 0x0231;
        break;
      case DriveState::kSwitchedOn:
        sw_ = 0x0233;
        break;
      case DriveState::kOperationEnabled:
        sw_ = 0x0237;
        break;
      case DriveState::kQuickStopActive:
        sw_ = 0x0217;
        break;
      default:
        break;
    }
  }
  std::uint16_t sw_ = 0x0250;
  std::uint16_t last_ = 0;
};

// Runs the master against the drive until the goal is reached; returns the controlwords sent.
std::vector<std::uint16_t> walk(FakeDrive& d, DriveGoal goal, std::uint16_t& cw, int max_cycles = 10) {
  std::vector<std::uint16_t> sent;
  for (int i = 0; i < max_cycles && !goal_reached(decode_statusword(d.statusword()), goal); ++i) {
    cw = next_controlword(decode_statusword(d.statusword()), goal, cw);
    sent.push_back(cw);
    d.command(cw);
  }
  return sent;
}

TEST(Cia402, WalkFromSwitchOnDisabledToOperationEnabled) {
  FakeDrive d;
  std::uint16_t cw = 0;
  const auto sent = walk(d, DriveGoal::kEnableOperation, cw);
  EXPECT_EQ(sent, (std::vector<std::uint16_t>{0x06, 0x07, 0x0F}));  // shutdown, switch on, enable operation
  EXPECT_EQ(decode_statusword(d.statusword()), DriveState::kOperationEnabled);
  // Holding there keeps sending enable operation.
  EXPECT_EQ(next_controlword(DriveState::kOperationEnabled, DriveGoal::kEnableOperation, cw), 0x0F);
}

TEST(Cia402, FaultNeedsAnExplicitResetThenWalksBack) {
  FakeDrive d;
  std::uint16_t cw = 0;
  walk(d, DriveGoal::kEnableOperation, cw);
  d.trip();
  // Enable alone never resets a fault.
  EXPECT_TRUE(walk(d, DriveGoal::kEnableOperation, cw, 5).size() == 5);
  EXPECT_EQ(cw, 0x00);
  EXPECT_EQ(decode_statusword(d.statusword()), DriveState::kFault);
  // Fault reset: a rising edge of bit 7.
  EXPECT_EQ(walk(d, DriveGoal::kFaultReset, cw), (std::vector<std::uint16_t>{0x80}));
  EXPECT_EQ(decode_statusword(d.statusword()), DriveState::kSwitchOnDisabled);
  EXPECT_EQ(walk(d, DriveGoal::kEnableOperation, cw), (std::vector<std::uint16_t>{0x06, 0x07, 0x0F}));
}

TEST(Cia402, FaultResetRepeatsTheEdgeWhileTheFaultPersists) {
  FakeDrive d;
  d.trip();
  d.fault_present = true;
  std::uint16_t cw = 0x80;  // bit 7 already high: the first command must drop it
  const auto sent = walk(d, DriveGoal::kFaultReset, cw, 5);
  EXPECT_EQ(sent, (std::vector<std::uint16_t>{0x00, 0x80, 0x00, 0x80, 0x00}));
  d.fault_present = false;
  EXPECT_EQ(walk(d, DriveGoal::kFaultReset, cw), (std::vector<std::uint16_t>{0x80}));
  EXPECT_TRUE(goal_reached(decode_statusword(d.statusword()), DriveGoal::kFaultReset));
  // Fault reaction active: wait with bit 7 low.
  EXPECT_EQ(next_controlword(DriveState::kFaultReactionActive, DriveGoal::kFaultReset, 0x80), 0x00);
}

TEST(Cia402, QuickStopAndDisable) {
  FakeDrive d;
  std::uint16_t cw = 0;
  walk(d, DriveGoal::kEnableOperation, cw);
  EXPECT_EQ(walk(d, DriveGoal::kQuickStop, cw), (std::vector<std::uint16_t>{0x02}));
  EXPECT_EQ(decode_statusword(d.statusword()), DriveState::kQuickStopActive);
  EXPECT_EQ(next_controlword(DriveState::kQuickStopActive, DriveGoal::kQuickStop, cw), 0x02);  // hold
  // Re-enabling from quick stop goes through Switch on disabled.
  EXPECT_EQ(walk(d, DriveGoal::kEnableOperation, cw), (std::vector<std::uint16_t>{0x00, 0x06, 0x07, 0x0F}));
  EXPECT_EQ(walk(d, DriveGoal::kDisable, cw), (std::vector<std::uint16_t>{0x00}));
  EXPECT_EQ(decode_statusword(d.statusword()), DriveState::kSwitchOnDisabled);
  for (DriveState s : {DriveState::kReadyToSwitchOn, DriveState::kSwitchedOn, DriveState::kOperationEnabled,
                       DriveState::kFault, DriveState::kUnknown})
    EXPECT_EQ(next_controlword(s, DriveGoal::kDisable, 0x0F), 0x00);
  EXPECT_TRUE(goal_reached(DriveState::kSwitchOnDisabled, DriveGoal::kQuickStop));
  EXPECT_FALSE(goal_reached(DriveState::kOperationEnabled, DriveGoal::kQuickStop));
}

TEST(Cia402, NoAllocation) {
  std::uint16_t cw = 0;
  int enabled = 0;
  test::NoAllocScope guard;
  for (std::uint32_t sw = 0; sw <= 0xFFFF; ++sw) {
    const DriveState s = decode_statusword(static_cast<std::uint16_t>(sw));
    cw = next_controlword(s, DriveGoal::kEnableOperation, cw);
    if (goal_reached(s, DriveGoal::kEnableOperation)) ++enabled;
    (void)to_string(s);
  }
  EXPECT_EQ(enabled, 0x10000 / 64);  // 6 bits fixed by the 0x6F mask: 1024 of 65536
}

}  // namespace
}  // namespace tensorhap::canopen
