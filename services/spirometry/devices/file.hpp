// `file`: replays a CSV breathing trace with its own timing (docs/spirometry.md). The same
// reader serves tidal-device-emulator's --trace.
//
//   time_s,volume_ml[,flow_ml_s]     a header line, then one row per sample
//   0.00,12.5
//   0.02,14.0
#pragma once

#include <chrono>
#include <filesystem>
#include <stdexcept>
#include <vector>

#include "services/spirometry/config.hpp"
#include "services/spirometry/device.hpp"

namespace tidal::services::spirometry {

// A trace file that cannot be used: "FILE:LINE: what is wrong and what to write".
struct TraceError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Trace {
  std::vector<double> time_s;  // strictly increasing
  std::vector<double> volume_ml;
  std::vector<double> flow_ml_s;  // empty when the file has no flow column (ignored by `file`)
  double duration_s() const;      // first to last sample plus one mean interval: a loop's length
  double rate_hz() const;         // samples per second, from the mean interval
  // The row that holds at `t_s` after the first sample (zero-order hold), looping.
  std::size_t row_at(double t_s) const;
};

// Reads and checks a trace: a header, at least two rows, finite numbers, increasing times.
// Throws TraceError naming the file and line.
Trace read_trace(const std::filesystem::path& path);

class FileDevice : public Device {
 public:
  // Reads the trace; throws TraceError.
  explicit FileDevice(const FileSettings& settings);
  void open() override;
  std::optional<Reading> read(std::chrono::milliseconds timeout) override;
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
