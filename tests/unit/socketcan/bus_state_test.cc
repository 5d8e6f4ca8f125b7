// BusStateMachine: transitions driven by synthetic error frames, as can-dev would send them.
#include "tensorhap/socketcan/bus_state.h"

#include <linux/can.h>
#include <linux/can/error.h>

#include <gtest/gtest.h>

#include "malloc_guard.h"

namespace tensorhap::socketcan {
namespace {

ErrorFrame crtl(std::uint8_t bits) {
  ErrorFrame e;
  e.classes = CAN_ERR_CRTL;
  e.controller = bits;
  return e;
}
ErrorFrame cls(std::uint32_t classes) {
  ErrorFrame e;
  e.classes = classes;
  return e;
}

TEST(BusStateMachine, StartsErrorActive) {
  BusStateMachine m;
  EXPECT_EQ(m.state(), BusState::kErrorActive);
  EXPECT_TRUE(m.can_send());
  EXPECT_EQ(m.bus_off_count(), 0U);
  EXPECT_EQ(m.transition_count(), 0U);
}

TEST(BusStateMachine, EscalationToBusOffAndRestart) {
  BusStateMachine m;
  EXPECT_TRUE(m.on_error_frame(crtl(CAN_ERR_CRTL_TX_WARNING)));
  EXPECT_EQ(m.state(), BusState::kWarning);
  EXPECT_TRUE(m.on_error_frame(crtl(CAN_ERR_CRTL_RX_PASSIVE)));
  EXPECT_EQ(m.state(), BusState::kPassive);
  EXPECT_TRUE(m.on_error_frame(cls(CAN_ERR_BUSOFF)));
  EXPECT_EQ(m.state(), BusState::kBusOff);
  EXPECT_FALSE(m.can_send());
  EXPECT_EQ(m.bus_off_count(), 1U);
  EXPECT_TRUE(m.on_error_frame(cls(CAN_ERR_RESTARTED)));
  EXPECT_EQ(m.state(), BusState::kRestarted);
  EXPECT_TRUE(m.can_send());
  EXPECT_EQ(m.restart_count(), 1U);
  m.acknowledge_restart();
  EXPECT_EQ(m.state(), BusState::kErrorActive);
  EXPECT_EQ(m.transition_count(), 5U);
  m.acknowledge_restart();  // no effect outside kRestarted
  EXPECT_EQ(m.transition_count(), 5U);
}

TEST(BusStateMachine, DeEscalationFollowsTheReportedLevel) {
  BusStateMachine m;
  (void)m.on_error_frame(crtl(CAN_ERR_CRTL_TX_PASSIVE));
  EXPECT_EQ(m.state(), BusState::kPassive);
  EXPECT_TRUE(m.on_error_frame(crtl(CAN_ERR_CRTL_TX_WARNING)));  // counters fell below 128
  EXPECT_EQ(m.state(), BusState::kWarning);
  EXPECT_TRUE(m.on_error_frame(crtl(CAN_ERR_CRTL_ACTIVE)));
  EXPECT_EQ(m.state(), BusState::kErrorActive);
  // kRestarted also ends with an explicit "back to active" from the controller.
  (void)m.on_error_frame(cls(CAN_ERR_BUSOFF));
  (void)m.on_error_frame(cls(CAN_ERR_RESTARTED));
  EXPECT_TRUE(m.on_error_frame(crtl(CAN_ERR_CRTL_ACTIVE)));
  EXPECT_EQ(m.state(), BusState::kErrorActive);
}

TEST(BusStateMachine, PassiveWinsOverWarningInOneFrame) {
  // can-dev sets the bits of both directions: tx warning + rx passive is passive.
  BusStateMachine m;
  (void)m.on_error_frame(crtl(CAN_ERR_CRTL_TX_WARNING | CAN_ERR_CRTL_RX_PASSIVE));
  EXPECT_EQ(m.state(), BusState::kPassive);
  // Bus-off wins over everything in the same frame.
  ErrorFrame e = crtl(CAN_ERR_CRTL_TX_PASSIVE);
  e.classes |= CAN_ERR_BUSOFF;
  (void)m.on_error_frame(e);
  EXPECT_EQ(m.state(), BusState::kBusOff);
}

TEST(BusStateMachine, RepeatedBusOffCountsOnce) {
  BusStateMachine m;
  EXPECT_TRUE(m.on_error_frame(cls(CAN_ERR_BUSOFF)));
  EXPECT_FALSE(m.on_error_frame(cls(CAN_ERR_BUSOFF)));
  EXPECT_EQ(m.bus_off_count(), 1U);
  (void)m.on_error_frame(cls(CAN_ERR_RESTARTED));
  (void)m.on_error_frame(cls(CAN_ERR_BUSOFF));
  EXPECT_EQ(m.bus_off_count(), 2U);
}

TEST(BusStateMachine, OtherErrorsDoNotChangeState) {
  BusStateMachine m;
  (void)m.on_error_frame(crtl(CAN_ERR_CRTL_RX_WARNING));
  const std::uint32_t others[] = {CAN_ERR_PROT, CAN_ERR_ACK,      CAN_ERR_LOSTARB,
                                  CAN_ERR_TRX,  CAN_ERR_BUSERROR, CAN_ERR_TX_TIMEOUT};
  for (std::uint32_t c : others) EXPECT_FALSE(m.on_error_frame(cls(c)));
  EXPECT_FALSE(m.on_error_frame(crtl(CAN_ERR_CRTL_RX_OVERFLOW)));  // overflow alone is no level
  EXPECT_FALSE(m.on_error_frame(crtl(CAN_ERR_CRTL_UNSPEC)));
  EXPECT_EQ(m.state(), BusState::kWarning);
  EXPECT_EQ(m.other_error_count(), std::size(others) + 2);
}

TEST(BusStateMachine, RecordsErrorCounters) {
  BusStateMachine m;
  ErrorFrame e = crtl(CAN_ERR_CRTL_TX_PASSIVE);
  e.classes |= CAN_ERR_CNT;
  e.has_error_counts = true;
  e.tx_error_count = 130;
  e.rx_error_count = 12;
  (void)m.on_error_frame(e);
  EXPECT_EQ(m.tx_error_count(), 130);
  EXPECT_EQ(m.rx_error_count(), 12);
  m.reset();
  EXPECT_EQ(m.state(), BusState::kErrorActive);
  EXPECT_EQ(m.tx_error_count(), 0);
}

TEST(BusStateMachine, Names) {
  EXPECT_STREQ(to_string(BusState::kErrorActive), "error-active");
  EXPECT_STREQ(to_string(BusState::kWarning), "error-warning");
  EXPECT_STREQ(to_string(BusState::kPassive), "error-passive");
  EXPECT_STREQ(to_string(BusState::kBusOff), "bus-off");
  EXPECT_STREQ(to_string(BusState::kRestarted), "restarted");
}

TEST(BusStateMachine, NoAllocation) {
  const ErrorFrame cycle[] = {crtl(CAN_ERR_CRTL_TX_WARNING), crtl(CAN_ERR_CRTL_TX_PASSIVE), cls(CAN_ERR_BUSOFF),
                              cls(CAN_ERR_RESTARTED),        crtl(CAN_ERR_CRTL_ACTIVE),     cls(CAN_ERR_PROT)};
  BusStateMachine m;
  {
    test::NoAllocScope guard;
    for (int i = 0; i < 1000; ++i) {
      for (const ErrorFrame& e : cycle) (void)m.on_error_frame(e);
      m.acknowledge_restart();
      (void)to_string(m.state());
    }
  }
  EXPECT_EQ(m.bus_off_count(), 1000U);
  EXPECT_EQ(m.state(), BusState::kErrorActive);
}

}  // namespace
}  // namespace tensorhap::socketcan
