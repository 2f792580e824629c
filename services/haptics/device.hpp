// The interface every haptic device backend implements (devices/*.cpp). The loop reads a
// device once a tick and sends it a force; when opening throws a DeviceError or a read or a
// command fails, the loop zeroes the force, flags the fault and hands the device to its
// reconnect thread, which closes it and reopens it every reconnect_ms. read() and
// command_force() never throw and, on success, never allocate: they run in the 1 kHz tick.
// One thread at a time uses a device (the service hands it over with an atomic flag).
#pragma once

#include <cstdint>
#include <glm/glm.hpp>
#include <optional>
#include <string>

#include "base/error.hpp"
#include "base/result.hpp"

namespace tidal::services::haptics {

// The device failed: not there, no answer, an answer that makes no sense. The message names
// the device (its describe()) and what to check.
struct DeviceError : Error {
  using Error::Error;
};

struct DeviceReading {
  glm::dvec3 position_mm{0.0};  // stylus tip, device frame
  std::uint32_t buttons = 0;
  std::uint64_t seq = 0;     // the device's own sequence number; 0: it has none
  bool motor_fault = false;  // the device says its motors are off for a fault
};

class Device {
 public:
  virtual ~Device() = default;
  // Connects. Throws DeviceError.
  virtual void open() = 0;
  // The newest reading since the last call without waiting; nullopt when none came (the loop
  // keeps the last one until the device's timeout); a failure saying what to check.
  virtual Result<std::optional<DeviceReading>> read() = 0;
  // The force for the device to render, device frame; `answers` is the seq of the reading it
  // was computed from. Devices without force ignore it.
  virtual Status command_force(const glm::dvec3& force_n, std::uint64_t answers) = 0;
  virtual void close() noexcept = 0;
  // For messages: backend and address, e.g. "serial /dev/ttyACM0".
  virtual std::string describe() const = 0;
  virtual bool has_force() const = 0;
};

}  // namespace tidal::services::haptics
