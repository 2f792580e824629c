#include "services/haptics/devices/sim.hpp"

#include <cmath>

namespace tidal::services::haptics {

glm::dvec3 SimDevice::position_at(double time_s) const {
  double total_s = 0;  // one pass through the moves
  glm::dvec3 from = settings_.start_mm;
  for (const SimMove& move : settings_.moves) {
    total_s += glm::length(move.to_mm - from) / move.speed_mm_s + move.pause_s;
    from = move.to_mm;
  }
  double t = time_s;
  if (settings_.loop && total_s > 0) t = std::fmod(t, total_s);
  from = settings_.start_mm;
  for (const SimMove& move : settings_.moves) {
    const double travel_s = glm::length(move.to_mm - from) / move.speed_mm_s;
    if (t < travel_s) return from + (move.to_mm - from) * (t / travel_s);
    t -= travel_s + move.pause_s;
    if (t < 0) return move.to_mm;
    from = move.to_mm;
  }
  return from;  // held at the last point
}

Result<std::optional<DeviceReading>> SimDevice::read() {
  DeviceReading reading;
  reading.seq = ++ticks_;
  reading.position_mm = position_at(double(ticks_ - 1) * 0.001);
  return std::optional<DeviceReading>(reading);
}

}  // namespace tidal::services::haptics
