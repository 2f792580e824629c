// What the volume readers share (inside libs/volume): memory asked for in the file's name,
// quotes of file content short enough for a one-line message, and the most that compressed
// bytes can hold, so that a damaged or hostile file can neither exhaust memory nor flood a log.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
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

// The whole file; IoError if it cannot be opened, is not a regular file, or does not fit in
// memory (its size bounds what is allocated).
std::string read_file(const std::filesystem::path& path);

// Bytes left uninitialised until written: memory is touched only as far as a stream fills it.
using Bytes = std::unique_ptr<unsigned char[]>;
Bytes allocate_bytes(const std::filesystem::path& path, std::size_t size);

// Deflate (zlib and gzip) expands one byte to at most 1032 (RFC 1951: 258-byte matches coded
// in as little as 2 bits).
inline constexpr std::uint64_t kMostInflatedPerByte = 1032;

// Throws IoError before anything is allocated if `compressed_bytes` of deflate data cannot
// hold the `needed_bytes` a header promises.
void require_inflatable(const std::filesystem::path& path, std::uint64_t compressed_bytes,
                        std::uint64_t needed_bytes);

// Inflates the zlib or gzip stream `compressed` (the wrapper is found by itself): drops its
// first `skip` bytes, puts the next `size` into `out`, and requires the stream to end there
// with its checksum right. Throws IoError saying whether it ends early, is damaged, or holds
// more. (zlib's gzread takes a gzip file cut inside its 8-byte trailer for a whole one.)
void inflate_exactly(const std::filesystem::path& path, std::string_view compressed,
                     std::uint64_t skip, unsigned char* out, std::size_t size);

}  // namespace tidal::volume
