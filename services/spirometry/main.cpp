// tidal-spirometry: the spirometry service. Flags, signals and wiring; the logic is
// spirometry.cpp, the processing signal.cpp, the backends devices/.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <exception>

#include "program/flags.hpp"
#include "program/output.hpp"
#include "services/spirometry/config.hpp"
#include "services/spirometry/devices/hid.hpp"
#include "services/spirometry/spirometry.hpp"

namespace {
std::atomic<bool> stop_requested{false};
}  // namespace

int main(int argc, char** argv) {
  using namespace tidal::services::spirometry;
  tidal::program::survive_lost_readers();  // `… 2>&1 | head -1` must not stop the service

  std::string config_path;
  std::string topic = "/breathing/surrogate";
  CLI::App app{"tidal-spirometry: turns a breathing device into /breathing/surrogate samples",
               "tidal-spirometry"};
  auto* config_option =
      app.add_option("--config", config_path, "the device's TOML file (docs/spirometry.md)");
  app.add_option("--topic", topic, "SurrogateSample topic to publish")
      ->check(tidal::program::topic_name())
      ->capture_default_str();
  bool list_hid = false;
  app.add_flag("--list-hid", list_hid, "list the HID devices hidapi sees (for [device] path)")
      ->excludes(config_option);
  try {
    app.parse(argc, argv);
    if (!list_hid && config_option->count() == 0)
      throw CLI::RequiredError("--config FILE.toml (or --list-hid)");
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  }
  if (list_hid) {
    try {
      for (const HidDeviceInfo& device : list_hid_devices())
        fmt::print("{}  {:04x}:{:04x}  interface {}  {} {}\n", device.path, device.vendor_id,
                   device.product_id, device.interface_number, device.manufacturer, device.product);
      return 0;
    } catch (const DeviceError& error) {
      fmt::print(stderr, "tidal-spirometry: {}\n", error.what());
      return 1;
    }
  }

  // Handlers only set a flag: the loop sees it within one sample period or back-off step.
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    const SpirometryConfig config = load_config(config_path);
    SpirometryService service(config, make_device(config), topic);
    fmt::print("tidal-spirometry: ready, {} on {}\n", service.device().describe(), topic);
    std::fflush(stdout);
    service.run(stop_requested);
    const SpirometryCounters& c = service.counters();
    fmt::print(stderr,
               "tidal-spirometry: stopped after {} samples ({} good, {} stale, {} out of range); "
               "{} device errors, {} reconnects\n",
               c.published, c.good, c.stale, c.out_of_range, c.device_errors, c.reconnects);
    return 0;
  } catch (
      const std::exception& error) {  // ConfigError, TraceError, bus::Error: they say what to do
    fmt::print(stderr, "tidal-spirometry: {}\n", error.what());
    return 1;
  }
}
