// Which backends this build of tidal-spirometry has (TIDAL_MODBUS, TIDAL_HID, TIDAL_V4L2): the
// device a configuration names, or an error at start-up that says the build lacks it. sim and
// file are always built, and so are hid recordings and the v4l2 synthetic marker, which need no
// library.
#include <fmt/format.h>

#include "services/spirometry/config.hpp"
#include "services/spirometry/devices/file.hpp"
#include "services/spirometry/devices/hid.hpp"
#include "services/spirometry/devices/sim.hpp"
#include "services/spirometry/devices/v4l2.hpp"
#if TIDAL_HAVE_MODBUS
#include "services/spirometry/devices/modbus.hpp"
#endif

namespace tidal::services::spirometry {

namespace {

[[noreturn]] void lacking(const SpirometryConfig& config, std::string_view what,
                          std::string_view part, std::string_view package,
                          std::string_view instead) {
  throw ConfigError(fmt::format(
      "{}: [device] backend = \"{}\" needs {}, which this build of tidal-spirometry lacks "
      "(configured with TIDAL_{}=OFF, or {} was missing): rebuild with it, or {}",
      config.file.string(), config.backend, what, part, package, instead));
}

}  // namespace

std::unique_ptr<Device> make_device(const SpirometryConfig& config) {
  if (const auto* modbus = std::get_if<ModbusSettings>(&config.device)) {
#if TIDAL_HAVE_MODBUS
    return std::make_unique<ModbusDevice>(*modbus);
#else
    (void)modbus;
    lacking(config, "libmodbus", "MODBUS", "libmodbus-dev",
            "try the configuration with backend = \"sim\" or \"file\"");
#endif
  }
  if (const auto* sim = std::get_if<SimSettings>(&config.device))
    return std::make_unique<SimDevice>(*sim);
  if (const auto* hid = std::get_if<HidSettings>(&config.device)) {
    if (!TIDAL_HAVE_HID && hid->recording.empty())
      lacking(config, "hidapi for a real device", "HID", "libhidapi-dev",
              "replay a recorded device with recording = \"FILE\"");
    return make_hid_device(*hid);
  }
  if (const auto* camera = std::get_if<CameraSettings>(&config.device)) {
    if (!TIDAL_HAVE_V4L2 && !camera->synthetic)
      lacking(config, "libv4l2 for a real camera", "V4L2", "libv4l-dev",
              "use the synthetic marker with synthetic = true");
    return make_v4l2_device(*camera);
  }
  return std::make_unique<FileDevice>(std::get<FileSettings>(config.device));
}

#if !TIDAL_HAVE_HID
namespace {
// A real device in a build without hidapi: described as usual, refused at open().
class NoHidapiTransport final : public HidTransport {
 public:
  explicit NoHidapiTransport(const HidSettings& settings) : name_(hid_device_name(settings)) {}
  void open() override {
    throw DeviceError(
        fmt::format("hid {}: this build of tidal-spirometry has no hidapi (TIDAL_HID)", name_));
  }
  Result<std::size_t> read_report(std::span<std::uint8_t>, std::chrono::milliseconds) override {
    return 0;
  }
  void close() noexcept override {}

 private:
  std::string name_;
};
}  // namespace

std::unique_ptr<HidTransport> make_hidapi_transport(const HidSettings& settings) {
  return std::make_unique<NoHidapiTransport>(settings);
}

std::vector<HidDeviceInfo> list_hid_devices() {
  throw DeviceError(
      "hid: this build of tidal-spirometry has no hidapi (configured with TIDAL_HID=OFF, or "
      "libhidapi-dev was missing): rebuild with it to list HID devices");
}
#endif

#if !TIDAL_HAVE_V4L2
namespace {
// A real camera in a build without libv4l2: refused at open().
class NoCameraSource final : public FrameSource {
 public:
  explicit NoCameraSource(std::string device) : device_(std::move(device)) {}
  void open() override {
    throw DeviceError(fmt::format(
        "v4l2 {}: this build of tidal-spirometry has no libv4l2 (TIDAL_V4L2)", device_));
  }
  Result<std::optional<Frame>> next(std::chrono::milliseconds) override { return std::nullopt; }
  void close() noexcept override {}

 private:
  std::string device_;
};
}  // namespace

std::unique_ptr<FrameSource> make_v4l2_frame_source(const CameraSettings& settings) {
  return std::make_unique<NoCameraSource>(settings.device);
}
#endif

}  // namespace tidal::services::spirometry
