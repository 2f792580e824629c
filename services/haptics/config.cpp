#include "services/haptics/config.hpp"

#include <fmt/format.h>

#include <toml++/toml.h>

#include "haptic/calibration.hpp"
#include "motion/phantom.hpp"

namespace tidal::services::haptics {

namespace {

using config::Section;

glm::dvec3 point(const Section& s, std::string_view key, glm::dvec3 fallback) {
  if (!s.has(key)) return fallback;
  const std::vector<double> v = s.numbers(key, 3, -1e6, 1e6, "[0, 0, 0]");
  return {v[0], v[1], v[2]};
}

SimSettings parse_sim(const std::filesystem::path& file, const Section& device) {
  SimSettings sim;
  sim.start_mm = point(device, "start_mm", sim.start_mm);
  sim.loop = device.boolean("loop", sim.loop);
  const toml::node* moves = device.raw().get("move");
  const toml::array* array = moves ? moves->as_array() : nullptr;
  if (!array || array->empty() || !array->is_array_of_tables())
    device.fail("move",
                "must be one or more [[device.move]] tables with to_mm, speed_mm_s and "
                "pause_s: the hand's path");
  for (const toml::node& node : *array) {
    const Section move(file, *node.as_table(), "device.move", {"to_mm", "speed_mm_s", "pause_s"});
    SimMove m;
    if (!move.has("to_mm")) move.fail("to_mm", "is missing: add e.g. to_mm = [0, 40, 0]");
    m.to_mm = point(move, "to_mm", {});
    m.speed_mm_s = move.number("speed_mm_s", m.speed_mm_s, 0.01, 10'000);
    m.pause_s = move.number("pause_s", m.pause_s, 0, 3600);
    sim.moves.push_back(m);
  }
  return sim;
}

SerialSettings parse_serial(const Section& device) {
  SerialSettings serial;
  serial.port = device.required_text("port", "\"/dev/ttyACM0\"");
  std::error_code error;
  if (!std::filesystem::exists(serial.port, error))
    device.fail("port", fmt::format("names {}, which does not exist: plug the device in, or give "
                                    "its port (ls /dev/ttyACM* /dev/ttyUSB*)",
                                    serial.port.string()));
  serial.baud = int(device.integer("baud", serial.baud, 50, 12'000'000));
  serial.timeout_ms = int(device.integer("timeout_ms", serial.timeout_ms, 2, 10'000));
  return serial;
}

// One number of a report map, { byte_offset, type, byte_order, scale }, that must fit a report
// of `size` bytes (whose first byte is its id when `id_byte`).
HidField parse_hid_field(const std::filesystem::path& file, const Section& parent,
                         std::string_view key, std::string_view scale_means, std::size_t size,
                         bool id_byte) {
  const toml::node* node = parent.raw().get(key);
  if (!node || !node->is_table())
    parent.fail(key, fmt::format("must be a table, e.g. {} = {{ byte_offset = 1, type = "
                                 "\"int16\", scale = 0.01 }} (scale: {})",
                                 key, scale_means));
  const Section s(file, *node->as_table(), parent.name() + "." + std::string(key),
                  {"byte_offset", "type", "byte_order", "scale"});
  HidField field;
  if (!s.has("byte_offset")) s.fail("byte_offset", "is missing: add e.g. byte_offset = 1");
  field.byte_offset = std::size_t(s.integer("byte_offset", 0, 0, 4095));
  field.type = *hid::value_type_from_name(s.choice(
      "type", "int16", {"int8", "uint8", "int16", "uint16", "int32", "uint32", "float32"}));
  field.byte_order = s.choice("byte_order", "little", {"little", "big"}) == "little"
                         ? hid::ByteOrder::little
                         : hid::ByteOrder::big;
  field.scale = s.number("scale", field.scale, -1e6, 1e6);
  if (const std::string problem = hid_field_problem(field, size, id_byte); !problem.empty())
    s.fail("byte_offset", problem + ": check the map against the device's report descriptor");
  return field;
}

HidSettings parse_hid(const std::filesystem::path& file, const Section& device) {
  HidSettings hid;
  hid.path = device.text("path", "");
  hid.vendor_id = std::uint16_t(device.integer("vendor_id", 0, 0, 0xffff));
  hid.product_id = std::uint16_t(device.integer("product_id", 0, 0, 0xffff));
  if (hid.path.empty() && (hid.vendor_id == 0 || hid.product_id == 0))
    device.fail("path",
                "names no device: give path = \"/dev/hidrawN\", or vendor_id and "
                "product_id (e.g. vendor_id = 0x256f, product_id = 0xc635)");
  hid.report_id = std::uint8_t(device.integer("report_id", 0, 0, 255));
  hid.report_size_bytes = std::size_t(device.integer("report_size_bytes", 64, 1, 4096));
  hid.timeout_ms = int(device.integer("timeout_ms", hid.timeout_ms, 2, 10'000));
  const toml::table* axes = device.table("axes");
  if (!axes)
    device.fail("axes",
                "is missing: add [device.axes] with x, y and z, e.g. x = { byte_offset "
                "= 1, type = \"int16\", scale = 0.01 } (scale: mm per unit)");
  const Section a(file, *axes, "device.axes", {"x", "y", "z"});
  for (std::size_t axis = 0; axis < 3; ++axis)
    hid.axes[axis] = parse_hid_field(file, a, std::string(1, "xyz"[axis]), "mm per unit",
                                     hid.report_size_bytes, hid.report_id != 0);
  if (device.table("buttons"))
    hid.buttons = parse_hid_field(file, device, "buttons", "unused", hid.report_size_bytes,
                                  hid.report_id != 0);
  if (const toml::table* force = device.table("force")) {
    const Section f(file, *force, "device.force",
                    {"report_id", "report_size_bytes", "x", "y", "z"});
    HidForceReport report;
    report.report_id = std::uint8_t(f.integer("report_id", 0, 0, 255));
    report.report_size_bytes = std::size_t(f.integer("report_size_bytes", 64, 2, 4096));
    for (std::size_t axis = 0; axis < 3; ++axis)
      report.axes[axis] = parse_hid_field(file, f, std::string(1, "xyz"[axis]), "units per N",
                                          report.report_size_bytes, true);
    hid.force = report;
  }
  return hid;
}

haptic::Calibration parse_calibration(const Section& s) {
  haptic::Calibration calibration;
  if (s.has("rotation")) {
    const std::vector<double> r = s.numbers("rotation", 9, -1, 1, "[1, 0, 0, 0, 1, 0, 0, 0, 1]");
    for (int row = 0; row < 3; ++row)
      for (int column = 0; column < 3; ++column)
        calibration.rotation[column][row] = r[std::size_t(row * 3 + column)];  // row-major
    if (const std::string problem = haptic::rotation_problem(calibration.rotation);
        !problem.empty())
      s.fail("rotation",
             problem + ": give a rotation, row-major, e.g. [1, 0, 0, 0, 1, 0, 0, 0, 1]");
  }
  calibration.translation_mm = point(s, "translation_mm", calibration.translation_mm);
  calibration.scale = s.number("scale", calibration.scale, 1e-3, 1e3);
  return calibration;
}

haptic::NeedleSettings parse_needle(const Section& s) {
  haptic::NeedleSettings needle;
  if (s.has("direction")) {
    needle.direction = point(s, "direction", {});
    if (glm::length(needle.direction) < 1e-9)
      s.fail("direction", "is [0, 0, 0]: give the hub-to-tip direction, e.g. [0, 1, 0]");
  }
  needle.max_force_n = s.number("max_force_n", needle.max_force_n, 0, 100);
  needle.ramp_s = s.number("ramp_s", needle.ramp_s, 0, 60);
  needle.anchor_relax_s = s.number("anchor_relax_s", needle.anchor_relax_s, 0, 3600);
  needle.slip_speed_mm_s = s.number("slip_speed_mm_s", needle.slip_speed_mm_s, 1e-3, 1000);
  return needle;
}

void parse_tissues(const std::filesystem::path& file, const Section& s,
                   haptic::TissueTable& tissues) {
  for (auto&& [key, node] : s.raw()) {
    const std::int32_t label = *haptic::label_of(key.str());  // the Section knew the key
    if (!node.is_table()) s.fail(key.str(), "must be a table [tissue.NAME]");
    const Section t(file, *node.as_table(), "tissue." + std::string(key.str()),
                    {"stiffness_n_mm", "puncture_force_n", "cutting_force_n", "friction_n_mm",
                     "damping_n_s_mm"});
    haptic::TissueParameters p = tissues.at(label);
    p.stiffness_n_mm = t.number("stiffness_n_mm", p.stiffness_n_mm, 0, 1000);
    p.puncture_force_n = t.number("puncture_force_n", p.puncture_force_n, 0, 1e6);
    p.cutting_force_n = t.number("cutting_force_n", p.cutting_force_n, 0, 100);
    p.friction_n_mm = t.number("friction_n_mm", p.friction_n_mm, 0, 10);
    p.damping_n_s_mm = t.number("damping_n_s_mm", p.damping_n_s_mm, 0, 10);
    tissues.set(label, p);
  }
}

std::string relative_to(const std::filesystem::path& file, const std::string& path) {
  const std::filesystem::path p(path);
  return (p.is_absolute() ? p : file.parent_path() / p).string();
}

}  // namespace

HapticsConfig load_config(const std::filesystem::path& file) {
  const toml::table root =
      config::read_file(file, "give the station's haptics TOML (docs/haptics.md)");
  HapticsConfig config;
  config.file = file;
  const Section top(file, root, "",
                    {"patient", "field_topic", "device_topic", "needle_topic", "stats_topic",
                     "field_stale_ms", "realtime_priority", "spin_us", "reconnect_ms", "device",
                     "calibration", "needle", "tissue"});
  config.patient = relative_to(file, top.required_text("patient", "\"patient.vdb\""));
  std::error_code error;
  if (!std::filesystem::is_regular_file(config.patient, error))
    top.fail("patient", fmt::format("names {}, which is not a file: give the patient package "
                                    "(.vdb) with the CT and labels",
                                    config.patient.string()));
  config.field_topic = top.name("field_topic", config.field_topic, "\"/model/field\"");
  config.device_topic = top.name("device_topic", config.device_topic, "\"/haptics/device\"");
  config.needle_topic = top.name("needle_topic", config.needle_topic, "\"/haptics/needle\"");
  config.stats_topic = top.name("stats_topic", config.stats_topic, "\"/haptics/stats\"");
  config.field_stale_ms = int(top.integer("field_stale_ms", config.field_stale_ms, 1, 60'000));
  config.realtime_priority = int(top.integer("realtime_priority", config.realtime_priority, 0, 99));
  config.spin_us = int(top.integer("spin_us", config.spin_us, 0, 900));
  config.reconnect_ms = int(top.integer("reconnect_ms", config.reconnect_ms, 1, 60'000));

  const toml::table* device_table = top.table("device");
  if (!device_table)
    throw ConfigError(
        fmt::format("{}: no [device] table: add one with backend = \"sim\", "
                    "\"topic\", \"serial\", \"hid\" or \"spacenav\" (docs/haptics.md)",
                    file.string()));
  const toml::node* backend = device_table->get("backend");
  if (!backend || !backend->is_string())
    throw ConfigError(fmt::format(
        "{}: [device] key \"backend\" is {}: give one of sim, topic, serial, hid, spacenav",
        config::where(file, backend ? backend->source() : device_table->source()),
        backend ? "not a string" : "missing"));
  config.backend = std::string(*backend->value<std::string_view>());
  if (config.backend == "sim") {
    const Section device(file, *device_table, "device",
                         {"backend", "name", "start_mm", "move", "loop"});
    config.device = parse_sim(file, device);
    config.device_name = device.name("name", "sim", "\"sim\"");
  } else if (config.backend == "topic") {
    const Section device(file, *device_table, "device", {"backend", "name", "topic"});
    config.device = TopicSettings{device.name("topic", "/haptics/device", "\"/haptics/device\"")};
    config.device_name = device.name("name", "replay", "\"replay\"");
  } else if (config.backend == "serial") {
    const Section device(file, *device_table, "device",
                         {"backend", "name", "port", "baud", "timeout_ms"});
    config.device = parse_serial(device);
    config.device_name = device.name("name", "serial", "\"serial\"");
  } else if (config.backend == "hid") {
    const Section device(file, *device_table, "device",
                         {"backend", "name", "path", "vendor_id", "product_id", "report_id",
                          "report_size_bytes", "timeout_ms", "axes", "buttons", "force"});
    config.device = parse_hid(file, device);
    config.device_name = device.name("name", "hid", "\"hid\"");
  } else if (config.backend == "spacenav") {
    const Section device(file, *device_table, "device",
                         {"backend", "name", "start_mm", "speed_mm_s", "full_scale"});
    SpacenavSettings spacenav;
    spacenav.start_mm = point(device, "start_mm", spacenav.start_mm);
    spacenav.speed_mm_s = device.number("speed_mm_s", spacenav.speed_mm_s, 0.01, 10'000);
    spacenav.full_scale = device.number("full_scale", spacenav.full_scale, 1, 1e6);
    config.device = spacenav;
    config.device_name = device.name("name", "spacenav", "\"spacenav\"");
  } else {
    throw ConfigError(fmt::format(
        "{}: [device] key \"backend\" is \"{}\": give one of sim, topic, serial, hid, spacenav",
        config::where(file, backend->source()), config.backend));
  }
  if (const toml::table* calibration = top.table("calibration"))
    config.calibration = parse_calibration(
        Section(file, *calibration, "calibration", {"rotation", "translation_mm", "scale"}));
  if (const toml::table* needle = top.table("needle"))
    config.needle = parse_needle(
        Section(file, *needle, "needle",
                {"direction", "max_force_n", "ramp_s", "anchor_relax_s", "slip_speed_mm_s"}));
  if (const toml::table* tissue = top.table("tissue")) {
    std::vector<std::string> names;
    for (const motion::TissueName& t : motion::tissue_names()) names.emplace_back(t.name);
    parse_tissues(file, Section(file, *tissue, "tissue", names), config.tissues);
  }
  return config;
}

}  // namespace tidal::services::haptics
