// What every verb of the `tidal` command shares: how failures and bad usage end a command, the
// checks of its file flags (the number checks are program/flags.hpp's), interruption.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <stdexcept>
#include <string>

#include "base/error.hpp"
#include "program/flags.hpp"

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

// Sleeps until `until`, or less when SIGINT or SIGTERM comes first (however long the sleep:
// `tidal topic pub --rate 1e-9`), or when `input` (a file descriptor; -1: none) has something
// to read. Returns false when interrupted.
bool sleep_unless_interrupted(std::chrono::steady_clock::time_point until, int input = -1);

// The volume files Tidal writes (libs/volume/io): for the --out flags of images and fields.
inline CLI::Validator volume_file() {
  return program::file_ending({".nii.gz", ".nii", ".mha", ".mhd"});
}
// A patient package (libs/volume/patient).
inline CLI::Validator package_file() {
  return program::file_ending({".vdb"});
}

// A breathing volume (ml) or flow (ml/s) given on the command line: far past any lung, but
// never so large that a field a1·v + a2·v' + a3 overflows.
inline const CLI::Validator kBreathingRange = program::number_in(-1e6, 1e6);

// The registration's smoothing, a diffusion time in voxels² (σ = √(2α) voxels): 1000 smooths
// over 45 voxels, more than any grid needs.
inline const CLI::Validator kAlphaRange = program::number_in(0, 1000);

// Each verb's file registers itself, so adding a verb touches no other file:
//   static const Verb doctor_verb{"doctor", add_doctor_command};
// main() adds the registered verbs in order of their names.
struct Verb {
  Verb(const char* name, void (*add)(CLI::App&));
};
void add_registered_verbs(CLI::App& app);

}  // namespace tidal::cli
