// What the volume readers share (inside libs/volume): memory asked for in the file's name,
// quotes of file content short enough for a one-line message, and the most that compressed
// bytes can hold, so that a damaged or hostile file can neither exhaust memory nor flood a log.
#pragma once

#include <cstdint>
#include <filesystem>
#include <new>
#include <string>
#include <string_view>

#include "volume/io_error.hpp"
#include "volume/volume.hpp"

namespace tidal::volume {

// At most `most` bytes of `text` (a header value, a name read from the file), "…" after a
// cut; bytes that are not printable ASCII show as '?'.
std::string excerpt(std::string_view text, std::size_t most = 40);

// Throws IoError: the file, the bytes asked for, what to do.
[[noreturn]] void throw_out_of_memory(const std::filesystem::path& path, std::uint64_t bytes);

// A volume on `g`, or an IoError naming the file and the bytes asked for if memory runs out.
template <typename T>
Volume<T> allocate_volume(const std::filesystem::path& path, const Geometry& g) {
  try {
    return Volume<T>(g);
  } catch (const std::bad_alloc&) {
    throw_out_of_memory(path, std::uint64_t(g.voxel_count()) * sizeof(T));
  }
}

// Deflate (zlib and gzip) expands one byte to at most 1032 (RFC 1951: 258-byte matches coded
// in as little as 2 bits).
inline constexpr std::uint64_t kMostInflatedPerByte = 1032;

// Throws IoError before anything is allocated if `compressed_bytes` of deflate data cannot
// hold the `needed_bytes` a header promises.
void require_inflatable(const std::filesystem::path& path, std::uint64_t compressed_bytes,
                        std::uint64_t needed_bytes);

}  // namespace tidal::volume
