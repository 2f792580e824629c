#include "bus/process.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

namespace tidal::bus {
namespace {

TEST(Owner, NamesThisProcessAndItIsAlive) {
  Owner me = self_owner();
  EXPECT_EQ(pid_of(me), ::getpid());
  EXPECT_TRUE(is_alive(me));
  EXPECT_FALSE(is_alive(kNoOwner));
}

TEST(Owner, ADeadChildIsNotAlive) {
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  pid_t child = ::fork();
  if (child == 0) {
    Owner owner = self_owner();
    (void)!::write(pipe_fds[1], &owner, sizeof owner);
    ::_exit(0);
  }
  Owner owner = 0;
  ASSERT_EQ(::read(pipe_fds[0], &owner, sizeof owner), static_cast<ssize_t>(sizeof owner));
  EXPECT_EQ(pid_of(owner), child);
  int status = 0;
  ::waitpid(child, &status, 0);
  EXPECT_FALSE(is_alive(owner));
  ::close(pipe_fds[0]);
  ::close(pipe_fds[1]);
}

TEST(Owner, AReusedPidWithAnotherStartTimeIsNotTheSameProcess) {
  Owner me = self_owner();
  Owner same_pid_other_start = me ^ (Owner{1} << 40);
  EXPECT_FALSE(is_alive(same_pid_other_start));
}

}  // namespace
}  // namespace tidal::bus
