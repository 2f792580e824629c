#include "services/haptics/devices/hid.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "base/clock.hpp"

namespace tidal::services::haptics {

namespace {

std::size_t end_of(const HidField& field) {
  return field.byte_offset + hid::value_bytes(field.type);
}

// hid_field_problem, naming the field.
std::string field_problem(const HidField& field, std::string_view name, std::size_t size,
                          bool id_byte) {
  const std::string problem = hid_field_problem(field, size, id_byte);
  return problem.empty() ? problem : fmt::format("{}: {}", name, problem);
}

}  // namespace

std::string hid_field_problem(const HidField& field, std::size_t size, bool id_byte) {
  if (id_byte && field.byte_offset == 0)
    return "byte_offset 0 is the report id byte; give 1 or more";
  if (end_of(field) > size)
    return fmt::format("bytes {}..{} ({}) do not fit in report_size_bytes = {}", field.byte_offset,
                       end_of(field) - 1, hid::value_type_name(field.type), size);
  return {};
}

std::string describe_hid(const HidSettings& settings) {
  if (!settings.path.empty()) return "hid " + settings.path;
  return fmt::format("hid {:04x}:{:04x}", settings.vendor_id, settings.product_id);
}

std::string hid_settings_problem(const HidSettings& s) {
  constexpr std::string_view kAxes[] = {"axes.x", "axes.y", "axes.z"};
  for (std::size_t a = 0; a < 3; ++a)
    if (auto problem = field_problem(s.axes[a], kAxes[a], s.report_size_bytes, s.report_id != 0);
        !problem.empty())
      return problem;
  if (s.buttons)
    if (auto problem = field_problem(*s.buttons, "buttons", s.report_size_bytes, s.report_id != 0);
        !problem.empty())
      return problem;
  if (s.force) {
    constexpr std::string_view kForce[] = {"force.x", "force.y", "force.z"};
    for (std::size_t a = 0; a < 3; ++a)
      if (auto problem =
              field_problem(s.force->axes[a], kForce[a], s.force->report_size_bytes, true);
          !problem.empty())
        return problem;
  }
  return {};
}

HidDevice::HidDevice(HidSettings settings, std::unique_ptr<HidReports> reports)
    : settings_(std::move(settings)),
      reports_(std::move(reports)),
      in_(settings_.report_size_bytes),
      out_(settings_.force ? settings_.force->report_size_bytes : 0) {}

void HidDevice::open() {
  if (const std::string problem = hid_settings_problem(settings_); !problem.empty())
    throw DeviceError(fmt::format("{}: {}", describe(), problem));
  reports_->open();
  last_report_ns_ = monotonic_ns();
}

Result<std::optional<DeviceReading>> HidDevice::read() {
  std::optional<DeviceReading> newest;
  std::size_t needed = 0;
  for (const HidField& axis : settings_.axes) needed = std::max(needed, end_of(axis));
  if (settings_.buttons) needed = std::max(needed, end_of(*settings_.buttons));
  while (true) {
    const Result<std::size_t> got = reports_->read(in_);
    if (!got) return Failed{got.error()};
    if (*got == 0) break;
    if (settings_.report_id != 0 && in_[0] != settings_.report_id) continue;  // another report
    if (*got < needed)
      return Failed{fmt::format(
          "{}: a report of {} bytes is too short for the report map (bytes up to {}); check "
          "byte_offset, type and report_id against the device's report descriptor",
          describe(), *got, needed - 1)};
    const std::span<const std::uint8_t> report(in_.data(), *got);
    DeviceReading reading;
    for (std::size_t a = 0; a < 3; ++a) {
      const HidField& axis = settings_.axes[a];
      reading.position_mm[int(a)] =
          hid::decode_value(report.subspan(axis.byte_offset), axis.type, axis.byte_order) *
          axis.scale;
    }
    if (settings_.buttons)
      reading.buttons =
          std::uint32_t(hid::decode_value(report.subspan(settings_.buttons->byte_offset),
                                          settings_.buttons->type, settings_.buttons->byte_order));
    reading.seq = ++reports_read_;
    newest = reading;
  }
  const std::uint64_t now = monotonic_ns();
  if (newest) {
    last_report_ns_ = now;
  } else if (now - last_report_ns_ > std::uint64_t(settings_.timeout_ms) * 1'000'000u) {
    return Failed{
        fmt::format("{}: no report for {} ms; reconnecting", describe(), settings_.timeout_ms)};
  }
  return newest;
}

Status HidDevice::command_force(const glm::dvec3& force_n, std::uint64_t) {
  if (!settings_.force) return {};
  const HidForceReport& report = *settings_.force;
  std::fill(out_.begin(), out_.end(), 0);
  out_[0] = report.report_id;  // hidapi's first byte: the id, 0 for an unnumbered report
  for (std::size_t a = 0; a < 3; ++a) {
    const HidField& axis = report.axes[a];
    hid::encode_value(force_n[int(a)] * axis.scale,
                      std::span<std::uint8_t>(out_).subspan(axis.byte_offset), axis.type,
                      axis.byte_order);
  }
  return reports_->write(out_);
}

}  // namespace tidal::services::haptics
