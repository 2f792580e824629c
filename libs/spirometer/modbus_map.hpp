// A Modbus breathing device as a station's TOML describes it ([device] with backend =
// "modbus-rtu" or "modbus-tcp" and its [device.registers], docs/spirometry.md), and the codec
// of its register values. tidal-spirometry reads a device with it; tidal-device-emulator serves
// the same map with it, so the emulator serves exactly what the service decodes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "config/toml_section.hpp"
#include "spirometer/calibration.hpp"

namespace tidal::spirometer {

enum class RegisterType { int16, uint16, int32, uint32, float32 };
enum class WordOrder { big, little };  // of a 32-bit value: big puts the high word first

// One value in a Modbus device's register map.
struct RegisterSpec {
  std::string name;  // volume, flow or status
  int address = 0;   // 0-based register address (protocol address, not 3xxxx/4xxxx numbering)
  int function = 4;  // 3: holding registers, 4: input registers
  RegisterType type = RegisterType::int16;
  WordOrder word_order = WordOrder::big;
  Calibration calibration;
  int words() const;  // registers it spans: 1 or 2
};

struct ModbusSettings {
  bool tcp = false;  // modbus-tcp, else modbus-rtu
  // modbus-rtu
  std::string port = "/dev/ttyUSB0";
  int baud = 115200;
  char parity = 'N';  // N, E or O
  int data_bits = 8;
  int stop_bits = 1;
  // modbus-tcp
  std::string host = "127.0.0.1";
  int tcp_port = 502;
  int slave = 1;  // RTU slave id, TCP unit id
  double poll_hz = 50;
  int timeout_ms = 50;  // response timeout of one transaction
  // The breathing value: registers.volume or registers.flow (exactly one), and an optional
  // status register whose non-zero value means the device reports its own fault.
  RegisterSpec value;
  Quantity quantity = Quantity::volume;
  std::optional<RegisterSpec> status;
};

// The register words of a value, as they are on the wire (words() of them).
double decode_register(const RegisterSpec& reg, const std::uint16_t* words);
// The words that hold `raw` (rounded and clamped to an integer type's range).
void encode_register(const RegisterSpec& reg, double raw, std::uint16_t* words);

// The keys a [device] table of backend modbus-tcp (`tcp`) or modbus-rtu may hold.
std::vector<std::string> modbus_device_keys(bool tcp);
// A [device] table of such a backend, registers included. Throws config::ConfigError.
ModbusSettings parse_modbus_device(const std::filesystem::path& file, const config::Section& device,
                                   bool tcp);
// The Modbus device of a station's file: its [device] table, which must name a Modbus
// backend (other tables are not read). Throws config::ConfigError.
ModbusSettings read_modbus_device(const std::filesystem::path& file);

}  // namespace tidal::spirometer
