// Running a station: its tasks in order, then its processes, each once those it comes `after`
// are ready; watching them (restarts with back-off, readiness seen on the bus); stopping them
// in reverse order, SIGINT → SIGTERM → SIGKILL at each one's timeouts.
//
//   Supervisor supervisor(station, {.table = ::isatty(STDOUT_FILENO) != 0});
//   const int code = supervisor.run(cli::interrupted);   // 0: everything stopped cleanly
//
// Every child is in its own process group, and the kernel kills it when the launcher dies,
// even by SIGKILL. Each process's output goes, line by line, to <run_dir>/<name>.log and to
// the launcher's stdout as "[name] line" (or, with `table`, to a live status table instead).
// Each change of a process's state is published on /station/status (ProcessStatus). Segments
// whose publisher died are removed at the end, so that nothing is left in /dev/shm.
// One Supervisor per process, run from the main thread (child.hpp says why).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdio>
#include <memory>

#include "launch/station.hpp"

namespace tidal::launch {

struct SupervisorOptions {
  bool table = false;        // a live status table instead of prefixed lines
  Milliseconds duration{0};  // stop this long after the station started; 0: on a signal
  std::FILE* out = stdout;   // where lines and the table go
};

class Supervisor {
 public:
  Supervisor(Station station, SupervisorOptions options);
  ~Supervisor();  // kills what still runs
  Supervisor(const Supervisor&) = delete;
  Supervisor& operator=(const Supervisor&) = delete;

  // Runs the station until `stop` is set, `duration` is over, or a required process has ended
  // for good; then stops it. 0 when every task succeeded and every process stopped cleanly
  // (no SIGKILL needed, none failed), 1 otherwise. Throws LaunchError when the run folder
  // cannot be made.
  int run(const std::atomic<bool>& stop);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace tidal::launch
