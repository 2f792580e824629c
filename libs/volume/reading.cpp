#include "volume/reading.hpp"

#include <fmt/format.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>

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

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw IoError(path, fmt::format("cannot open it ({})", std::strerror(errno)),
                  "Check the path and the file's permissions");
  std::error_code error;
  const std::uintmax_t size = std::filesystem::file_size(path, error);
  if (error)  // a folder or a device: nothing a volume can be read from
    throw IoError(path, fmt::format("cannot read it ({})", error.message()), "Give a regular file");
  std::string content;
  try {
    content.resize(size);
  } catch (const std::bad_alloc&) {
    throw_out_of_memory(path, size);
  }
  in.read(content.data(), static_cast<std::streamsize>(content.size()));
  content.resize(static_cast<std::size_t>(in.gcount()));
  return content;
}

Bytes allocate_bytes(const std::filesystem::path& path, std::size_t size) {
  try {
    return std::make_unique_for_overwrite<unsigned char[]>(std::max<std::size_t>(size, 1));
  } catch (const std::bad_alloc&) {
    throw_out_of_memory(path, size);
  }
}

namespace {

const std::string kRewrite = "The file is damaged or was not written completely: write it again";

// One inflate() over at most 1 GiB of input and output (zlib counts in 32 bits).
int inflate_step(z_stream& stream, std::string_view compressed, unsigned char* out,
                 std::size_t size) {
  stream.avail_in = static_cast<uInt>(
      std::min<std::size_t>(compressed.size() - stream.total_in, std::size_t{1} << 30));
  stream.next_out = out;
  stream.avail_out = static_cast<uInt>(std::min<std::size_t>(size, std::size_t{1} << 30));
  return inflate(&stream, Z_NO_FLUSH);
}

}  // namespace

void inflate_exactly(const std::filesystem::path& path, std::string_view compressed,
                     std::uint64_t skip, unsigned char* out, std::size_t size) {
  z_stream stream{};
  if (inflateInit2(&stream, 15 + 32) != Z_OK)  // 15 + 32: zlib or gzip wrapper, found by itself
    throw IoError(path, "zlib could not start", "Free memory and try again");
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(compressed.data()));
  unsigned char scratch[1 << 14];
  int result = Z_OK;
  while (result == Z_OK && stream.total_out < skip)  // the bytes before the voxels
    result = inflate_step(stream, compressed, scratch,
                          std::min<std::uint64_t>(sizeof scratch, skip - stream.total_out));
  while (result == Z_OK && stream.total_out < skip + size) {
    const std::size_t done = stream.total_out - skip;
    result = inflate_step(stream, compressed, out + done, size - done);
  }
  // Nothing may follow: room for one more byte shows whether the stream goes on.
  while (result == Z_OK && stream.total_out == skip + size)
    result = inflate_step(stream, compressed, scratch, 1);
  const std::uint64_t produced = stream.total_out;
  const std::string message = stream.msg ? stream.msg : "unknown error";
  inflateEnd(&stream);
  if (result == Z_STREAM_END && produced == skip + size) return;
  if (produced > skip + size)
    throw IoError(path,
                  fmt::format("its compressed data hold more than the {} bytes its header promises",
                              skip + size),
                  kRewrite);
  if (result == Z_BUF_ERROR && produced == skip + size)  // every voxel, not the checksum
    throw IoError(path, "its compressed data end before their checksum: the file is cut short",
                  kRewrite);
  if (result == Z_STREAM_END || result == Z_BUF_ERROR)  // the stream, or the file, ends early
    throw IoError(path,
                  fmt::format("its compressed data end early ({} of {} bytes inflated): the file "
                              "is cut short",
                              produced, skip + size),
                  kRewrite);
  if (result == Z_MEM_ERROR) throw_out_of_memory(path, 1 << 16);
  throw IoError(path, fmt::format("its compressed data are damaged (zlib: {})", excerpt(message)),
                kRewrite);
}

}  // namespace tidal::volume
