#include "volume/reading.hpp"

#include <fmt/format.h>

namespace tidal::volume {

std::string excerpt(std::string_view text, std::size_t most) {
  std::string out;
  for (const char c : text.substr(0, most)) out += c >= ' ' && c <= '~' ? c : '?';
  if (text.size() > most) out += "…";
  return out;
}

void throw_out_of_memory(const std::filesystem::path& path, std::uint64_t bytes) {
  throw IoError(path,
                fmt::format("there is not enough memory to read it ({} bytes asked for)", bytes),
                "Close other programs, or use a smaller volume");
}

void require_inflatable(const std::filesystem::path& path, std::uint64_t compressed_bytes,
                        std::uint64_t needed_bytes) {
  if (needed_bytes / kMostInflatedPerByte <= compressed_bytes) return;
  throw IoError(path,
                fmt::format("its {} compressed bytes cannot hold the {} bytes of voxels its header "
                            "promises",
                            compressed_bytes, needed_bytes),
                "The file is damaged or was not written completely: write it again");
}

}  // namespace tidal::volume
