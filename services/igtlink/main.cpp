// tidal-igtlink: the OpenIGTLink server for 3D Slicer. Flags, signals and wiring; the server is
// igtlink.cpp, the messages messages.cpp, a client's queue and incoming stream client.cpp.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <exception>

#include "program/output.hpp"
#include "services/igtlink/config.hpp"
#include "services/igtlink/igtlink.hpp"

namespace {
std::atomic<bool> stop_requested{false};
}  // namespace

int main(int argc, char** argv) {
  using namespace tidal::services::igtlink;
  tidal::program::survive_lost_readers();

  std::string config_path;
  CLI::App app{"tidal-igtlink: the needle and the breathing to 3D Slicer over OpenIGTLink",
               "tidal-igtlink"};
  app.add_option("--config", config_path,
                 "the station's OpenIGTLink TOML (docs/multi-host.md, \"3D Slicer\")")
      ->required();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  }
  // Handlers only set a flag: the server's wait wakes at least every 100 ms to see it.
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    const IgtlinkConfig config = load_config(config_path);
    IgtlinkService service(config);
    fmt::print("tidal-igtlink: ready, OpenIGTLink on {}: {} from {}, {} from {}, at most {:g} Hz\n",
               service.endpoint(), config.needle_name, config.needle_topic, config.breathing_name,
               config.surrogate_topic, config.rate_hz);
    std::fflush(stdout);
    service.run(stop_requested);
    const IgtlinkCounters c = service.counters();
    fmt::print(stderr,
               "tidal-igtlink: stopped after {} clients ({} dropped for garbage, {} refused "
               "beyond max_clients); {} {} and {} {} messages to each; {} replaced unsent by a "
               "newer one for slow clients; {} needle states not finite; {} incoming messages "
               "skipped\n",
               c.clients, c.garbage, c.refused, c.needle_messages, config.needle_name,
               c.breathing_messages, config.breathing_name, c.replaced, c.not_finite, c.skipped);
    return 0;
  } catch (const std::exception& error) {  // ConfigError, IgtlinkError, bus::Error
    fmt::print(stderr, "tidal-igtlink: {}\n", error.what());
    return 1;
  }
}
