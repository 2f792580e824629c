// `modbus-rtu` and `modbus-tcp`: a spirometer read as a Modbus slave through libmodbus, one
// read per poll (docs/spirometry.md). The register map and its codec are spirometer/modbus_map.hpp,
// shared with tidal-device-emulator, so the emulator serves exactly what the service decodes.
#pragma once

#include <chrono>
#include <cstdint>

#include "services/spirometry/config.hpp"
#include "services/spirometry/device.hpp"

struct _modbus;

namespace tidal::services::spirometry {

class ModbusDevice : public Device {
 public:
  explicit ModbusDevice(const ModbusSettings& settings);
  ~ModbusDevice() override;
  void open() override;
  // Polls at poll_hz: waits for the next poll, then one transaction per register.
  Result<std::optional<Reading>> read(std::chrono::milliseconds timeout) override;
  void close() noexcept override;
  std::string describe() const override;
  std::string source() const override { return settings_.tcp ? "modbus-tcp" : "modbus-rtu"; }
  Quantity quantity() const override { return settings_.quantity; }
  double rate_hz() const override { return settings_.poll_hz; }

 private:
  Status read_words(const RegisterSpec& reg, std::uint16_t* words);

  ModbusSettings settings_;
  _modbus* context_ = nullptr;
  std::chrono::steady_clock::time_point next_poll_{};
};

}  // namespace tidal::services::spirometry
