// Which process owns a publisher or a reader entry, robust against pid reuse.
#pragma once

#include <sys/types.h>
#include <cstdint>

namespace tidal::bus {

// A process identity packed in one word so that it can be claimed with one CAS:
// low 32 bits the pid, high 32 bits the low bits of its start time (clock ticks since
// boot, /proc/<pid>/stat field 22). A reused pid has another start time.
using Owner = std::uint64_t;
inline constexpr Owner kNoOwner = 0;

Owner self_owner();
inline pid_t pid_of(Owner owner) {
  return static_cast<pid_t>(owner & 0xffffffffu);
}

// True while the process that `owner` names runs (not a zombie, not a reused pid).
bool is_alive(Owner owner);

}  // namespace tidal::bus
