// The one error type of libs/log: which file, and what is wrong with it or with the call.
#pragma once

#include <filesystem>
#include <string>

#include "base/error.hpp"

namespace tidal::log {

// Message: "<file>: <fault>" (the fault names the byte offset where it has one), so the CLI
// can print it as it is.
struct Error : tidal::Error {
  Error(const std::filesystem::path& file, const std::string& fault)
      : tidal::Error(file.string() + ": " + fault), file(file) {}
  std::filesystem::path file;
};

}  // namespace tidal::log
