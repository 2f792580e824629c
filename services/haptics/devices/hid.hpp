// A generic HID device through hidapi (backend "hid"), by a report map (docs/haptics.md): three
// position axes, each a number at a byte offset of one input report scaled to mm, optional
// buttons, and, for a device with motors, an output report carrying the force's three axes.
// A SpaceMouse read through hidapi is one such map (its translation report). An operating-system
// seam (HidReports) separates hidapi from the decoding, so tests hand over synthetic reports.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hid/report_values.hpp"
#include "services/haptics/device.hpp"

namespace tidal::services::haptics {

// A number in a report: where it is, how it is stored, and its scale (mm per unit for an axis,
// units per N for a force; unused for buttons, whose bits are taken as they are).
struct HidField {
  std::size_t byte_offset = 0;  // from the report's first byte, its id byte when numbered
  hid::ValueType type = hid::ValueType::int16;
  hid::ByteOrder byte_order = hid::ByteOrder::little;
  double scale = 1;
};

struct HidForceReport {
  std::uint8_t report_id = 0;  // written as the first byte (0: an unnumbered report)
  std::size_t report_size_bytes = 64;
  std::array<HidField, 3> axes;  // x, y, z in the device frame
};

struct HidSettings {
  // Which device: `path` (e.g. "/dev/hidraw3") wins; else the first with vendor_id:product_id.
  std::string path;
  std::uint16_t vendor_id = 0, product_id = 0;
  std::uint8_t report_id = 0;  // the input report with the axes; 0: the device numbers none
  std::size_t report_size_bytes = 64;
  std::array<HidField, 3> axes;         // x, y, z: mm per unit
  std::optional<HidField> buttons;      // in the same report
  std::optional<HidForceReport> force;  // none: a device without motors
  int timeout_ms = 100;                 // no axes report for this long: a fault
};

// "hid /dev/hidraw3" or "hid 256f:c635", for messages.
std::string describe_hid(const HidSettings& settings);
// Why `field` does not fit a report of `size` bytes whose first byte is its id (`id_byte`: a
// numbered input report, or any output report, as hidapi writes them); empty when it fits.
std::string hid_field_problem(const HidField& field, std::size_t size, bool id_byte);
// What in the settings no report could satisfy (a field past the report's end, a report id
// byte taken for a value), naming the field; empty when nothing is.
std::string hid_settings_problem(const HidSettings& settings);

// Where reports come from and go to: hidapi, or a test. One thread at a time uses it.
class HidReports {
 public:
  virtual ~HidReports() = default;
  // Throws DeviceError saying what to check.
  virtual void open() = 0;
  // The next input report that is waiting, copied into `report` as hidapi lays it out; its
  // length, 0 when none is waiting (it never waits), or a failure. Never throws.
  virtual Result<std::size_t> read(std::span<std::uint8_t> report) = 0;
  virtual Status write(std::span<const std::uint8_t> report) = 0;
  virtual void close() noexcept = 0;
};

// hidapi (hidraw): hid_open_path, or hid_open by vendor:product. Without TIDAL_HID its open()
// says the build lacks hidapi.
std::unique_ptr<HidReports> make_hidapi_reports(const HidSettings& settings);

class HidDevice final : public Device {
 public:
  HidDevice(HidSettings settings, std::unique_ptr<HidReports> reports);
  void open() override;
  // Takes every waiting report; the newest axes report is the reading. Other report ids are
  // skipped; an axes report too short for the map is a failure (the map does not fit the
  // device), and so is none for timeout_ms.
  Result<std::optional<DeviceReading>> read() override;
  // One output report with the force (devices with `force` only), written without waiting.
  Status command_force(const glm::dvec3& force_n, std::uint64_t answers) override;
  void close() noexcept override { reports_->close(); }
  std::string describe() const override { return describe_hid(settings_); }
  bool has_force() const override { return settings_.force.has_value(); }

 private:
  HidSettings settings_;
  std::unique_ptr<HidReports> reports_;
  std::vector<std::uint8_t> in_, out_;  // sized once: read() and command_force() allocate nothing
  std::uint64_t last_report_ns_ = 0;
  std::uint64_t reports_read_ = 0;  // the readings' seq
};

}  // namespace tidal::services::haptics
