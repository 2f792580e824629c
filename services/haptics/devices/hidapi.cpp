// The hid backend's one operating-system seam: hidapi (libs/hid). Built with TIDAL_HID; without
// it, backends.cpp gives a seam whose open() says the build lacks it.
#include <fmt/format.h>

#include "hid/hidapi_device.hpp"
#include "services/haptics/devices/hid.hpp"

namespace tidal::services::haptics {

namespace {

class HidapiReports final : public HidReports {
 public:
  explicit HidapiReports(HidSettings settings) : settings_(std::move(settings)) {}

  void open() override {
    const Status opened = device_.open(settings_.path, settings_.vendor_id, settings_.product_id);
    if (opened) return;
    const Result<std::vector<hid::DeviceInfo>> seen = hid::list_devices();
    throw DeviceError(fmt::format(
        "{}: cannot open ({}); hidapi sees {} HID devices: is it plugged in, and may this user "
        "open its /dev/hidraw* node (a udev rule, docs/haptics.md)?",
        describe_hid(settings_), opened.error(), seen ? seen->size() : 0));
  }

  Result<std::size_t> read(std::span<std::uint8_t> report) override {
    Result<std::size_t> count = device_.read(report, 0);  // never waits: the loop's tick
    if (!count)
      return Failed{fmt::format("{}: read failed ({}); reconnecting", describe_hid(settings_),
                                count.error())};
    return count;
  }

  Status write(std::span<const std::uint8_t> report) override {
    if (const Status written = device_.write(report); !written)
      return Failed{fmt::format("{}: writing the force report failed ({})", describe_hid(settings_),
                                written.error())};
    return {};
  }

  void close() noexcept override { device_.close(); }

 private:
  HidSettings settings_;
  hid::HidapiDevice device_;
};

}  // namespace

std::unique_ptr<HidReports> make_hidapi_reports(const HidSettings& settings) {
  return std::make_unique<HidapiReports>(settings);
}

}  // namespace tidal::services::haptics
