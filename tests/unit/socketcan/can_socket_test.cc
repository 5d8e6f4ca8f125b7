// CanSocket on this host: the kernel has no AF_CAN, so construction must fail with one clear line naming the
// interface, the call and the errno. A bad config fails earlier, before any system call. (tests/hil runs the
// socket for real on vcan0 inside user-mode Linux.)
#include "tensorhap/socketcan/can_socket.h"

#include <sys/socket.h>
#include <unistd.h>

#include <stdexcept>
#include <string>
#include <type_traits>

#include <gtest/gtest.h>

namespace tensorhap::socketcan {
namespace {

bool host_has_af_can() {
  const int fd = ::socket(PF_CAN, SOCK_RAW, 1 /* CAN_RAW */);
  if (fd < 0) return false;
  ::close(fd);
  return true;
}

TEST(CanSocket, IsMovableNotCopyable) {
  static_assert(!std::is_copy_constructible_v<CanSocket>);
  static_assert(!std::is_copy_assignable_v<CanSocket>);
  static_assert(std::is_nothrow_move_constructible_v<CanSocket>);
  static_assert(std::is_nothrow_move_assignable_v<CanSocket>);
}

TEST(CanSocket, ThrowsAClearMessageWithoutSocketCan) {
  if (host_has_af_can()) GTEST_SKIP() << "this kernel has SocketCAN; the HIL test covers CanSocket here";
  SocketConfig c;
  c.interface = "vcan7";
  try {
    CanSocket s(c);
    FAIL() << "constructed a CAN socket on a kernel without AF_CAN";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    EXPECT_EQ(m.rfind("socketcan: vcan7: socket(PF_CAN, SOCK_RAW, CAN_RAW): ", 0), 0U) << m;
    EXPECT_NE(m.find("EAFNOSUPPORT"), std::string::npos) << m;
  }
}

TEST(CanSocket, BadConfigThrowsBeforeAnySystemCall) {
  SocketConfig c;
  c.filters = {{0x181, 0x780}};
  EXPECT_THROW(CanSocket{c}, std::invalid_argument);
  c.filters.clear();
  c.interface = "";
  EXPECT_THROW(CanSocket{c}, std::invalid_argument);
}

}  // namespace
}  // namespace tensorhap::socketcan
