#include "services/haptics/devices/spacenav.hpp"

#include <algorithm>

namespace tidal::services::haptics {

void SpacenavDevice::open() {
  events_->open();
  position_mm_ = settings_.start_mm;
  deflection_ = glm::dvec3(0.0);
  buttons_ = 0;
}

Result<std::optional<DeviceReading>> SpacenavDevice::read() {
  SpaceEvent event;
  while (true) {
    const Result<bool> got = events_->poll(event);
    if (!got) return Failed{got.error()};
    if (!*got) break;
    if (event.kind == SpaceEvent::Kind::motion) {
      for (int a = 0; a < 3; ++a)
        deflection_[a] =
            std::clamp(event.translation[std::size_t(a)] / settings_.full_scale, -1.0, 1.0);
    } else if (event.button >= 0 && event.button < 32) {
      const std::uint32_t bit = 1u << event.button;
      buttons_ = event.pressed ? buttons_ | bit : buttons_ & ~bit;
    }
  }
  position_mm_ += deflection_ * (settings_.speed_mm_s * 1e-3);  // 1 ms a tick
  DeviceReading reading;
  reading.position_mm = position_mm_;
  reading.buttons = buttons_;
  reading.seq = ++reads_;
  return std::optional<DeviceReading>(reading);
}

}  // namespace tidal::services::haptics
