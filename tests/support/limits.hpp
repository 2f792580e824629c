// Work under resource limits, as `ulimit -f` or `ulimit -v` would set them: in a forked child
// (a library call) or a command run to its end. SIGXFSZ is ignored there, so that a write past
// the file size limit fails with EFBIG, as under a service manager or Python, instead of
// killing the process before it can report anything.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/child_process.hpp"

namespace tidal::testing {

// AddressSanitizer reserves terabytes of address space: RLIMIT_AS cannot work under it.
#if defined(__SANITIZE_ADDRESS__)
inline constexpr bool kAddressSpaceCanBeLimited = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
inline constexpr bool kAddressSpaceCanBeLimited = false;
#else
inline constexpr bool kAddressSpaceCanBeLimited = true;
#endif
#else
inline constexpr bool kAddressSpaceCanBeLimited = true;
#endif

struct Limits {
  rlim_t file_size_bytes = RLIM_INFINITY;  // RLIMIT_FSIZE
  // RLIMIT_AS: this much more address space than the child has when it starts.
  rlim_t more_address_space_bytes = RLIM_INFINITY;
};

// Address space in use by this process now, in bytes.
inline rlim_t address_space_in_use() {
  std::ifstream statm("/proc/self/statm");
  rlim_t pages = 0;
  statm >> pages;
  return pages * static_cast<rlim_t>(::sysconf(_SC_PAGESIZE));
}

// In the child, between fork and exec or the work: only system calls.
inline void apply_limits(const Limits& limits, rlim_t address_space) {
  std::signal(SIGXFSZ, SIG_IGN);
  if (limits.file_size_bytes != RLIM_INFINITY) {
    const rlimit size{limits.file_size_bytes, limits.file_size_bytes};
    ::setrlimit(RLIMIT_FSIZE, &size);
  }
  if (limits.more_address_space_bytes != RLIM_INFINITY) {
    const rlimit space{address_space + limits.more_address_space_bytes,
                       address_space + limits.more_address_space_bytes};
    ::setrlimit(RLIMIT_AS, &space);
  }
}

// Runs `work` in a forked child under `limits`; returns its exit code (what `work` returned),
// or -signal if a signal ended it.
inline int in_limited_child(const Limits& limits, const std::function<int()>& work) {
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    apply_limits(limits, address_space_in_use());
    ::_exit(work());
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

// Runs a command to its end under `limits`, with `environment` ("NAME=value") added to this
// process's; returns its exit code and what it printed (stdout and stderr together).
inline Result run_limited(std::vector<std::string> argv, const Limits& limits,
                          const std::vector<std::string>& environment = {},
                          std::chrono::milliseconds timeout = std::chrono::seconds(120)) {
  std::vector<char*> args;
  for (std::string& arg : argv) args.push_back(arg.data());
  args.push_back(nullptr);
  std::vector<std::string> variables(environment);
  for (char** entry = environ; *entry; ++entry) variables.emplace_back(*entry);
  std::vector<char*> env;
  for (std::string& variable : variables) env.push_back(variable.data());
  env.push_back(nullptr);

  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe failed");
  const rlim_t address_space = address_space_in_use();
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    ::dup2(fds[1], STDOUT_FILENO);
    ::dup2(fds[1], STDERR_FILENO);
    apply_limits(limits, address_space);
    ::execve(args[0], args.data(), env.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  std::string output;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    pollfd ready{fds[0], POLLIN, 0};
    const int got = left.count() > 0 ? ::poll(&ready, 1, static_cast<int>(left.count())) : 0;
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) {  // the timeout passed
      ::kill(pid, SIGKILL);
      break;
    }
    char chunk[4096];
    const ssize_t n = ::read(fds[0], chunk, sizeof chunk);
    if (n <= 0) break;
    output.append(chunk, static_cast<std::size_t>(n));
  }
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status), output};
}

}  // namespace tidal::testing
