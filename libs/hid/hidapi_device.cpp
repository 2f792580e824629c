#include "hid/hidapi_device.hpp"

#include <hidapi/hidapi.h>

namespace tidal::hid {

namespace {

// hidapi reports in wide strings; its messages and names are ASCII in practice.
std::string narrow(const wchar_t* text) {
  std::string out;
  for (; text != nullptr && *text != L'\0'; ++text) out.push_back(*text < 128 ? char(*text) : '?');
  return out;
}

// hidapi's message without its closing full stop, to sit inside the caller's.
Failed hidapi_failure(hid_device* device) {
  std::string text = narrow(hid_error(device));
  while (!text.empty() && (text.back() == '.' || text.back() == ' ')) text.pop_back();
  return Failed{text.empty() ? "no reason given" : text};
}

}  // namespace

Result<std::vector<DeviceInfo>> list_devices() {
  if (hid_init() != 0) return hidapi_failure(nullptr);
  std::vector<DeviceInfo> devices;
  hid_device_info* first = hid_enumerate(0, 0);
  for (const hid_device_info* info = first; info != nullptr; info = info->next)
    devices.push_back({info->path != nullptr ? info->path : "", info->vendor_id, info->product_id,
                       narrow(info->manufacturer_string), narrow(info->product_string),
                       info->interface_number});
  hid_free_enumeration(first);
  return devices;
}

Status HidapiDevice::open(const std::string& path, std::uint16_t vendor_id,
                          std::uint16_t product_id) {
  close();
  if (hid_init() != 0) return hidapi_failure(nullptr);
  device_ = path.empty() ? hid_open(vendor_id, product_id, nullptr) : hid_open_path(path.c_str());
  if (device_ == nullptr) return hidapi_failure(nullptr);
  return {};
}

Result<std::size_t> HidapiDevice::read(std::span<std::uint8_t> report, int timeout_ms) {
  const int count = hid_read_timeout(device_, report.data(), report.size(), timeout_ms);
  if (count < 0) return hidapi_failure(device_);
  return std::size_t(count);
}

Status HidapiDevice::write(std::span<const std::uint8_t> report) {
  if (hid_write(device_, report.data(), report.size()) < 0) return hidapi_failure(device_);
  return {};
}

void HidapiDevice::close() noexcept {
  if (device_ != nullptr) hid_close(device_);
  device_ = nullptr;
}

}  // namespace tidal::hid
