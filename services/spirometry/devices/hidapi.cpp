// The hid backend's one operating-system seam: hidapi (libs/hid). Built with TIDAL_HID; without
// it, backends.cpp says the build lacks it.
#include <fmt/format.h>

#include "hid/hidapi_device.hpp"
#include "services/spirometry/devices/hid.hpp"

namespace tidal::services::spirometry {

namespace {

class HidapiTransport final : public HidTransport {
 public:
  explicit HidapiTransport(const HidSettings& settings) : settings_(settings) {}

  void open() override {
    const Status opened = device_.open(settings_.path, settings_.vendor_id, settings_.product_id);
    if (opened) return;
    const std::string rule =
        settings_.vendor_id != 0
            ? fmt::format(
                  "SUBSYSTEM==\"hidraw\", ATTRS{{idVendor}}==\"{:04x}\", "
                  "ATTRS{{idProduct}}==\"{:04x}\", MODE=\"0660\", GROUP=\"plugdev\"",
                  settings_.vendor_id, settings_.product_id)
            : std::string("SUBSYSTEM==\"hidraw\", MODE=\"0660\", GROUP=\"plugdev\"");
    throw DeviceError(fmt::format(
        "hid {}: cannot open ({}). Check that it is plugged in (hidapi sees {} HID devices "
        "now; `tidal-spirometry --list-hid` lists them) and that this user may open its "
        "/dev/hidraw* node (a udev rule in /etc/udev/rules.d/: {})",
        hid_device_name(settings_), opened.error(), list_hid_devices().size(), rule));
  }

  Result<std::size_t> read_report(std::span<std::uint8_t> report,
                                  std::chrono::milliseconds timeout) override {
    Result<std::size_t> count = device_.read(report, int(timeout.count()));
    if (!count)
      return Failed{fmt::format("hid {}: read failed ({}); reconnecting",
                                hid_device_name(settings_), count.error())};
    return count;
  }

  void close() noexcept override { device_.close(); }

 private:
  HidSettings settings_;
  hid::HidapiDevice device_;
};

}  // namespace

std::unique_ptr<HidTransport> make_hidapi_transport(const HidSettings& settings) {
  return std::make_unique<HidapiTransport>(settings);
}

std::vector<HidDeviceInfo> list_hid_devices() {
  Result<std::vector<hid::DeviceInfo>> devices = hid::list_devices();
  if (!devices) throw DeviceError(fmt::format("hid: hidapi cannot start: {}", devices.error()));
  return std::move(*devices);
}

}  // namespace tidal::services::spirometry
