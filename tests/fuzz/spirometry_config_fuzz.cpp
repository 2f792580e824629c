// libFuzzer target for tidal-spirometry's TOML configuration (services/spirometry/config.cpp
// through libs/config): any bytes must give a configuration or a ConfigError, never a crash,
// a hang, or another exception. Built with Clang only (CMakeLists.txt).
// Seeds: tests/fuzz/corpus/spirometry_config.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "services/spirometry/config.hpp"

namespace {

const std::filesystem::path& config_file() {
  static const std::filesystem::path file = [] {
    auto folder = std::filesystem::temp_directory_path() /
                  ("tidal-fuzz-config-" + std::to_string(::getpid()));
    std::filesystem::create_directories(folder);
    return folder / "spirometry.toml";
  }();
  return file;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tidal::services::spirometry;
  std::ofstream(config_file(), std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    (void)load_config(config_file());
  } catch (const ConfigError&) {
    // the expected answer to most inputs
  }
  return 0;
}
