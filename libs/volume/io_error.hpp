// The one error type of volume file I/O: which file, what is wrong with it, and what to do.
#pragma once

#include <filesystem>
#include <string>

#include "base/error.hpp"

namespace tidal::volume {

// Message: "<file>: <problem>. <remedy>" so the CLI can print it as it is.
struct IoError : Error {
  IoError(const std::filesystem::path& file, const std::string& problem, const std::string& remedy)
      : Error(file.string() + ": " + problem + ". " + remedy), file(file) {}
  std::filesystem::path file;
};

}  // namespace tidal::volume
