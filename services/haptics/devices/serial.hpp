// A lab-built force-feedback device on a serial port (backend "serial"), speaking the open
// protocol of haptic/serial_protocol.hpp (docs/haptics.md "The serial protocol").
#pragma once

#include "haptic/serial_protocol.hpp"
#include "services/haptics/config.hpp"
#include "services/haptics/device.hpp"

namespace tidal::services::haptics {

class SerialDevice final : public Device {
 public:
  explicit SerialDevice(SerialSettings settings) : settings_(std::move(settings)) {}
  ~SerialDevice() override { close(); }
  // Opens the port raw (8N1, no flow control, non-blocking). Throws DeviceError.
  void open() override;
  // Drains what the port holds (read() until EAGAIN) and returns the newest state frame;
  // fails when the port is gone or no frame came for timeout_ms.
  Result<std::optional<DeviceReading>> read() override;
  // One force frame, written without waiting (a full port drops it: the next tick sends anew).
  Status command_force(const glm::dvec3& force_n, std::uint64_t answers) override;
  void close() noexcept override;
  std::string describe() const override { return "serial " + settings_.port.string(); }
  bool has_force() const override { return true; }

 private:
  SerialSettings settings_;
  int fd_ = -1;
  haptic::serial::Decoder decoder_;
  std::uint32_t sent_ = 0;
  std::uint64_t last_frame_ns_ = 0;
};

}  // namespace tidal::services::haptics
