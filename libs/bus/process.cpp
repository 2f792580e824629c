#include "bus/process.hpp"

#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>
#include <atomic>

namespace tidal::bus {
namespace {

std::uint64_t pid_namespace_of_self() {
  struct stat st {};
  if (::stat("/proc/self/ns/pid", &st) != 0) return 0;
  return static_cast<std::uint64_t>(st.st_ino);
}

}  // namespace

ProcessId self_process() {
  // Cached, but per pid: a forked child is another process (the namespace stays the same).
  static std::atomic<std::uint32_t> cached_pid{0};
  static std::atomic<std::uint64_t> cached_namespace{0};
  const auto pid = static_cast<std::uint32_t>(::getpid());
  if (cached_pid.load(std::memory_order_relaxed) != pid) {
    cached_namespace.store(pid_namespace_of_self(), std::memory_order_relaxed);
    cached_pid.store(pid, std::memory_order_relaxed);
  }
  return {pid, cached_namespace.load(std::memory_order_relaxed)};
}

std::string describe(const ProcessId& id) {
  const std::uint64_t ours = self_process().pid_namespace;
  if (id.pid_namespace == 0 || ours == 0 || id.pid_namespace == ours)
    return fmt::format("process {}", id.pid);
  return fmt::format("process {} of another PID namespace (pid:[{}])", id.pid, id.pid_namespace);
}

}  // namespace tidal::bus
