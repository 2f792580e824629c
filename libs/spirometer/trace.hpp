// A recorded breathing trace, the CSV that tidal-spirometry's `file` backend replays and
// tidal-device-emulator serves (docs/spirometry.md):
//
//   time_s,volume_ml[,flow_ml_s]     a header line, then one row per sample
//   0.00,12.5
//   0.02,14.0
#pragma once

#include <cstddef>
#include <filesystem>
#include <vector>

#include "base/error.hpp"

namespace tidal::spirometer {

// A trace file that cannot be used: "FILE:LINE: what is wrong and what to write".
struct TraceError : Error {
  using Error::Error;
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

}  // namespace tidal::spirometer
