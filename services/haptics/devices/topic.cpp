#include "services/haptics/devices/topic.hpp"

namespace tidal::services::haptics {

Result<std::optional<DeviceReading>> TopicDevice::read() {
  if (states_.status() != bus::SubscriberStatus::Connected && calls_++ % 250 != 0)
    return std::optional<DeviceReading>();
  std::optional<DeviceReading> newest;
  while (bus::Sample<msg::DeviceState> state = states_.next()) {
    DeviceReading reading;
    reading.position_mm = {state->position_mm[0], state->position_mm[1], state->position_mm[2]};
    reading.buttons = state->buttons;
    reading.seq = state->device_seq != 0 ? state->device_seq : state->header.seq;
    reading.motor_fault = (state->status & msg::DeviceState::STATUS_FAULT) != 0;
    newest = reading;
  }
  return newest;
}

}  // namespace tidal::services::haptics
