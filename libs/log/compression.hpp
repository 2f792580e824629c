// Chunk compression as MCAP names it: "" (none), "zstd" (Zstandard frames) and "lz4" (LZ4
// *frame* format, not raw LZ4 blocks), with libzstd and liblz4.
//
//   log::Compressor compressor(log::Compression::Zstd);
//   std::span<const std::byte> packed = compressor.compress(records);
//   log::Decompressor decompressor;
//   if (auto fault = decompressor.decompress("zstd", packed, records.size(), out)) { ... }
//
// A Compressor or Decompressor keeps its library context between calls: one per thread.
// Only the constructors and std::bad_alloc throw.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace tidal::log {

enum class Compression : std::uint8_t { None, Zstd, Lz4 };

// "", "zstd", "lz4": the names a Chunk record carries.
std::string_view compression_name(Compression compression);
// The compression a name stands for, also "none" for ""; nullopt for others.
std::optional<Compression> compression_from_name(std::string_view name);

class Compressor {
 public:
  // zstd_level: 1 is fastest, 19 smallest (ignored for lz4 and none).
  explicit Compressor(Compression compression, int zstd_level = 1);
  ~Compressor();
  Compressor(const Compressor&) = delete;
  Compressor& operator=(const Compressor&) = delete;

  Compression compression() const { return compression_; }
  // `input` compressed as one frame, valid until the next call; `input` itself for None.
  std::span<const std::byte> compress(std::span<const std::byte> input);

 private:
  Compression compression_;
  int zstd_level_;
  void* context_ = nullptr;  // ZSTD_CCtx for zstd
  std::vector<std::byte> output_;
};

class Decompressor {
 public:
  Decompressor();
  ~Decompressor();
  Decompressor(const Decompressor&) = delete;
  Decompressor& operator=(const Decompressor&) = delete;

  // Replaces `out` with `input` decompressed, which must come to exactly `uncompressed_size`
  // bytes. Returns nullopt on success, else what is wrong ("zstd: Unknown frame descriptor",
  // "lz4 data decompresses to more than the 100 bytes the chunk declares"). Allocates at
  // most what the data really decompresses to (rounded up to the next power of two), or
  // `uncompressed_size` where the data itself declares that size too.
  std::optional<std::string> decompress(std::string_view compression,
                                        std::span<const std::byte> input,
                                        std::uint64_t uncompressed_size,
                                        std::vector<std::byte>& out);

 private:
  std::optional<std::string> zstd(std::span<const std::byte> input, std::uint64_t size,
                                  std::vector<std::byte>& out);
  std::optional<std::string> lz4(std::span<const std::byte> input, std::uint64_t size,
                                 std::vector<std::byte>& out);
  void* zstd_context_ = nullptr;  // ZSTD_DCtx
  void* lz4_context_ = nullptr;   // LZ4F_dctx
};

}  // namespace tidal::log
