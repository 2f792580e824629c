// Who a process is, as far as people need to know: its pid as its own PID namespace numbers it,
// and which namespace that is. Whether a process is alive is never decided from this: it is the
// kernel's lock on the segment (segment.hpp), which works across PID namespaces.
#pragma once

#include <cstdint>
#include <string>

namespace tidal::bus {

struct ProcessId {
  std::uint32_t pid = 0;
  std::uint64_t pid_namespace = 0;  // inode of /proc/self/ns/pid; 0 where it cannot be read
};

// This process, looked up again after a fork.
ProcessId self_process();

// "process 1234", or "process 1 of another PID namespace (pid:[4026532311])" when `id` was
// recorded in a namespace other than ours, where its pid means nothing here.
std::string describe(const ProcessId& id);

}  // namespace tidal::bus
