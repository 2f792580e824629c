// libFuzzer target for the MCAP readers: any bytes must give a readable log or a log::Error,
// never a crash, a hang, a read out of bounds or an allocation the file cannot justify.
// Built with Clang only: see tests/fuzz/CMakeLists.txt. A seed corpus: any .mcap files,
// e.g. those that build/tests/conformance/mcap_spec and mcap_interop leave.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "log/error.hpp"
#include "log/reader.hpp"
#include "log/stream.hpp"

namespace {

const std::filesystem::path& input_file() {
  static const std::filesystem::path file = [] {
    auto folder =
        std::filesystem::temp_directory_path() / ("tidal-fuzz-mcap-" + std::to_string(::getpid()));
    std::filesystem::create_directories(folder);
    return folder / "in.mcap";
  }();
  return file;
}

constexpr std::uint64_t kMaxChunkBytes = 16 << 20;  // stays under libFuzzer's malloc limit

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tidal::log;
  std::ofstream(input_file(), std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    RecordStream stream(input_file(), {.open_chunks = true, .max_chunk_bytes = kMaxChunkBytes});
    while (stream.next()) {
    }
  } catch (const Error&) {
    // the expected answer to most inputs
  }
  try {
    const Reader reader(input_file(), {.max_chunk_bytes = kMaxChunkBytes});
    auto cursor = reader.messages({.start_time_ns = 0, .topics = {}});
    while (cursor.next()) {
    }
    for (const auto& index : reader.attachment_indexes()) reader.read_attachment(index);
    for (const auto& index : reader.metadata_indexes()) reader.read_metadata(index);
    for (const auto& chunk : reader.chunk_indexes()) reader.read_message_indexes(chunk);
  } catch (const Error&) {
  }
  return 0;
}
