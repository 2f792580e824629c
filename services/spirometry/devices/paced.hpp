// Waiting for a sample that is due at a given time, for backends that pace themselves
// (sim, file, modbus polls): the one rule of Device::read's timeout in one place.
#pragma once

#include <chrono>
#include <cstdint>
#include <thread>

#include "base/clock.hpp"

namespace tidal::services::spirometry {

// Sleeps until `due` and returns true, or, when `due` is further away than `timeout`, sleeps
// `timeout` and returns false (the caller answers nullopt: nothing came in time).
inline bool wait_until_due(std::chrono::steady_clock::time_point due,
                           std::chrono::milliseconds timeout) {
  const auto now = std::chrono::steady_clock::now();
  if (due - now > timeout) {
    std::this_thread::sleep_for(timeout);
    return false;
  }
  std::this_thread::sleep_until(due);
  return true;
}

inline std::chrono::steady_clock::duration period_of(double rate_hz) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(1.0 / rate_hz));
}

}  // namespace tidal::services::spirometry
