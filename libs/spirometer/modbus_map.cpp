#include "spirometer/modbus_map.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace tidal::spirometer {

namespace {

// The 32 bits of a two-register value, high word first whatever the device's order.
std::uint32_t join(const RegisterSpec& reg, const std::uint16_t* words) {
  const bool big = reg.word_order == WordOrder::big;
  return std::uint32_t(words[big ? 0 : 1]) << 16 | words[big ? 1 : 0];
}

template <typename T>
T clamp_round(double value) {
  const double rounded = std::round(value);
  return T(std::clamp(rounded, double(std::numeric_limits<T>::lowest()),
                      double(std::numeric_limits<T>::max())));
}

const std::vector<std::string> kRegisterKeys = {"address",    "function", "type",
                                                "word_order", "scale",    "offset"};

RegisterSpec parse_register(const std::filesystem::path& file, const toml::table& table,
                            const std::string& name) {
  const config::Section s(file, table, "device.registers." + name, kRegisterKeys);
  RegisterSpec reg;
  reg.name = name;
  if (!s.has("address")) s.fail("address", "is missing: add e.g. address = 0");
  reg.address = int(s.integer("address", 0, 0, 65535));
  reg.function = int(s.integer("function", 4, 3, 4));
  const std::string type =
      s.choice("type", "int16", {"int16", "uint16", "int32", "uint32", "float32"});
  reg.type = type == "int16"    ? RegisterType::int16
             : type == "uint16" ? RegisterType::uint16
             : type == "int32"  ? RegisterType::int32
             : type == "uint32" ? RegisterType::uint32
                                : RegisterType::float32;
  reg.word_order = s.choice("word_order", "big", {"big", "little"}) == "big" ? WordOrder::big
                                                                             : WordOrder::little;
  if (reg.words() == 1 && s.has("word_order"))
    s.fail("word_order", fmt::format("applies to 32-bit types only, not {}: remove it", type));
  reg.calibration.scale = s.number("scale", 1.0, -1e12, 1e12);
  if (reg.calibration.scale == 0) s.fail("scale", "is 0: every value would read 0 ml");
  reg.calibration.offset = s.number("offset", 0.0, -1e12, 1e12);
  if (reg.address + reg.words() > 65536)
    s.fail("address", fmt::format("{} + {} registers runs past 65535", reg.address, reg.words()));
  return reg;
}

}  // namespace

int RegisterSpec::words() const {
  return type == RegisterType::int16 || type == RegisterType::uint16 ? 1 : 2;
}

double decode_register(const RegisterSpec& reg, const std::uint16_t* words) {
  switch (reg.type) {
    case RegisterType::int16:
      return double(std::int16_t(words[0]));
    case RegisterType::uint16:
      return double(words[0]);
    case RegisterType::int32:
      return double(std::int32_t(join(reg, words)));
    case RegisterType::uint32:
      return double(join(reg, words));
    case RegisterType::float32: {
      const std::uint32_t bits = join(reg, words);
      float value;
      std::memcpy(&value, &bits, sizeof value);
      return double(value);
    }
  }
  return 0;
}

void encode_register(const RegisterSpec& reg, double raw, std::uint16_t* words) {
  std::uint32_t bits = 0;
  switch (reg.type) {
    case RegisterType::int16:
      words[0] = std::uint16_t(clamp_round<std::int16_t>(raw));
      return;
    case RegisterType::uint16:
      words[0] = clamp_round<std::uint16_t>(raw);
      return;
    case RegisterType::int32:
      bits = std::uint32_t(clamp_round<std::int32_t>(raw));
      break;
    case RegisterType::uint32:
      bits = clamp_round<std::uint32_t>(raw);
      break;
    case RegisterType::float32: {
      const float value = float(raw);
      std::memcpy(&bits, &value, sizeof bits);
      break;
    }
  }
  const bool big = reg.word_order == WordOrder::big;
  words[big ? 0 : 1] = std::uint16_t(bits >> 16);
  words[big ? 1 : 0] = std::uint16_t(bits & 0xffff);
}

std::vector<std::string> modbus_device_keys(bool tcp) {
  if (tcp) return {"backend", "host", "port", "unit", "poll_hz", "timeout_ms", "registers"};
  return {"backend",   "port",  "baud",    "parity",     "data_bits",
          "stop_bits", "slave", "poll_hz", "timeout_ms", "registers"};
}

ModbusSettings parse_modbus_device(const std::filesystem::path& file, const config::Section& device,
                                   bool tcp) {
  ModbusSettings m;
  m.tcp = tcp;
  if (tcp) {
    m.host = device.name("host", m.host, "\"127.0.0.1\"");
    m.tcp_port = int(device.integer("port", m.tcp_port, 1, 65535));
  } else {
    m.port = device.required_text("port", "\"/dev/ttyUSB0\"");
    m.baud = int(device.integer("baud", m.baud, 50, 4'000'000));
    m.parity = device.choice("parity", "N", {"N", "E", "O"})[0];
    m.data_bits = int(device.integer("data_bits", m.data_bits, 5, 8));
    m.stop_bits = int(device.integer("stop_bits", m.stop_bits, 1, 2));
  }
  m.slave = int(device.integer(tcp ? "unit" : "slave", m.slave, tcp ? 0 : 1, tcp ? 255 : 247));
  m.poll_hz = device.number("poll_hz", m.poll_hz, 0.1, 1000);
  m.timeout_ms = int(device.integer("timeout_ms", m.timeout_ms, 1, 60'000));

  const toml::table* registers = device.table("registers");
  if (!registers)
    device.fail("registers",
                "is missing: add a [device.registers.volume] or [device.registers.flow] table "
                "with address, function, type, scale, offset");
  const config::Section map(file, *registers, "device.registers", {"volume", "flow", "status"});
  const bool volume = map.has("volume"), flow = map.has("flow");
  if (volume == flow)
    map.fail_table(volume ? "has both volume and flow: keep the one the device measures"
                          : "has neither volume nor flow: add [device.registers.volume] or "
                            "[device.registers.flow]");
  const std::string name = volume ? "volume" : "flow";
  m.value = parse_register(file, *map.table(name), name);
  m.quantity = volume ? Quantity::volume : Quantity::flow;
  if (map.has("status")) {
    m.status = parse_register(file, *map.table("status"), "status");
    const RegisterSpec& a = m.value;
    const RegisterSpec& b = *m.status;
    if (a.function == b.function && a.address < b.address + b.words() &&
        b.address < a.address + a.words())
      map.fail("status", fmt::format("registers {}…{} overlap {}'s {}…{} (function {}): give "
                                     "each value its own registers",
                                     b.address, b.address + b.words() - 1, a.name, a.address,
                                     a.address + a.words() - 1, a.function));
  }
  return m;
}

ModbusSettings read_modbus_device(const std::filesystem::path& file) {
  const toml::table root =
      config::read_file(file, "give a station's spirometry TOML (docs/spirometry.md)");
  const toml::table* device = root["device"].as_table();
  const toml::node* backend = device ? device->get("backend") : nullptr;
  const std::string name =
      backend && backend->is_string() ? std::string(*backend->value<std::string_view>()) : "";
  if (name != "modbus-rtu" && name != "modbus-tcp") {
    const std::string found = !backend                ? "missing"
                              : !backend->is_string() ? "not a string"
                                                      : fmt::format("\"{}\"", name);
    throw config::ConfigError(fmt::format(
        "{}: [device] key \"backend\" is {}: a Modbus device has backend = \"modbus-rtu\" or "
        "\"modbus-tcp\"",
        config::where(file, backend  ? backend->source()
                            : device ? device->source()
                                     : root.source()),
        found));
  }
  const bool tcp = name == "modbus-tcp";
  return parse_modbus_device(
      file, config::Section(file, *device, "device", modbus_device_keys(tcp)), tcp);
}

}  // namespace tidal::spirometer
