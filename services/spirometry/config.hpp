// tidal-spirometry's configuration file (TOML, docs/spirometry.md): parsed and validated in
// one go. Every error names the file, line and column, the table and key, and what to write.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>

#include "services/spirometry/device.hpp"
#include "services/spirometry/devices/hid.hpp"
#include "services/spirometry/devices/v4l2.hpp"
#include "services/spirometry/signal.hpp"

namespace tidal::services::spirometry {

// A configuration the service cannot run with: "FILE:LINE:COLUMN: [table] key ...: what to do".
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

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

struct SimSettings {
  std::uint64_t seed = 1;
  double rate_hz = 50;
  double tidal_volume_ml = 500;  // mean breath amplitude
  double period_s = 4;           // mean breath period
  double variability = 0.1;      // relative standard deviation of amplitude and period
  double noise_ml = 2;           // standard deviation of white noise on every sample
  double drift_ml_min = 0;       // linear baseline drift
};

struct FileSettings {
  std::filesystem::path path;  // CSV: time_s, volume_ml [, flow_ml_s]
  bool loop = false;           // start again after the last row
};

struct ReconnectSettings {
  int initial_ms = 100;  // first back-off after a device fault; doubles on each failure
  int max_ms = 2000;
};

struct SpirometryConfig {
  std::filesystem::path file;  // where it was read from, for messages
  std::string backend;         // modbus-rtu, modbus-tcp, sim, file, hid, v4l2
  std::variant<ModbusSettings, SimSettings, FileSettings, HidSettings, CameraSettings> device;
  // raw to ml or ml/s: the register's for Modbus, [device] scale and offset for hid and v4l2,
  // identity for sim and file (already in ml).
  Calibration calibration;
  SignalSettings signal;
  ReconnectSettings reconnect;
};

// Reads and checks the whole file. Throws ConfigError.
SpirometryConfig load_config(const std::filesystem::path& file);

// The backend the configuration names, not yet opened.
std::unique_ptr<Device> make_device(const SpirometryConfig& config);

}  // namespace tidal::services::spirometry
