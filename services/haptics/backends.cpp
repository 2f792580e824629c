// Which backends this build of tidal-haptics has: sim, topic and serial always; hid with
// TIDAL_HID (hidapi) and spacenav with TIDAL_SPACENAV (libspnav). A backend the build lacks is
// still made: its open() says what is missing, as a device that is not there would.
#include <fmt/format.h>

#include "services/haptics/config.hpp"
#include "services/haptics/devices/hid.hpp"
#include "services/haptics/devices/serial.hpp"
#include "services/haptics/devices/sim.hpp"
#include "services/haptics/devices/spacenav.hpp"
#include "services/haptics/devices/topic.hpp"

namespace tidal::services::haptics {

std::unique_ptr<Device> make_device(const HapticsConfig& config) {
  if (const auto* sim = std::get_if<SimSettings>(&config.device))
    return std::make_unique<SimDevice>(*sim);
  if (const auto* topic = std::get_if<TopicSettings>(&config.device))
    return std::make_unique<TopicDevice>(*topic);
  if (const auto* hid = std::get_if<HidSettings>(&config.device))
    return std::make_unique<HidDevice>(*hid, make_hidapi_reports(*hid));
  if (const auto* spacenav = std::get_if<SpacenavSettings>(&config.device))
    return std::make_unique<SpacenavDevice>(*spacenav, make_libspnav_events());
  return std::make_unique<SerialDevice>(std::get<SerialSettings>(config.device));
}

namespace {

// Refuses at open(), naming what this build lacks.
template <typename Seam>
class Lacking;

template <>
class Lacking<HidReports> final : public HidReports {
 public:
  explicit Lacking(std::string name) : name_(std::move(name)) {}
  void open() override {
    throw DeviceError(fmt::format(
        "{}: this build of tidal-haptics has no hidapi (TIDAL_HID; apt install libhidapi-dev "
        "and rebuild)",
        name_));
  }
  Result<std::size_t> read(std::span<std::uint8_t>) override { return std::size_t(0); }
  Status write(std::span<const std::uint8_t>) override { return {}; }
  void close() noexcept override {}

 private:
  std::string name_;
};

template <>
class Lacking<SpacenavEvents> final : public SpacenavEvents {
 public:
  void open() override {
    throw DeviceError(
        "spacenav: this build of tidal-haptics has no libspnav (TIDAL_SPACENAV; apt install "
        "libspnav-dev and rebuild)");
  }
  Result<bool> poll(SpaceEvent&) override { return false; }
  void close() noexcept override {}
};

}  // namespace

#if !TIDAL_HAVE_HID
std::unique_ptr<HidReports> make_hidapi_reports(const HidSettings& settings) {
  return std::make_unique<Lacking<HidReports>>(describe_hid(settings));
}
#endif
#if !TIDAL_HAVE_SPACENAV
std::unique_ptr<SpacenavEvents> make_libspnav_events() {
  return std::make_unique<Lacking<SpacenavEvents>>();
}
#endif

}  // namespace tidal::services::haptics
