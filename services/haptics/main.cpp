// tidal-haptics: the haptics service. Flags, signals and wiring; the loop is haptics.cpp, the
// needle libs/haptic, the backends devices/.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <vector>

#include "program/output.hpp"
#include "services/haptics/config.hpp"
#include "services/haptics/haptics.hpp"

namespace {
std::atomic<bool> stop_requested{false};

// --timings keeps the first 10 minutes of ticks (16 B each, locked in memory with the rest).
constexpr std::size_t kTimedTicks = 600'000;

// A `start_ns,compute_ns` line per tick; false when the file could not be written.
bool write_timings(std::FILE* file, std::span<const tidal::services::haptics::TickTiming> ticks) {
  fmt::print(file, "start_ns,compute_ns\n");
  for (const auto& tick : ticks) fmt::print(file, "{},{}\n", tick.start_ns, tick.compute_ns);
  return std::fclose(file) == 0;
}
}  // namespace

int main(int argc, char** argv) {
  using namespace tidal::services::haptics;
  tidal::program::survive_lost_readers();

  std::string config_path;
  CLI::App app{"tidal-haptics: the needle's forces at 1 kHz on the breathing patient",
               "tidal-haptics"};
  app.add_option("--config", config_path, "the station's haptics TOML (docs/haptics.md)")
      ->required();
  std::string timings_path;
  app.add_option("--timings", timings_path,
                 "also write every tick's start and compute time (ns, CSV) to this file at stop, "
                 "the first 10 minutes of ticks (bench/haptic_loop reads it)");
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
    std::unique_ptr<std::FILE, int (*)(std::FILE*)> timings_file(nullptr, std::fclose);
    std::vector<TickTiming> timings;
    if (!timings_path.empty()) {  // opened now, so that a bad path fails before the loop
      timings_file.reset(std::fopen(timings_path.c_str(), "w"));
      if (!timings_file) {
        fmt::print(stderr, "tidal-haptics: --timings {}: cannot write there: {}\n", timings_path,
                   std::strerror(errno));
        return 1;
      }
      timings.resize(kTimedTicks);
      service.record_timings(timings);
    }
    fmt::print("tidal-haptics: ready, {} on {}\n", service.device().describe(),
               config.needle_topic);
    std::fflush(stdout);
    service.run(stop_requested);
    const HapticsCounters& c = service.counters();
    fmt::print(stderr,
               "tidal-haptics: stopped after {} ticks; {} overruns, {} ticks with a device "
               "fault, {} reconnects, {} ticks on a stale field\n",
               c.ticks, c.overruns, c.device_faults, c.reconnects, c.stale_ticks);
    if (timings_file && !write_timings(timings_file.release(), service.timings())) {
      fmt::print(stderr, "tidal-haptics: --timings {}: writing failed: {}\n", timings_path,
                 std::strerror(errno));
      return 1;
    }
    return 0;
  } catch (const std::exception& error) {  // ConfigError, IoError, bus::Error: they say what to do
    fmt::print(stderr, "tidal-haptics: {}\n", error.what());
    return 1;
  }
}
