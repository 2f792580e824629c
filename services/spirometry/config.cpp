#include "services/spirometry/config.hpp"

#include <fmt/format.h>
#include <fmt/std.h>

#include <toml++/toml.h>
#include <vector>

namespace tidal::services::spirometry {

namespace {

// The folder relative paths in `file` start from, for messages: "." rather than nothing.
std::string folder_of(const std::filesystem::path& file) {
  return file.has_parent_path() ? file.parent_path().string() : ".";
}

using config::Section;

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
  hid.type = *hid::value_type_from_name(type);
  hid.byte_order = device.choice("byte_order", "little", {"little", "big"}) == "little"
                       ? hid::ByteOrder::little
                       : hid::ByteOrder::big;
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

SpirometryConfig load_config(const std::filesystem::path& file) {
  const toml::table root =
      config::read_file(file, "give the station's spirometry TOML (docs/spirometry.md)");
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
          config::where(file, backend ? backend->source() : device_table->source()),
          backend ? "not a string" : "missing"));
    config.backend = std::string(*backend->value<std::string_view>());
  }
  if (config.backend == "modbus-rtu" || config.backend == "modbus-tcp") {
    const bool tcp = config.backend == "modbus-tcp";
    ModbusSettings modbus = spirometer::parse_modbus_device(
        file, Section(file, *device_table, "device", spirometer::modbus_device_keys(tcp)), tcp);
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
        config::where(file, device_table->get("backend")->source()), config.backend));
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

}  // namespace tidal::services::spirometry
