#include "tools/device_emulator/faults.hpp"

#include <charconv>
#include <string>

namespace tidal::tools::device_emulator {

namespace {

constexpr std::string_view kForm =
    "write KIND[=DELAY]@START+DURATION, e.g. silent@5s+2s, delay=300ms@2s+1s, garbage@9s+1s, "
    "disconnect@3s+2s (times in s or ms)";

// "5s", "1.5s", "300ms".
std::chrono::milliseconds parse_time(std::string_view text, std::string_view spec) {
  double scale = 0;
  if (text.ends_with("ms")) {
    scale = 1;
    text.remove_suffix(2);
  } else if (text.ends_with("s")) {
    scale = 1000;
    text.remove_suffix(1);
  }
  double value = -1;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (scale == 0 || error != std::errc() || end != text.data() + text.size() || value < 0)
    throw FaultSpecError("--fault " + std::string(spec) + ": \"" + std::string(text) +
                         "\" is not a time: " + std::string(kForm));
  return std::chrono::milliseconds(static_cast<long long>(value * scale + 0.5));
}

}  // namespace

Fault parse_fault(std::string_view spec) {
  const std::size_t at = spec.find('@'), plus = spec.find('+', at);
  if (at == std::string_view::npos || plus == std::string_view::npos)
    throw FaultSpecError("--fault " + std::string(spec) + ": " + std::string(kForm));
  std::string_view kind = spec.substr(0, at);
  std::string_view value;
  if (const std::size_t equals = kind.find('='); equals != std::string_view::npos) {
    value = kind.substr(equals + 1);
    kind = kind.substr(0, equals);
  }
  Fault fault;
  if (kind == "silent")
    fault.kind = FaultKind::silent;
  else if (kind == "delay")
    fault.kind = FaultKind::delay;
  else if (kind == "garbage")
    fault.kind = FaultKind::garbage;
  else if (kind == "disconnect")
    fault.kind = FaultKind::disconnect;
  else
    throw FaultSpecError("--fault " + std::string(spec) + ": unknown kind \"" + std::string(kind) +
                         "\": give silent, delay, garbage or disconnect");
  if ((fault.kind == FaultKind::delay) != !value.empty())
    throw FaultSpecError("--fault " + std::string(spec) +
                         ": delay needs its time (delay=300ms@...), the other kinds take none");
  if (!value.empty()) fault.delay = parse_time(value, spec);
  fault.start = parse_time(spec.substr(at + 1, plus - at - 1), spec);
  fault.duration = parse_time(spec.substr(plus + 1), spec);
  return fault;
}

std::optional<Fault> fault_at(const std::vector<Fault>& faults, std::chrono::milliseconds t) {
  for (const Fault& fault : faults)
    if (fault.active_at(t)) return fault;
  return std::nullopt;
}

}  // namespace tidal::tools::device_emulator
