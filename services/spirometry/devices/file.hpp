// `file`: replays a CSV breathing trace (spirometer/trace.hpp, the reader tidal-device-emulator's
// --trace uses too) with its own timing (docs/spirometry.md).
#pragma once

#include <chrono>

#include "services/spirometry/config.hpp"
#include "services/spirometry/device.hpp"
#include "spirometer/trace.hpp"

namespace tidal::services::spirometry {

using spirometer::read_trace;
using spirometer::Trace;
using spirometer::TraceError;

class FileDevice : public Device {
 public:
  // Reads the trace; throws TraceError.
  explicit FileDevice(const FileSettings& settings);
  void open() override;
  Result<std::optional<Reading>> read(std::chrono::milliseconds timeout) override;
  void close() noexcept override {}
  std::string describe() const override;
  std::string source() const override { return "file"; }
  Quantity quantity() const override { return Quantity::volume; }
  double rate_hz() const override { return trace_.rate_hz(); }

 private:
  FileSettings settings_;
  Trace trace_;
  std::size_t row_ = 0;
  std::chrono::steady_clock::time_point start_{};  // when row 0 of this pass is due
};

}  // namespace tidal::services::spirometry
