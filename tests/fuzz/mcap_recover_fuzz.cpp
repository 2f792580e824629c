// libFuzzer target for checking and recovering MCAP logs (libs/log check.cpp, recover.cpp):
// any bytes must give a passed check or a log::Error; recovery must write a log that passes
// check, or refuse with a log::Error; never a crash, a hang or a read out of bounds.
// Built with Clang only (CMakeLists.txt). Seeds: tests/fuzz/corpus/mcap.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "log/check.hpp"
#include "log/error.hpp"
#include "log/recover.hpp"

namespace {

const std::filesystem::path& folder() {
  static const std::filesystem::path path = [] {
    auto folder = std::filesystem::temp_directory_path() /
                  ("tidal-fuzz-recover-" + std::to_string(::getpid()));
    std::filesystem::create_directories(folder);
    return folder;
  }();
  return path;
}

constexpr std::uint64_t kMaxChunkBytes = 16 << 20;  // stays under libFuzzer's malloc limit

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tidal::log;
  const auto in = folder() / "in.mcap";
  const auto out = folder() / "out.mcap";
  std::ofstream(in, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    check(in, {.max_chunk_bytes = kMaxChunkBytes});
  } catch (const Error&) {
    // the expected answer to most inputs
  }
  try {
    recover(in, out, {.max_chunk_bytes = kMaxChunkBytes});
  } catch (const Error&) {
    return 0;  // not an MCAP file: refused
  }
  check(out, {.max_chunk_bytes = kMaxChunkBytes});  // a recovered log that fails its check is a
                                                    // bug: the Error aborts the run
  return 0;
}
