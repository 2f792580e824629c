// The `hid` backend: a USB HID spirometer (or any HID device that reports one breathing
// number) through hidapi's hidraw backend. A transport seam separates the operating-system
// call (hidapi) from everything else, so recorded report bytes run the same decoding code.
//
// raw is the decoded number in the device's own units; the service calibrates it
// (raw * scale + offset = ml, or ml/s for a flow).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hid/hidapi_device.hpp"
#include "hid/report_values.hpp"
#include "services/spirometry/device.hpp"

namespace tidal::services::spirometry {

struct HidSettings {
  // Which device: `path` (as hid_enumerate / --list-hid gives it, e.g. "/dev/hidraw3") wins;
  // when it is empty, the first device with vendor_id:product_id is opened.
  std::uint16_t vendor_id = 0;
  std::uint16_t product_id = 0;
  std::string path;
  // Replay a recorded file instead of opening a device (format: make_recorded_hid_transport).
  // When set, vendor_id/product_id/path only label messages.
  std::filesystem::path recording;
  // Reports whose first byte is not report_id are ignored. 0: the device does not number its
  // reports (hidapi then hands over the data without an id byte) and every report is used.
  std::uint8_t report_id = 0;
  // Where the value starts, counted from the first byte hidapi returns: the report id is byte 0
  // when report_id != 0.
  std::size_t byte_offset = 0;
  hid::ValueType type = hid::ValueType::int16;  // how the value is stored (hid/report_values.hpp)
  hid::ByteOrder byte_order = hid::ByteOrder::little;
  // The largest report the device sends, report id byte included (64: a full-speed USB
  // interrupt packet).
  std::size_t report_size_bytes = 64;
  Quantity quantity = Quantity::volume;
  double rate_hz = 50;  // reports per second the device sends; the service's stale timing
};

// "/dev/hidraw3" or "16c0:0486": the device the settings name, for messages.
std::string hid_device_name(const HidSettings& settings);
// What is wrong with settings that no device could satisfy (the value does not fit in the
// report, a rate that is not positive), in words naming the setting; nullopt when none is.
std::optional<std::string> hid_settings_problem(const HidSettings& settings);

// Where reports come from: hidapi, or a recording. One thread uses a transport.
class HidTransport {
 public:
  virtual ~HidTransport() = default;
  // Throws DeviceError saying what to check.
  virtual void open() = 0;
  // Copies the next input report into `report` (laid out as hidapi returns it) and returns
  // its length; 0 when none came within `timeout`; a failure when the device failed. Never
  // throws.
  virtual Result<std::size_t> read_report(std::span<std::uint8_t> report,
                                          std::chrono::milliseconds timeout) = 0;
  virtual void close() noexcept = 0;
};

// The real device through hidapi (hid_open_path, or hid_open by vendor:product).
std::unique_ptr<HidTransport> make_hidapi_transport(const HidSettings& settings);

// Replays a recorded device. The file is text, one input report per line:
//   <milliseconds since the first report> <report bytes in hex>
// e.g. "20.0 01 2c 01", bytes separated by spaces or not; '#' starts a comment, blank lines
// are skipped. open() reads and checks the whole file (errors name file:line) and read_report
// hands the reports over at their recorded times from open() on. After the last report it
// returns 0 (no report): a replay ends stale, it does not loop.
std::unique_ptr<HidTransport> make_recorded_hid_transport(std::filesystem::path recording);

// A Device over any HidTransport: reads reports, skips other report ids, decodes the value.
// A report of the right id that is too short to hold the value is a failed read (the
// settings do not match the device; the message gives both lengths). A float32 that is NaN or
// infinite gives a Reading with QUALITY_OUT_OF_RANGE and the last good raw value (0 before
// the first), so no wrong number is ever marked good.
class HidDevice final : public Device {
 public:
  HidDevice(HidSettings settings, std::unique_ptr<HidTransport> transport);
  void open() override;
  Result<std::optional<Reading>> read(std::chrono::milliseconds timeout) override;
  void close() noexcept override;
  std::string describe() const override;  // "hid 16c0:0486 report 1", "hid /dev/hidraw3 ..."
  std::string source() const override { return "hid"; }
  Quantity quantity() const override { return settings_.quantity; }
  double rate_hz() const override { return settings_.rate_hz; }

 private:
  HidSettings settings_;
  std::unique_ptr<HidTransport> transport_;
  std::vector<std::uint8_t> report_;
  double last_good_raw_ = 0;
};

// The device the settings describe: over the recording when `recording` is set, else hidapi.
std::unique_ptr<Device> make_hid_device(const HidSettings& settings);

// What hidapi sees (hid_enumerate), for `--list-hid` and error messages. Throws DeviceError
// when hidapi cannot start.
using HidDeviceInfo = hid::DeviceInfo;
std::vector<HidDeviceInfo> list_hid_devices();

}  // namespace tidal::services::spirometry
