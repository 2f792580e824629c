// The hid backend's hidapi transport (services/spirometry/devices/hidapi.cpp, built with
// TIDAL_HID) without a device: this machine has no /dev/hidraw*, so the real path is exercised
// up to its failing open.
#include <gtest/gtest.h>

#include <string>

#include "services/spirometry/devices/hid.hpp"

namespace tidal::services::spirometry {
namespace {

// Needs: no HID device 16c0:0486 attached (true on the build machines: no /dev/hidraw*).
TEST(HidDevice, WithoutTheDeviceOpenSaysWhatToCheck) {
  HidSettings settings;
  settings.vendor_id = 0x16c0;
  settings.product_id = 0x0486;
  settings.report_id = 1;
  settings.byte_offset = 1;
  auto device = make_hid_device(settings);
  try {
    device->open();
    GTEST_SKIP() << "a 16c0:0486 HID device is attached here";
  } catch (const DeviceError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("hid 16c0:0486: cannot open"), std::string::npos) << what;
    EXPECT_NE(what.find("--list-hid"), std::string::npos) << what;
    EXPECT_NE(what.find("udev"), std::string::npos) << what;
  }
}

TEST(HidDevice, WithoutThePathOpenNamesThePath) {
  HidSettings settings;
  settings.path = "/dev/hidraw-tidal-test-absent";
  auto device = make_hid_device(settings);
  try {
    device->open();
    FAIL() << "opened " << settings.path;
  } catch (const DeviceError& error) {
    EXPECT_NE(std::string(error.what()).find("hid /dev/hidraw-tidal-test-absent: cannot open"),
              std::string::npos)
        << error.what();
  }
}

TEST(HidDevice, ListingWorksWithoutDevices) {
  for (const HidDeviceInfo& info : list_hid_devices()) EXPECT_FALSE(info.path.empty());
}

}  // namespace
}  // namespace tidal::services::spirometry
