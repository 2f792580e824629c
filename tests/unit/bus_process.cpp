#include "bus/process.hpp"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

namespace tidal::bus {
namespace {

TEST(ProcessId, NamesThisProcessAndItsPidNamespace) {
  const ProcessId me = self_process();
  EXPECT_EQ(me.pid, static_cast<std::uint32_t>(::getpid()));
  struct stat st {};
  ASSERT_EQ(::stat("/proc/self/ns/pid", &st), 0);
  EXPECT_EQ(me.pid_namespace, st.st_ino);
  EXPECT_EQ(describe(me), fmt::format("process {}", ::getpid()));
}

TEST(ProcessId, IsLookedUpAgainInAForkedChild) {
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  (void)self_process();  // cached in the parent first
  const pid_t child = ::fork();
  if (child == 0) {
    const std::uint32_t pid = self_process().pid;
    (void)!::write(pipe_fds[1], &pid, sizeof pid);
    ::_exit(0);
  }
  std::uint32_t seen = 0;
  ASSERT_EQ(::read(pipe_fds[0], &seen, sizeof seen), static_cast<ssize_t>(sizeof seen));
  EXPECT_EQ(seen, static_cast<std::uint32_t>(child));
  ::waitpid(child, nullptr, 0);
  ::close(pipe_fds[0]);
  ::close(pipe_fds[1]);
}

TEST(ProcessId, OfAnotherPidNamespaceSaysSo) {
  ProcessId other{1, self_process().pid_namespace + 1};
  EXPECT_EQ(describe(other),
            fmt::format("process 1 of another PID namespace (pid:[{}])", other.pid_namespace));
}

}  // namespace
}  // namespace tidal::bus
