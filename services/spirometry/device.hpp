// The interface every breathing-device backend implements (devices/*.cpp). The service opens
// a device, reads it at its own rate, and when opening throws a DeviceError or a read fails it
// closes the device and reopens it with back-off; a device never has to recover by itself. A
// read, once a sample, never throws: its failure is a Result. One thread uses a device.
#pragma once
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "base/error.hpp"
#include "base/result.hpp"
#include "spirometer/calibration.hpp"

namespace tidal::services::spirometry {

// The device failed: not there, no answer, an answer that makes no sense. The message names
// the device (its describe()) and what to check.
struct DeviceError : Error {
  using Error::Error;
};

using spirometer::Quantity;  // a volume, or a flow the service integrates

struct Reading {
  double raw = 0;              // the device's value in its own units, before calibration
  std::uint64_t stamp_ns = 0;  // CLOCK_REALTIME when it was sampled
  std::uint32_t quality = 0;   // msg::SurrogateSample::QUALITY_* the device itself knows,
                               // e.g. OUT_OF_RANGE when a camera's marker left the image
};

class Device {
 public:
  virtual ~Device() = default;
  // Connects. Throws DeviceError.
  virtual void open() = 0;
  // The next value, waiting at most `timeout`; nullopt when none came in time (the service
  // flags that as stale); a failure saying what to check when the device failed. Never throws.
  virtual Result<std::optional<Reading>> read(std::chrono::milliseconds timeout) = 0;
  virtual void close() noexcept = 0;
  // For messages: backend and address, e.g. "modbus-rtu /dev/ttyUSB0 slave 1".
  virtual std::string describe() const = 0;
  virtual std::string source() const = 0;  // SurrogateSample.source: modbus-rtu, hid, ...
  virtual Quantity quantity() const = 0;
  virtual double rate_hz() const = 0;  // expected samples per second
};

}  // namespace tidal::services::spirometry
