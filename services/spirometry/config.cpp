#include "services/spirometry/config.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <fmt/std.h>

#include <toml++/toml.h>
#include <algorithm>
#include <cmath>
#include <vector>

#include "services/spirometry/devices/file.hpp"
#include "services/spirometry/devices/modbus.hpp"
#include "services/spirometry/devices/sim.hpp"

namespace tidal::services::spirometry {

namespace {

// The folder relative paths in `file` start from, for messages: "." rather than nothing.
std::string folder_of(const std::filesystem::path& file) {
  return file.has_parent_path() ? file.parent_path().string() : ".";
}

std::string where(const std::filesystem::path& file, const toml::source_region& region) {
  if (region.begin.line == 0) return fmt::format("{}", file.string());
  return fmt::format("{}:{}:{}", file.string(), region.begin.line, region.begin.column);
}

// One table of the file: typed look-ups that name the file, line and key when they fail, and
// a check that the table holds no key it does not know.
class Section {
 public:
  Section(const std::filesystem::path& file, const toml::table& table, std::string name,
          std::vector<std::string> known)
      : file_(file), table_(table), name_(std::move(name)), known_(std::move(known)) {
    for (auto&& [key, node] : table_) {
      if (std::find(known_.begin(), known_.end(), key.str()) == known_.end())
        throw ConfigError(fmt::format("{}: [{}] key \"{}\" is unknown (known: {})",
                                      where(file_, key.source()), name_, key.str(),
                                      fmt::join(known_, ", ")));
    }
  }

  [[noreturn]] void fail(std::string_view key, const std::string& what) const {
    const toml::node* node = table_.get(key);
    throw ConfigError(fmt::format("{}: [{}] key \"{}\" {}",
                                  where(file_, node ? node->source() : table_.source()), name_, key,
                                  what));
  }
  [[noreturn]] void fail_table(const std::string& what) const {
    throw ConfigError(fmt::format("{}: [{}] {}", where(file_, table_.source()), name_, what));
  }

  bool has(std::string_view key) const { return table_.contains(key); }

  std::string text(std::string_view key, std::string fallback) const {
    const toml::node* node = table_.get(key);
    if (!node) return fallback;
    if (!node->is_string()) fail(key, fmt::format("must be a string, not {}", type_name(*node)));
    return std::string(*node->value<std::string_view>());
  }
  // A name that must not be empty (a host, a port, a device path).
  std::string name(std::string_view key, std::string fallback, std::string_view example) const {
    std::string value = text(key, std::move(fallback));
    if (value.empty()) fail(key, fmt::format("is empty: give e.g. {} = {}", key, example));
    return value;
  }
  std::string required_text(std::string_view key, std::string_view example) const {
    if (!has(key)) fail(key, fmt::format("is missing: add e.g. {} = {}", key, example));
    return name(key, {}, example);
  }
  std::string choice(std::string_view key, std::string fallback,
                     const std::vector<std::string>& choices) const {
    std::string value = text(key, fallback);
    if (std::find(choices.begin(), choices.end(), value) == choices.end())
      fail(key, fmt::format("is \"{}\": give one of {}", value, fmt::join(choices, ", ")));
    return value;
  }
  double number(std::string_view key, double fallback, double min, double max) const {
    const toml::node* node = table_.get(key);
    if (!node) return fallback;
    if (!node->is_number()) fail(key, fmt::format("must be a number, not {}", type_name(*node)));
    const double value = *node->value<double>();
    if (!(value >= min && value <= max))
      fail(key, fmt::format("is {}: give {} … {}", value, min, max));
    return value;
  }
  std::int64_t integer(std::string_view key, std::int64_t fallback, std::int64_t min,
                       std::int64_t max) const {
    const toml::node* node = table_.get(key);
    if (!node) return fallback;
    if (!node->is_integer()) fail(key, fmt::format("must be an integer, not {}", type_name(*node)));
    const std::int64_t value = *node->value<std::int64_t>();
    if (value < min || value > max) fail(key, fmt::format("is {}: give {} … {}", value, min, max));
    return value;
  }
  bool boolean(std::string_view key, bool fallback) const {
    const toml::node* node = table_.get(key);
    if (!node) return fallback;
    if (!node->is_boolean())
      fail(key, fmt::format("must be true or false, not {}", type_name(*node)));
    return *node->value<bool>();
  }
  // A [min, max] pair of numbers.
  std::pair<double, double> range(std::string_view key, std::pair<double, double> fallback) const {
    const toml::node* node = table_.get(key);
    if (!node) return fallback;
    const toml::array* array = node->as_array();
    if (!array || array->size() != 2 || !(*array)[0].is_number() || !(*array)[1].is_number())
      fail(key, "must be two numbers [min, max], e.g. [-500, 3000]");
    const double min = *(*array)[0].value<double>(), max = *(*array)[1].value<double>();
    if (!(min < max)) fail(key, fmt::format("is [{}, {}]: min must be below max", min, max));
    return {min, max};
  }
  // An array of integers, each in [min, max].
  std::vector<std::int64_t> integers(std::string_view key, std::size_t count, std::int64_t min,
                                     std::int64_t max, std::string_view example) const {
    const toml::array* array = table_.get(key)->as_array();
    std::vector<std::int64_t> values;
    if (array && array->size() == count)
      for (const toml::node& element : *array)
        if (element.is_integer() && *element.value<std::int64_t>() >= min &&
            *element.value<std::int64_t>() <= max)
          values.push_back(*element.value<std::int64_t>());
    if (values.size() != count)
      fail(key, fmt::format("must be {} integers {} … {}, e.g. {}", count, min, max, example));
    return values;
  }
  const toml::table* table(std::string_view key) const {
    const toml::node* node = table_.get(key);
    if (!node) return nullptr;
    if (!node->is_table())
      fail(key, fmt::format("must be a table ([{}.{}]), not {}", name_, key, type_name(*node)));
    return node->as_table();
  }
  const std::string& name() const { return name_; }
  const toml::table& raw() const { return table_; }

 private:
  static std::string_view type_name(const toml::node& node) {
    switch (node.type()) {
      case toml::node_type::string:
        return "a string";
      case toml::node_type::integer:
        return "an integer";
      case toml::node_type::floating_point:
        return "a number";
      case toml::node_type::boolean:
        return "a boolean";
      case toml::node_type::array:
        return "an array";
      case toml::node_type::table:
        return "a table";
      default:
        return "a date or time";
    }
  }

  const std::filesystem::path& file_;
  const toml::table& table_;
  std::string name_;
  std::vector<std::string> known_;
};

const std::vector<std::string> kRegisterKeys = {"address",    "function", "type",
                                                "word_order", "scale",    "offset"};

RegisterSpec parse_register(const std::filesystem::path& file, const toml::table& table,
                            const std::string& name) {
  const Section s(file, table, "device.registers." + name, kRegisterKeys);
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

ModbusSettings parse_modbus(const std::filesystem::path& file, const Section& device, bool tcp) {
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
  const Section map(file, *registers, "device.registers", {"volume", "flow", "status"});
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

SimSettings parse_sim(const Section& device) {
  SimSettings sim;
  sim.seed = std::uint64_t(device.integer("seed", std::int64_t(sim.seed), 0, INT64_MAX));
  sim.rate_hz = device.number("rate_hz", sim.rate_hz, 1, 1000);
  sim.tidal_volume_ml = device.number("tidal_volume_ml", sim.tidal_volume_ml, 0, 5000);
  sim.period_s = device.number("period_s", sim.period_s, 0.5, 60);
  sim.variability = device.number("variability", sim.variability, 0, 0.5);
  sim.noise_ml = device.number("noise_ml", sim.noise_ml, 0, 1000);
  sim.drift_ml_min = device.number("drift_ml_min", sim.drift_ml_min, -10'000, 10'000);
  return sim;
}

FileSettings parse_file(const std::filesystem::path& file, const Section& device) {
  FileSettings settings;
  const std::string path = device.required_text("path", "\"breathing.csv\"");
  settings.path = std::filesystem::path(path).is_absolute() ? std::filesystem::path(path)
                                                            : file.parent_path() / path;
  std::error_code error;
  if (!std::filesystem::is_regular_file(settings.path, error))
    device.fail("path", fmt::format("names {}, which is not a file: give the CSV trace's path "
                                    "(relative to {})",
                                    settings.path.string(), folder_of(file)));
  settings.loop = device.boolean("loop", settings.loop);
  return settings;
}

Calibration parse_calibration(const Section& device) {
  Calibration calibration;
  calibration.scale = device.number("scale", 1.0, -1e12, 1e12);
  if (calibration.scale == 0) device.fail("scale", "is 0: every value would read 0 ml");
  calibration.offset = device.number("offset", 0.0, -1e12, 1e12);
  return calibration;
}

Quantity parse_quantity(const Section& device) {
  return device.choice("quantity", "volume", {"volume", "flow"}) == "volume" ? Quantity::volume
                                                                             : Quantity::flow;
}

HidSettings parse_hid(const std::filesystem::path& file, const Section& device) {
  HidSettings hid;
  hid.vendor_id = std::uint16_t(device.integer("vendor_id", 0, 0, 0xffff));
  hid.product_id = std::uint16_t(device.integer("product_id", 0, 0, 0xffff));
  hid.path = device.text("path", "");
  if (device.has("recording")) {
    hid.recording = file.parent_path() / device.text("recording", "");
    std::error_code error;
    if (!std::filesystem::is_regular_file(hid.recording, error))
      device.fail("recording", fmt::format("names {}, which is not a file: give a recorded "
                                           "report file (relative to {})",
                                           hid.recording.string(), folder_of(file)));
  }
  if (hid.path.empty() && hid.recording.empty() && (hid.vendor_id == 0 || hid.product_id == 0))
    device.fail_table(
        "names no device: give path = \"/dev/hidrawN\", or vendor_id and product_id "
        "(e.g. vendor_id = 0x16c0, product_id = 0x0486), or recording = \"FILE\"");
  hid.report_id = std::uint8_t(device.integer("report_id", hid.report_id, 0, 255));
  hid.byte_offset =
      std::size_t(device.integer("byte_offset", std::int64_t(hid.byte_offset), 0, 4095));
  const std::string type = device.choice(
      "type", "int16", {"int8", "uint8", "int16", "uint16", "int32", "uint32", "float32"});
  hid.type = *hid_value_type_from_name(type);
  hid.byte_order = device.choice("byte_order", "little", {"little", "big"}) == "little"
                       ? ByteOrder::little
                       : ByteOrder::big;
  hid.report_size_bytes = std::size_t(
      device.integer("report_size_bytes", std::int64_t(hid.report_size_bytes), 1, 4096));
  hid.quantity = parse_quantity(device);
  hid.rate_hz = device.number("rate_hz", hid.rate_hz, 0.1, 10'000);
  if (const std::optional<std::string> problem = hid_settings_problem(hid))
    device.fail_table(*problem);
  return hid;
}

CameraSettings parse_v4l2(const Section& device) {
  CameraSettings camera;
  camera.device = device.name("device", camera.device, "\"/dev/video0\"");
  camera.width = int(device.integer("width", camera.width, 1, 16384));
  camera.height = int(device.integer("height", camera.height, 1, 16384));
  camera.pixel_format =
      *pixel_format_from_name(device.choice("pixel_format", "yuyv", {"yuyv", "mjpeg", "grey"}));
  camera.fps = device.number("fps", camera.fps, 0.1, 1000);
  if (device.has("roi")) {
    const std::vector<std::int64_t> roi =
        device.integers("roi", 4, 0, 16384, "[x, y, width, height] = [200, 100, 240, 200]");
    camera.roi = {int(roi[0]), int(roi[1]), int(roi[2]), int(roi[3])};
  }
  camera.threshold = int(device.integer("threshold", camera.threshold, 0, 254));
  camera.min_blob_pixels = int(
      device.integer("min_blob_pixels", camera.min_blob_pixels, 1, std::int64_t(16384) * 16384));
  camera.axis = device.choice("axis", "vertical", {"vertical", "horizontal"}) == "vertical"
                    ? MarkerAxis::vertical
                    : MarkerAxis::horizontal;
  camera.synthetic = device.boolean("synthetic", camera.synthetic);
  if (const std::optional<std::string> problem = camera_settings_problem(camera))
    device.fail_table(*problem);
  return camera;
}

SignalSettings parse_signal(const Section& s) {
  SignalSettings signal;
  signal.derivative_window =
      std::size_t(s.integer("derivative_window", std::int64_t(signal.derivative_window), 2,
                            std::int64_t(CausalDerivative::kMaxWindow)));
  signal.drift_correction = s.choice("drift", "off", {"off", "end-expiration"}) == "end-expiration";
  signal.drift_hysteresis_ml = s.number("drift_hysteresis_ml", signal.drift_hysteresis_ml, 1, 5000);
  signal.drift_breaths = std::size_t(s.integer("drift_breaths", std::int64_t(signal.drift_breaths),
                                               1, std::int64_t(DriftCorrector::kMaxBreaths)));
  const auto [min, max] = s.range("range_ml", {signal.volume_min_ml, signal.volume_max_ml});
  signal.volume_min_ml = min;
  signal.volume_max_ml = max;
  return signal;
}

}  // namespace

int RegisterSpec::words() const {
  return type == RegisterType::int16 || type == RegisterType::uint16 ? 1 : 2;
}

SpirometryConfig load_config(const std::filesystem::path& file) {
  toml::table root;
  try {
    root = toml::parse_file(file.string());
  } catch (const toml::parse_error& error) {
    std::error_code missing;
    if (!std::filesystem::exists(file, missing))
      throw ConfigError(
          fmt::format("{}: no such file: give the station's spirometry TOML "
                      "(docs/spirometry.md)",
                      file.string()));
    throw ConfigError(fmt::format("{}: {}", where(file, error.source()), error.description()));
  }
  SpirometryConfig config;
  config.file = file;
  const Section top(file, root, "", {"device", "signal", "reconnect"});
  const toml::table* device_table = top.table("device");
  if (!device_table)
    throw ConfigError(
        fmt::format("{}: no [device] table: add one with backend = \"modbus-rtu\", "
                    "\"modbus-tcp\", \"hid\", \"v4l2\", \"sim\" or \"file\" (docs/spirometry.md)",
                    file.string()));
  {
    // The backend decides which keys [device] may hold: read it first.
    const toml::node* backend = device_table->get("backend");
    if (!backend || !backend->is_string())
      throw ConfigError(fmt::format(
          "{}: [device] key \"backend\" is {}: give one of modbus-rtu, modbus-tcp, sim, file, hid, "
          "v4l2",
          where(file, backend ? backend->source() : device_table->source()),
          backend ? "not a string" : "missing"));
    config.backend = std::string(*backend->value<std::string_view>());
  }
  if (config.backend == "modbus-rtu" || config.backend == "modbus-tcp") {
    const bool tcp = config.backend == "modbus-tcp";
    std::vector<std::string> known =
        tcp ? std::vector<std::string>{"backend", "host",       "port",     "unit",
                                       "poll_hz", "timeout_ms", "registers"}
            : std::vector<std::string>{"backend",   "port",  "baud",    "parity",     "data_bits",
                                       "stop_bits", "slave", "poll_hz", "timeout_ms", "registers"};
    ModbusSettings modbus = parse_modbus(file, Section(file, *device_table, "device", known), tcp);
    config.calibration = modbus.value.calibration;
    config.device = std::move(modbus);
  } else if (config.backend == "sim") {
    config.device = parse_sim(Section(file, *device_table, "device",
                                      {"backend", "seed", "rate_hz", "tidal_volume_ml", "period_s",
                                       "variability", "noise_ml", "drift_ml_min"}));
  } else if (config.backend == "file") {
    config.device =
        parse_file(file, Section(file, *device_table, "device", {"backend", "path", "loop"}));
  } else if (config.backend == "hid") {
    const Section device(
        file, *device_table, "device",
        {"backend", "vendor_id", "product_id", "path", "recording", "report_id", "byte_offset",
         "type", "byte_order", "report_size_bytes", "quantity", "rate_hz", "scale", "offset"});
    config.device = parse_hid(file, device);
    config.calibration = parse_calibration(device);
  } else if (config.backend == "v4l2") {
    const Section device(file, *device_table, "device",
                         {"backend", "device", "width", "height", "pixel_format", "fps", "roi",
                          "threshold", "min_blob_pixels", "axis", "synthetic", "scale", "offset"});
    config.device = parse_v4l2(device);
    config.calibration = parse_calibration(device);
  } else {
    throw ConfigError(fmt::format(
        "{}: [device] key \"backend\" is \"{}\": give one of modbus-rtu, modbus-tcp, sim, file, "
        "hid, v4l2",
        where(file, device_table->get("backend")->source()), config.backend));
  }
  if (const toml::table* signal = top.table("signal"))
    config.signal = parse_signal(Section(
        file, *signal, "signal",
        {"derivative_window", "drift", "drift_hysteresis_ml", "drift_breaths", "range_ml"}));
  if (const toml::table* reconnect = top.table("reconnect")) {
    const Section s(file, *reconnect, "reconnect", {"initial_ms", "max_ms"});
    config.reconnect.initial_ms =
        int(s.integer("initial_ms", config.reconnect.initial_ms, 1, 60'000));
    config.reconnect.max_ms = int(s.integer("max_ms", config.reconnect.max_ms, 1, 600'000));
    if (config.reconnect.max_ms < config.reconnect.initial_ms)
      s.fail("max_ms", fmt::format("is {}, below initial_ms = {}: make it at least that",
                                   config.reconnect.max_ms, config.reconnect.initial_ms));
  }
  return config;
}

std::unique_ptr<Device> make_device(const SpirometryConfig& config) {
  if (const auto* modbus = std::get_if<ModbusSettings>(&config.device))
    return std::make_unique<ModbusDevice>(*modbus);
  if (const auto* sim = std::get_if<SimSettings>(&config.device))
    return std::make_unique<SimDevice>(*sim);
  if (const auto* hid = std::get_if<HidSettings>(&config.device)) return make_hid_device(*hid);
  if (const auto* camera = std::get_if<CameraSettings>(&config.device))
    return make_v4l2_device(*camera);
  return std::make_unique<FileDevice>(std::get<FileSettings>(config.device));
}

}  // namespace tidal::services::spirometry
