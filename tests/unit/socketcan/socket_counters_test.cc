// The send / drop bookkeeping of CanSocket without a socket: the seam for the busy-fault logic (on vcan a full
// queue needs a rate-limiting qdisc, which only the HIL test sets up) and for SO_RXQ_OVFL wrap-around.
#include "tensorhap/socketcan/socket_counters.h"

#include <cerrno>

#include <gtest/gtest.h>

#include "malloc_guard.h"

namespace tensorhap::socketcan {
namespace {

TEST(SocketCounters, ErrnoMapping) {
  EXPECT_EQ(send_result_from_errno(EAGAIN), SendResult::kBusy);
  EXPECT_EQ(send_result_from_errno(EWOULDBLOCK), SendResult::kBusy);
  EXPECT_EQ(send_result_from_errno(ENOBUFS), SendResult::kBusy);
  EXPECT_EQ(send_result_from_errno(ENETDOWN), SendResult::kDown);
  EXPECT_EQ(send_result_from_errno(EINVAL), SendResult::kError);
  EXPECT_EQ(send_result_from_errno(ENXIO), SendResult::kError);
  EXPECT_STREQ(to_string(SendResult::kBusy), "busy");
  EXPECT_STREQ(to_string(SendResult::kDown), "interface down");
  EXPECT_STREQ(to_string(ReceiveResult::kErrorFrame), "error frame");
  EXPECT_STREQ(to_string(ReceiveResult::kNone), "none");
}

TEST(SocketCounters, BusyStreakBecomesFaultAndClearsOnSent) {
  SocketCounters c;
  constexpr std::uint64_t kStreak = 3;
  EXPECT_FALSE(count_send(SendResult::kSent, kStreak, c));
  EXPECT_FALSE(count_send(SendResult::kBusy, kStreak, c));
  EXPECT_FALSE(count_send(SendResult::kBusy, kStreak, c));
  EXPECT_TRUE(count_send(SendResult::kBusy, kStreak, c));  // third in a row
  EXPECT_TRUE(count_send(SendResult::kBusy, kStreak, c));
  EXPECT_EQ(c.busy_streak, 4U);
  EXPECT_EQ(c.busy_faults, 1U);  // counted when the streak reaches the threshold, not on every busy after it
  // kDown and kError neither extend nor clear the streak: only a frame that went out does.
  EXPECT_TRUE(count_send(SendResult::kDown, kStreak, c));
  EXPECT_TRUE(count_send(SendResult::kError, kStreak, c));
  EXPECT_FALSE(count_send(SendResult::kSent, kStreak, c));
  EXPECT_EQ(c.busy_streak, 0U);
  EXPECT_EQ(c.longest_busy_streak, 4U);
  EXPECT_FALSE(count_send(SendResult::kBusy, kStreak, c));
  EXPECT_EQ(c.sent, 2U);
  EXPECT_EQ(c.busy, 5U);
  EXPECT_EQ(c.down, 1U);
  EXPECT_EQ(c.send_errors, 1U);
  EXPECT_EQ(c.longest_busy_streak, 4U);
  // A second streak that reaches the threshold counts another fault.
  (void)count_send(SendResult::kBusy, kStreak, c);
  (void)count_send(SendResult::kBusy, kStreak, c);
  EXPECT_EQ(c.busy_faults, 2U);
}

TEST(SocketCounters, StreakOfOne) {
  SocketCounters c;
  EXPECT_TRUE(count_send(SendResult::kBusy, 1, c));
  EXPECT_EQ(c.busy_faults, 1U);
}

TEST(SocketCounters, KernelDropsAcrossWrapAround) {
  SocketCounters c;
  count_kernel_drops(5, c);
  EXPECT_EQ(c.dropped, 5U);
  count_kernel_drops(5, c);  // the same total on the next frame: nothing new
  EXPECT_EQ(c.dropped, 5U);
  count_kernel_drops(0xFFFFFFF0U, c);
  EXPECT_EQ(c.dropped, 0xFFFFFFF0ULL);
  count_kernel_drops(0x10, c);  // wrapped: 0x20 more
  EXPECT_EQ(c.dropped, 0x100000010ULL);
  EXPECT_EQ(c.kernel_drops_raw, 0x10U);
}

TEST(SocketCounters, NoAllocation) {
  SocketCounters c;
  {
    test::NoAllocScope guard;
    for (std::uint32_t i = 0; i < 10000; ++i) {
      (void)count_send(send_result_from_errno((i % 7) == 0 ? 0 : ENOBUFS), 10, c);
      if ((i % 5) == 0) (void)count_send(SendResult::kSent, 10, c);
      count_kernel_drops(i / 3, c);
    }
  }
  EXPECT_EQ(c.dropped, 9999U / 3);
  EXPECT_GT(c.busy, 0U);
}

}  // namespace
}  // namespace tensorhap::socketcan
