// What every verb of the `tidal` command shares: how failures and bad usage end a command.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <stdexcept>
#include <string>

namespace tidal::cli {

// The command could not do its work: printed as "tidal: <what>", exit code 1.
struct Failure : std::runtime_error {
  using std::runtime_error::runtime_error;
};
// The command was called wrongly (a value that cannot be right): exit code 2.
struct BadUsage : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Set by SIGINT / SIGTERM: long-running verbs stop cleanly (topics removed, files closed).
extern std::atomic<bool> interrupted;

void add_topic_commands(CLI::App& app);
void add_doctor_command(CLI::App& app);

}  // namespace tidal::cli
