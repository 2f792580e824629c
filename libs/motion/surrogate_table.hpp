// The surrogate signal of a 4D CT, one row per phase, as `tidal phantom` writes it and
// `tidal model fit` reads it: surrogate.csv with a header row naming the columns
//   phase,time_s,volume_ml,flow_ml_s,reference
// in any order (other columns are ignored). `reference` is 1 on the reference phase (maximum
// inhalation) and 0 or empty elsewhere; without the column, the phase of largest volume is it.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "base/error.hpp"
#include "motion/breathing_state.hpp"

namespace tidal::motion {

// A table that cannot be read: "<file>:<line>: <problem>; <what to do>".
struct SurrogateTableError : Error {
  using Error::Error;
};

struct SurrogatePhase {
  int phase = 0;
  double time_s = 0;
  BreathingState state;
};

struct SurrogateTable {
  std::vector<SurrogatePhase> phases;  // sorted by phase number, which runs 0, 1, …, N-1
  int reference_phase = 0;

  std::vector<BreathingState> states() const;
};

// Throws SurrogateTableError: missing file or column, a value that is not a finite number,
// phase numbers that are not 0..N-1 each once, more than one reference.
SurrogateTable read_surrogate_table(const std::filesystem::path& csv);

}  // namespace tidal::motion
