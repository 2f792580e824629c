// tidal-spirometry's configuration file (TOML, docs/spirometry.md): parsed and validated in
// one go. Every error names the file, line and column, the table and key, and what to write.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <variant>

#include "config/toml_section.hpp"
#include "services/spirometry/device.hpp"
#include "services/spirometry/devices/hid.hpp"
#include "services/spirometry/devices/v4l2.hpp"
#include "services/spirometry/signal.hpp"
#include "spirometer/modbus_map.hpp"

namespace tidal::services::spirometry {

// A configuration the service cannot run with: "FILE:LINE:COLUMN: [table] key ...: what to do".
using config::ConfigError;

// The Modbus backends' settings and register map (spirometer/modbus_map.hpp).
using spirometer::decode_register;
using spirometer::encode_register;
using spirometer::ModbusSettings;
using spirometer::RegisterSpec;
using spirometer::RegisterType;
using spirometer::WordOrder;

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
