// The two clocks Tidal reads, in nanoseconds as the messages carry them:
//
//   msg.header.stamp_ns = tidal::realtime_ns();      // wall time, comparable across processes
//   const std::uint64_t start = tidal::monotonic_ns();  // intervals and deadlines
//
// Both are one clock_gettime (vDSO: no system call), never throw and allocate nothing, so any
// thread may call them on a hot path.
#pragma once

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

}  // namespace tidal
