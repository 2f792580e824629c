// What every verb of the `tidal` command shares: how failures and bad usage end a command.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <string>

#include "base/error.hpp"

namespace tidal::cli {

// The command could not do its work: printed as "tidal: <what>", exit code 1.
struct Failure : Error {
  using Error::Error;
};
// The command was called wrongly (a value that cannot be right): exit code 2.
struct BadUsage : Error {
  using Error::Error;
};

// Set by SIGINT / SIGTERM: long-running verbs stop cleanly (topics removed, files closed).
extern std::atomic<bool> interrupted;

// Each verb's file registers itself, so adding a verb touches no other file:
//   static const Verb doctor_verb{"doctor", add_doctor_command};
// main() adds the registered verbs in order of their names.
struct Verb {
  Verb(const char* name, void (*add)(CLI::App&));
};
void add_registered_verbs(CLI::App& app);

}  // namespace tidal::cli
