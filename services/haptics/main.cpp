// tidal-haptics: the haptics service. Flags, signals and wiring; the loop is haptics.cpp, the
// needle libs/haptic, the backends devices/.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <exception>

#include "program/output.hpp"
#include "services/haptics/config.hpp"
#include "services/haptics/haptics.hpp"

namespace {
std::atomic<bool> stop_requested{false};
}  // namespace

int main(int argc, char** argv) {
  using namespace tidal::services::haptics;
  tidal::program::survive_lost_readers();

  std::string config_path;
  CLI::App app{"tidal-haptics: the needle's forces at 1 kHz on the breathing patient",
               "tidal-haptics"};
  app.add_option("--config", config_path, "the station's haptics TOML (docs/haptics.md)")
      ->required();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  }
  // Handlers only set a flag: the loop sees it within one tick.
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    const HapticsConfig config = load_config(config_path);
    HapticsService service(config, make_device(config));
    fmt::print("tidal-haptics: ready, {} on {}\n", service.device().describe(),
               config.needle_topic);
    std::fflush(stdout);
    service.run(stop_requested);
    const HapticsCounters& c = service.counters();
    fmt::print(stderr,
               "tidal-haptics: stopped after {} ticks; {} overruns, {} ticks with a device "
               "fault, {} reconnects, {} ticks on a stale field\n",
               c.ticks, c.overruns, c.device_faults, c.reconnects, c.stale_ticks);
    return 0;
  } catch (const std::exception& error) {  // ConfigError, IoError, bus::Error: they say what to do
    fmt::print(stderr, "tidal-haptics: {}\n", error.what());
    return 1;
  }
}
