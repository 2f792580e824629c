// tidal launch FILE.toml [name=value ...]: a station from its launch file (the logic is
// launch/: station_file.cpp reads the file, supervisor.cpp runs it).
#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "bus/names.hpp"
#include "cli.hpp"
#include "launch/station.hpp"
#include "launch/supervisor.hpp"

namespace tidal::cli {
namespace {

struct LaunchFlags {
  std::string file;
  std::vector<std::string> args;
  bool check = false;
  std::string run_dir;
  std::string domain;
  double duration_s = 0;
  bool lines = false;
};

// The folder of this executable: the build's or the installation's bin/, searched first.
std::filesystem::path own_bin_dir() {
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::filesystem::path() : self.parent_path();
}

launch::Station load(const LaunchFlags& flags) {
  try {
    launch::Arguments given;
    for (const std::string& word : flags.args) {
      auto [name, value] = launch::parse_argument(word);
      given[name] = value;
    }
    launch::LoadOptions options;
    if (const std::filesystem::path bin = own_bin_dir(); !bin.empty())
      options.bin_dirs.push_back(bin);
    options.run_dir = flags.run_dir;
    options.domain = flags.domain;
    launch::Station station = launch::load_station(flags.file, given, options);
    if (station.domain.empty()) station.domain = bus::domain();
    return station;
  } catch (const launch::LaunchError& error) {
    throw BadUsage(error.what());  // exit 2, nothing started
  }
}

void run_launch(const LaunchFlags& flags) {
  const launch::Station station = load(flags);
  if (flags.check) {
    fmt::print("{}", launch::describe(station));
    return;
  }
  // The launcher's own topic (/station/status) and its look at the bus are on the station's
  // domain, as its children are.
  ::setenv("TIDAL_DOMAIN", station.domain.c_str(), 1);
  // Its children find this build's programs first too (a task's script calling `tidal`).
  if (const std::filesystem::path bin = own_bin_dir(); !bin.empty()) {
    const char* path = std::getenv("PATH");
    ::setenv("PATH", (bin.string() + (path ? ":" + std::string(path) : "")).c_str(), 1);
  }
  launch::SupervisorOptions options;
  options.table = !flags.lines && ::isatty(STDOUT_FILENO) != 0;
  options.duration = launch::Milliseconds(static_cast<long long>(flags.duration_s * 1000));
  const std::string run_dir = station.run_dir.string();
  launch::Supervisor supervisor(station, options);
  if (supervisor.run(interrupted) != 0)
    throw Failure(
        fmt::format("station {} did not stop cleanly: its logs are in {}", station.name, run_dir));
}

void add_launch_command(CLI::App& app) {
  static LaunchFlags flags;
  CLI::App* cmd = app.add_subcommand(
      "launch",
      "Run a station from its launch file: tasks, then processes in dependency order, watched "
      "and restarted, stopped in reverse order on Ctrl-C (docs/launch.md)");
  cmd->add_option("FILE", flags.file, "The launch file (FILE.toml)")->required();
  cmd->add_option("ARGS", flags.args, "Arguments name=value, overriding the file's [args]");
  cmd->add_flag("--check", flags.check,
                "Check the file and print the resolved station; start nothing");
  cmd->add_option("--run-dir", flags.run_dir,
                  "Folder for the processes' logs (default runs/STATION-DATE-TIME-PID)");
  cmd->add_option("--domain", flags.domain,
                  "TIDAL_DOMAIN of the station (default [station] domain, else TIDAL_DOMAIN)")
      ->check([](const std::string& domain) { return bus::domain_error(domain); });
  cmd->add_option("--duration", flags.duration_s,
                  "Stop the station after this many seconds (default: on Ctrl-C)")
      ->check(program::number_in(0, 1e9));
  cmd->add_flag("--lines", flags.lines,
                "Prefixed output lines even on a terminal (no live status table)");
  cmd->callback([] { run_launch(flags); });
}

const Verb launch_verb{"launch", add_launch_command};

}  // namespace
}  // namespace tidal::cli
