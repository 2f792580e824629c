// One HID device through hidapi (hidraw): the operating-system seam that tidal-spirometry's and
// tidal-haptics' hid backends share. Built with TIDAL_HID. Failures carry hidapi's own reason
// (without its full stop) for the caller to put in a message that says which device and what
// to do.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "base/result.hpp"

struct hid_device_;

namespace tidal::hid {

// What hidapi sees (hid_enumerate).
struct DeviceInfo {
  std::string path;
  std::uint16_t vendor_id = 0;
  std::uint16_t product_id = 0;
  std::string manufacturer;
  std::string product;
  int interface_number = -1;
};
Result<std::vector<DeviceInfo>> list_devices();

class HidapiDevice {
 public:
  HidapiDevice() = default;
  HidapiDevice(const HidapiDevice&) = delete;
  HidapiDevice& operator=(const HidapiDevice&) = delete;
  ~HidapiDevice() { close(); }

  // By `path` when it is not empty, else the first device of vendor_id:product_id.
  Status open(const std::string& path, std::uint16_t vendor_id, std::uint16_t product_id);
  // One input report into `report`: its size, or 0 when none came within `timeout_ms` (0: do
  // not wait).
  Result<std::size_t> read(std::span<std::uint8_t> report, int timeout_ms);
  Status write(std::span<const std::uint8_t> report);
  void close() noexcept;

 private:
  hid_device_* device_ = nullptr;
};

}  // namespace tidal::hid
