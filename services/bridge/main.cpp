// tidal-bridge: bus topics to DDS and back, named as ROS 2 names them. Flags, signals and
// wiring; the logic is bridge.cpp, the TOML file config.cpp.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <exception>

#include "program/output.hpp"
#include "services/bridge/bridge.hpp"
#include "services/bridge/config.hpp"

namespace {
std::atomic<bool> stop_requested{false};
}  // namespace

int main(int argc, char** argv) {
  using namespace tidal::services::bridge;
  tidal::program::survive_lost_readers();  // a launcher or `| head` that goes away must not stop us

  std::string config_path;
  CLI::App app{"tidal-bridge: bus topics to DDS and DDS topics to the bus, as ROS 2 names them",
               "tidal-bridge"};
  app.add_option("--config", config_path, "the bridge's TOML file (docs/multi-host.md)")
      ->required();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  }

  // Handlers only set a flag: the bridge's waits wake at least every 100 ms to see it.
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    const BridgeConfig config = load_config(config_path);
    Bridge bridge(config);
    std::vector<std::string> out, in;
    for (const BridgedTopic& topic : config.topics)
      (topic.direction == Direction::Out ? out : in).push_back(topic.topic);
    fmt::print("tidal-bridge: ready, DDS domain {}, out [{}], in [{}]\n", config.dds.domain_id,
               fmt::join(out, ", "), fmt::join(in, ", "));
    std::fflush(stdout);
    bridge.run(stop_requested);
    for (const std::string& line : bridge.summary())
      fmt::print(stderr, "tidal-bridge: stopped: {}\n", line);
    return 0;
  } catch (const std::exception& error) {  // ConfigError, BridgeError, bus::Error: what to do
    fmt::print(stderr, "tidal-bridge: {}\n", error.what());
    return 1;
  }
}
