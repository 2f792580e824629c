#include "bus/process.hpp"

#include <fcntl.h>
#include <unistd.h>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>

namespace tidal::bus {
namespace {

// Start time and state of `pid` from /proc/<pid>/stat; false if it has no such entry.
bool read_stat(pid_t pid, std::uint64_t& start_ticks, char& state) {
  char path[64];
  std::snprintf(path, sizeof path, "/proc/%d/stat", static_cast<int>(pid));
  int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  char buffer[1024];
  ssize_t n = ::read(fd, buffer, sizeof buffer - 1);
  ::close(fd);
  if (n <= 0) return false;
  buffer[n] = '\0';
  // The command name (field 2) may hold spaces and parentheses: parse after the last ')'.
  const char* rest = std::strrchr(buffer, ')');
  if (rest == nullptr) return false;
  unsigned long long start = 0;
  // Fields from 3 on: state, then 18 numbers, then starttime (field 22).
  if (std::sscanf(rest + 2,
                  "%c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %*u %*u %*d %*d %*d %*d %*d %*d %llu",
                  &state, &start) != 2)
    return false;
  start_ticks = start;
  return true;
}

Owner pack(pid_t pid, std::uint64_t start_ticks) {
  return (start_ticks << 32) | static_cast<std::uint32_t>(pid);
}

}  // namespace

Owner self_owner() {
  // Cached, but per pid: a forked child is another process with its own identity.
  static std::atomic<Owner> cached{kNoOwner};
  const pid_t pid = ::getpid();
  Owner owner = cached.load(std::memory_order_relaxed);
  if (owner != kNoOwner && pid_of(owner) == pid) return owner;
  std::uint64_t start = 0;
  char state = 0;
  read_stat(pid, start, state);
  owner = pack(pid, start);
  cached.store(owner, std::memory_order_relaxed);
  return owner;
}

bool is_alive(Owner owner) {
  if (owner == kNoOwner) return false;
  pid_t pid = pid_of(owner);
  if (::kill(pid, 0) != 0 && errno == ESRCH) return false;
  std::uint64_t start = 0;
  char state = 0;
  if (!read_stat(pid, start, state)) return false;
  if (state == 'Z' || state == 'X') return false;
  return pack(pid, start) == owner;
}

}  // namespace tidal::bus
