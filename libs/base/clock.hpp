// The two clocks Tidal reads, in nanoseconds as the messages carry them:
//
//   msg.header.stamp_ns = tidal::realtime_ns();      // wall time, comparable across processes
//   const std::uint64_t start = tidal::monotonic_ns();  // intervals and deadlines
//
// Both are one clock_gettime (vDSO: no system call), never throw and allocate nothing, so any
// thread may call them on a hot path.
#pragma once

#include <cerrno>
#include <cstdint>
#include <ctime>

namespace tidal {

// CLOCK_REALTIME: what every Header.stamp_ns holds (ARCHITECTURE §4).
inline std::uint64_t realtime_ns() {
  timespec now{};
  ::clock_gettime(CLOCK_REALTIME, &now);
  return std::uint64_t(now.tv_sec) * 1'000'000'000u + std::uint64_t(now.tv_nsec);
}

// CLOCK_MONOTONIC: for intervals, deadlines and timeouts; never jumps with the wall clock.
inline std::uint64_t monotonic_ns() {
  timespec now{};
  ::clock_gettime(CLOCK_MONOTONIC, &now);
  return std::uint64_t(now.tv_sec) * 1'000'000'000u + std::uint64_t(now.tv_nsec);
}

// Sleeps until `deadline_ns` on CLOCK_MONOTONIC and returns the time it woke: with
// clock_nanosleep (TIMER_ABSTIME) to `spin_ns` before the deadline, then reading the clock to
// it. A VM's timer wake-ups come late (here p99 ≈ 0.4 ms even at SCHED_FIFO); the spin takes
// that lateness out of a periodic loop for spin_ns of CPU a period. Allocates nothing.
inline std::uint64_t sleep_until_ns(std::uint64_t deadline_ns, std::uint64_t spin_ns = 0) {
  const std::uint64_t wake_ns = deadline_ns > spin_ns ? deadline_ns - spin_ns : 0;
  const timespec wake{time_t(wake_ns / 1'000'000'000u), long(wake_ns % 1'000'000'000u)};
  while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, nullptr) == EINTR) {
  }
  std::uint64_t now = monotonic_ns();
  while (now < deadline_ns) now = monotonic_ns();
  return now;
}

}  // namespace tidal
