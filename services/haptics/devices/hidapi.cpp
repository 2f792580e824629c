// The hid backend's one operating-system seam: hidapi (hidraw). Built with TIDAL_HID; without
// it, backends.cpp gives a seam whose open() says the build lacks it.
#include <fmt/format.h>
#include <hidapi/hidapi.h>

#include "services/haptics/devices/hid.hpp"

namespace tidal::services::haptics {

namespace {

// hidapi's wide-string message, ASCII in practice, without its closing full stop.
std::string hidapi_error(hid_device* device) {
  std::string text;
  for (const wchar_t* c = hid_error(device); c != nullptr && *c != L'\0'; ++c)
    text.push_back(*c < 128 ? char(*c) : '?');
  while (!text.empty() && (text.back() == '.' || text.back() == ' ')) text.pop_back();
  return text.empty() ? "no reason given" : text;
}

class HidapiReports final : public HidReports {
 public:
  explicit HidapiReports(HidSettings settings) : settings_(std::move(settings)) {}
  ~HidapiReports() override { close(); }

  void open() override {
    close();
    if (hid_init() != 0)
      throw DeviceError(fmt::format("{}: hidapi cannot start: {}", describe_hid(settings_),
                                    hidapi_error(nullptr)));
    device_ = settings_.path.empty() ? hid_open(settings_.vendor_id, settings_.product_id, nullptr)
                                     : hid_open_path(settings_.path.c_str());
    if (device_ == nullptr) {
      hid_device_info* all = hid_enumerate(0, 0);
      int count = 0;
      for (const hid_device_info* d = all; d != nullptr; d = d->next) ++count;
      hid_free_enumeration(all);
      throw DeviceError(fmt::format(
          "{}: cannot open ({}); hidapi sees {} HID devices: is it plugged in, and may this user "
          "open its /dev/hidraw* node (a udev rule, docs/haptics.md)?",
          describe_hid(settings_), hidapi_error(nullptr), count));
    }
    hid_set_nonblocking(device_, 1);
  }

  Result<std::size_t> read(std::span<std::uint8_t> report) override {
    const int count = hid_read(device_, report.data(), report.size());
    if (count < 0)
      return Failed{fmt::format("{}: read failed ({}); reconnecting", describe_hid(settings_),
                                hidapi_error(device_))};
    return std::size_t(count);
  }

  Status write(std::span<const std::uint8_t> report) override {
    if (hid_write(device_, report.data(), report.size()) < 0)
      return Failed{fmt::format("{}: writing the force report failed ({})", describe_hid(settings_),
                                hidapi_error(device_))};
    return {};
  }

  void close() noexcept override {
    if (device_ != nullptr) hid_close(device_);
    device_ = nullptr;
  }

 private:
  HidSettings settings_;
  hid_device* device_ = nullptr;
};

}  // namespace

std::unique_ptr<HidReports> make_hidapi_reports(const HidSettings& settings) {
  return std::make_unique<HidapiReports>(settings);
}

}  // namespace tidal::services::haptics
