// tidal-device-emulator's fault schedule: `--fault KIND[=VALUE]@START+DURATION`, times from
// the emulator's "ready", e.g. silent@5s+2s, delay=300ms@2s+1s, garbage@9s+500ms,
// disconnect@3s+2s. Fixed times make fault tests deterministic.
#pragma once

#include <chrono>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "base/error.hpp"

namespace tidal::tools::device_emulator {

struct FaultSpecError : Error {
  using Error::Error;
};

enum class FaultKind {
  silent,      // requests are read and never answered
  delay,       // every answer waits `delay` longer
  garbage,     // answers are replaced by noise of their length that no master can accept
  disconnect,  // TCP: the connection is closed and nobody listens; RTU: as silent
};

struct Fault {
  FaultKind kind = FaultKind::silent;
  std::chrono::milliseconds start{0};
  std::chrono::milliseconds duration{0};
  std::chrono::milliseconds delay{0};  // FaultKind::delay only
  bool active_at(std::chrono::milliseconds t) const { return t >= start && t < start + duration; }
};

// Throws FaultSpecError saying what is wrong and showing the form.
Fault parse_fault(std::string_view spec);

// The fault in effect at `t` (the first listed, when they overlap).
std::optional<Fault> fault_at(const std::vector<Fault>& faults, std::chrono::milliseconds t);

}  // namespace tidal::tools::device_emulator
