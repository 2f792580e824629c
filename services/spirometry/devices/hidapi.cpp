// The hid backend's one operating-system seam: hidapi (hidraw). Built with TIDAL_HID; without
// it, backends.cpp says the build lacks it.
#include <fmt/format.h>
#include <hidapi/hidapi.h>

#include "services/spirometry/devices/hid.hpp"

namespace tidal::services::spirometry {

namespace {

// hidapi reports in wide strings; its messages and names are ASCII in practice.
std::string narrow(const wchar_t* text) {
  std::string out;
  if (text == nullptr) return out;
  for (; *text != L'\0'; ++text) out.push_back(*text < 128 ? static_cast<char>(*text) : '?');
  return out;
}

// hidapi's message without its closing full stop, to sit inside ours.
std::string hidapi_error(hid_device* device) {
  std::string text = narrow(hid_error(device));
  while (!text.empty() && (text.back() == '.' || text.back() == ' ')) text.pop_back();
  return text.empty() ? "no reason given" : text;
}

void start_hidapi() {
  if (hid_init() != 0)
    throw DeviceError(fmt::format("hid: hidapi cannot start: {}", hidapi_error(nullptr)));
}

class HidapiTransport final : public HidTransport {
 public:
  explicit HidapiTransport(const HidSettings& settings) : settings_(settings) {}
  ~HidapiTransport() override { close(); }

  void open() override {
    close();
    start_hidapi();
    device_ = settings_.path.empty() ? hid_open(settings_.vendor_id, settings_.product_id, nullptr)
                                     : hid_open_path(settings_.path.c_str());
    if (device_ == nullptr) {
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
          hid_device_name(settings_), hidapi_error(nullptr), list_hid_devices().size(), rule));
    }
  }

  Result<std::size_t> read_report(std::span<std::uint8_t> report,
                                  std::chrono::milliseconds timeout) override {
    const int count =
        hid_read_timeout(device_, report.data(), report.size(), static_cast<int>(timeout.count()));
    if (count < 0)
      return Failed{fmt::format("hid {}: read failed ({}); reconnecting",
                                hid_device_name(settings_), hidapi_error(device_))};
    return static_cast<std::size_t>(count);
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

std::unique_ptr<HidTransport> make_hidapi_transport(const HidSettings& settings) {
  return std::make_unique<HidapiTransport>(settings);
}

std::vector<HidDeviceInfo> list_hid_devices() {
  start_hidapi();
  std::vector<HidDeviceInfo> devices;
  hid_device_info* first = hid_enumerate(0, 0);
  for (const hid_device_info* info = first; info != nullptr; info = info->next) {
    devices.push_back({info->path != nullptr ? info->path : "", info->vendor_id, info->product_id,
                       narrow(info->manufacturer_string), narrow(info->product_string),
                       info->interface_number});
  }
  hid_free_enumeration(first);
  return devices;
}

}  // namespace tidal::services::spirometry
