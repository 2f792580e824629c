// Starting one supervised child: its own process group, killed by the kernel when the
// launcher dies (PR_SET_PDEATHSIG, even on SIGKILL), stdout and stderr into one pipe.
//
//   ChildProcess child = start_child(process, environment);   // throws LaunchError
//   ::poll({child.output, child.exit_fd}...);                // its lines; its end
//
// Only from the launcher's main thread: the kernel's death signal follows the thread that
// forked, so a child started from a thread that ends would be killed with it.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

#include "launch/station.hpp"

namespace tidal::launch {

struct ChildProcess {
  pid_t pid = 0;     // also its process group
  int output = -1;   // read end of its stdout and stderr (non-blocking)
  int exit_fd = -1;  // a pidfd, readable once it has ended; -1 where the kernel has none
};

// The environment a process starts with: the launcher's, then TIDAL_DOMAIN, TIDAL_REMAP,
// TIDAL_NAMESPACE and TIDAL_LINE_BUFFERED, then its own `env`.
std::vector<std::string> environment_of(const Process& process, const std::string& domain);

// Forks and executes `process`. A failed exec ends the child with exit code 127 after one
// line on its output saying why.
ChildProcess start_child(const Process& process, const std::vector<std::string>& environment);

// Closes the child's descriptors (not the process: wait for it first).
void close_child(ChildProcess& child);

}  // namespace tidal::launch
