// A station: what a launch file (TOML) describes once its arguments, includes and conditions
// are resolved (docs/launch.md has every key).
//
//   const launch::Station station = launch::load_station("launch/stations/demo.toml",
//                                                        {{"size", "64"}}, {});
//   fmt::print("{}", launch::describe(station));   // what `tidal launch --check` prints
//
// load_station throws LaunchError, whose message names the file, line, column and key: a
// syntax error, an unknown key, a value of the wrong type, an executable not found, an
// `after` that names no process or makes a cycle, an argument never given.
#pragma once

#include <chrono>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "config/toml_section.hpp"
#include "launch/substitution.hpp"

namespace tidal::launch {

// A launch file that cannot be used: "FILE:LINE:COLUMN: [table] key ...: what to do".
using LaunchError = config::ConfigError;

using Milliseconds = std::chrono::milliseconds;

// When a process counts as ready, so that those `after` it may start.
enum class ReadyWhen {
  FirstSample,  // it published its first sample on any topic (the default)
  Topic,        // it published on ready_topic (a name before its remaps, as its code says it)
  Started,      // it is running
  Exited,       // it exited with 0 ("exited 0": a one-shot step)
  Output,       // a line of its output holds ready_text ("output:TEXT": a program off the bus)
};

enum class Respawn { Never, OnFailure, Always };

struct RespawnPolicy {
  Respawn when = Respawn::Never;
  Milliseconds delay{100};          // before the first restart; doubled for each one after
  Milliseconds max_delay{5000};     // the doubling's cap
  Milliseconds stable_after{5000};  // a run this long resets the delay and the count
  int max_restarts = 10;            // restarts without a stable run before it has FAILED
};

// One program the launcher starts: a [[process]] of the station, or a [[task]] before it.
struct Process {
  std::string name;
  std::string executable;                  // as the file gives it
  std::filesystem::path program;           // where it was found
  std::vector<std::string> args;           // after the program's name
  std::map<std::string, std::string> env;  // added to the launcher's environment
  std::filesystem::path cwd;               // its working folder
  std::vector<std::string> after;          // processes that must be ready before it starts
  ReadyWhen ready = ReadyWhen::FirstSample;
  std::string ready_topic;
  std::string ready_text;
  bool required = false;  // the station stops when it ends for good
  RespawnPolicy respawn;
  Milliseconds sigint_timeout{5000};                        // after SIGINT, until SIGTERM
  Milliseconds sigterm_timeout{5000};                       // after SIGTERM, until SIGKILL
  std::vector<std::pair<std::string, std::string>> remaps;  // TIDAL_REMAP: from, to
  std::string name_space;                                   // TIDAL_NAMESPACE
  std::string origin;  // "FILE:LINE:COLUMN" of its table, for messages
  // Tasks only: skipped when every `creates` exists and is newer than every `inputs`.
  std::vector<std::filesystem::path> creates;
  std::vector<std::filesystem::path> inputs;
};

struct Station {
  std::string name;
  std::string domain;             // TIDAL_DOMAIN of every process
  std::filesystem::path run_dir;  // one log file per process
  std::filesystem::path file;     // the top launch file
  Arguments args;                 // every argument's value, the built-in ones too
  std::vector<Process> tasks;     // run in order before the station
  std::vector<Process> processes;
};

struct LoadOptions {
  // Searched for executables before PATH (the build's or installation's bin/).
  std::vector<std::filesystem::path> bin_dirs;
  // The station's run folder when set (else [station] run_dir, else runs/NAME-DATE-TIME).
  std::filesystem::path run_dir;
  // The domain when set (else [station] domain, else the launcher's TIDAL_DOMAIN).
  std::string domain;
};

// The station a launch file describes with these `name=value` arguments (overriding the
// file's [args] defaults). Throws LaunchError.
Station load_station(const std::filesystem::path& file, const Arguments& given,
                     const LoadOptions& options);

// "name=value" → {name, value}; throws LaunchError (naming the text) without a '='.
std::pair<std::string, std::string> parse_argument(std::string_view text);

// The resolved station in the shape of a launch file, for `tidal launch --check`.
std::string describe(const Station& station);

// The processes in the order they may start (each after its `after`), for stopping in reverse.
std::vector<std::size_t> start_order(const Station& station);

// Whether a task's `creates` all exist and are newer than its `inputs` (files, or folders:
// their newest file).
bool up_to_date(const Process& task);

}  // namespace tidal::launch
