#include "log/compression.hpp"

#include <lz4frame.h>
#include <zstd.h>

#include <algorithm>
#include <new>
#include <string>

#include "base/error.hpp"

namespace tidal::log {

std::string_view compression_name(Compression compression) {
  switch (compression) {
    case Compression::Zstd:
      return "zstd";
    case Compression::Lz4:
      return "lz4";
    case Compression::None:
      break;
  }
  return "";
}

std::optional<Compression> compression_from_name(std::string_view name) {
  if (name.empty() || name == "none") return Compression::None;
  if (name == "zstd") return Compression::Zstd;
  if (name == "lz4") return Compression::Lz4;
  return std::nullopt;
}

Compressor::Compressor(Compression compression, int zstd_level)
    : compression_(compression), zstd_level_(zstd_level) {
  if (compression_ == Compression::Zstd) {
    context_ = ZSTD_createCCtx();
    if (context_ == nullptr) throw std::bad_alloc();
  }
}

Compressor::~Compressor() {
  ZSTD_freeCCtx(static_cast<ZSTD_CCtx*>(context_));
}

std::span<const std::byte> Compressor::compress(std::span<const std::byte> input) {
  std::size_t size = 0;
  if (compression_ == Compression::Zstd) {
    output_.resize(ZSTD_compressBound(input.size()));
    size = ZSTD_compressCCtx(static_cast<ZSTD_CCtx*>(context_), output_.data(), output_.size(),
                             input.data(), input.size(), zstd_level_);
    // Fails only on a bound the library computed itself, or on memory.
    if (ZSTD_isError(size)) throw tidal::Error(std::string("zstd: ") + ZSTD_getErrorName(size));
  } else if (compression_ == Compression::Lz4) {
    LZ4F_preferences_t preferences{};
    preferences.frameInfo.contentSize = input.size();  // readers may size their buffer by it
    output_.resize(LZ4F_compressFrameBound(input.size(), &preferences));
    size = LZ4F_compressFrame(output_.data(), output_.size(), input.data(), input.size(),
                              &preferences);
    if (LZ4F_isError(size)) throw tidal::Error(std::string("lz4: ") + LZ4F_getErrorName(size));
  } else {
    return input;
  }
  return std::span<const std::byte>(output_).first(size);
}

Decompressor::Decompressor() {
  zstd_context_ = ZSTD_createDCtx();
  LZ4F_dctx* lz4 = nullptr;
  if (zstd_context_ == nullptr ||
      LZ4F_isError(LZ4F_createDecompressionContext(&lz4, LZ4F_VERSION))) {
    ZSTD_freeDCtx(static_cast<ZSTD_DCtx*>(zstd_context_));
    throw std::bad_alloc();
  }
  lz4_context_ = lz4;
}

Decompressor::~Decompressor() {
  ZSTD_freeDCtx(static_cast<ZSTD_DCtx*>(zstd_context_));
  LZ4F_freeDecompressionContext(static_cast<LZ4F_dctx*>(lz4_context_));
}

std::optional<std::string> Decompressor::decompress(std::string_view compression,
                                                    std::span<const std::byte> input,
                                                    std::uint64_t uncompressed_size,
                                                    std::vector<std::byte>& out) {
  if (compression.empty()) {
    if (input.size() != uncompressed_size)
      return "uncompressed records of " + std::to_string(input.size()) +
             " bytes, but the chunk declares " + std::to_string(uncompressed_size);
    out.assign(input.begin(), input.end());
    return std::nullopt;
  }
  if (compression == "zstd") return zstd(input, uncompressed_size, out);
  if (compression == "lz4") return lz4(input, uncompressed_size, out);
  return "unknown compression \"" + std::string(compression) + "\" (MCAP knows \"\", zstd, lz4)";
}

namespace {

std::string too_much(const char* what, std::uint64_t size) {
  return std::string(what) + " data decompresses to more than the " + std::to_string(size) +
         " bytes the chunk declares";
}

std::string too_little(const char* what, std::uint64_t got, std::uint64_t size) {
  return std::string(what) + " data decompresses to " + std::to_string(got) +
         " bytes, but the chunk declares " + std::to_string(size);
}

// Grows `out` by doubling, to at most size + 1 bytes: one byte more than declared is how
// the loops see data that decompresses to too much.
void grow(std::vector<std::byte>& out, std::uint64_t size) {
  const std::uint64_t next = std::max<std::uint64_t>(out.size() * 2, 64 * 1024);
  out.resize(static_cast<std::size_t>(std::min(next, size + 1)));
}

}  // namespace

std::optional<std::string> Decompressor::zstd(std::span<const std::byte> input, std::uint64_t size,
                                              std::vector<std::byte>& out) {
  auto* context = static_cast<ZSTD_DCtx*>(zstd_context_);
  const unsigned long long declared = ZSTD_getFrameContentSize(input.data(), input.size());
  if (declared == ZSTD_CONTENTSIZE_ERROR) return "zstd: not a zstd frame";
  const std::size_t frame_bytes = ZSTD_findFrameCompressedSize(input.data(), input.size());
  if (ZSTD_isError(frame_bytes)) return std::string("zstd: ") + ZSTD_getErrorName(frame_bytes);
  if (declared != ZSTD_CONTENTSIZE_UNKNOWN && frame_bytes == input.size()) {
    // One frame that says how big it is (as Tidal writes them): one call into a buffer of
    // that size, which the chunk declares too.
    if (declared != size) return too_little("zstd", declared, size);
    out.resize(static_cast<std::size_t>(size));
    const std::size_t got =
        ZSTD_decompressDCtx(context, out.data(), out.size(), input.data(), input.size());
    if (ZSTD_isError(got)) return std::string("zstd: ") + ZSTD_getErrorName(got);
    if (got != size) return too_little("zstd", got, size);
    return std::nullopt;
  }
  ZSTD_DCtx_reset(context, ZSTD_reset_session_only);
  out.clear();
  ZSTD_inBuffer in{input.data(), input.size(), 0};
  std::size_t produced = 0;
  for (;;) {
    if (produced == out.size()) {
      if (out.size() > size) return too_much("zstd", size);
      grow(out, size);
    }
    ZSTD_outBuffer stream_out{out.data(), out.size(), produced};
    const std::size_t consumed = in.pos;
    const std::size_t hint = ZSTD_decompressStream(context, &stream_out, &in);
    if (ZSTD_isError(hint)) return std::string("zstd: ") + ZSTD_getErrorName(hint);
    const bool progressed = stream_out.pos != produced || in.pos != consumed;
    produced = stream_out.pos;
    if (in.pos == in.size && stream_out.pos < stream_out.size) {
      if (hint != 0) return "zstd: the data ends inside a frame";
      break;
    }
    if (!progressed && stream_out.pos < stream_out.size) return "zstd: the data makes no progress";
  }
  if (produced > size) return too_much("zstd", size);
  if (produced != size) return too_little("zstd", produced, size);
  out.resize(produced);
  return std::nullopt;
}

std::optional<std::string> Decompressor::lz4(std::span<const std::byte> input, std::uint64_t size,
                                             std::vector<std::byte>& out) {
  auto* context = static_cast<LZ4F_dctx*>(lz4_context_);
  LZ4F_resetDecompressionContext(context);
  out.clear();
  std::size_t consumed = 0;
  std::size_t produced = 0;
  std::size_t hint = 1;  // 0 once a frame is decoded and flushed
  while (consumed < input.size() || hint != 0) {
    if (produced == out.size()) {
      if (out.size() > size) return too_much("lz4", size);
      grow(out, size);
    }
    std::size_t out_bytes = out.size() - produced;
    std::size_t in_bytes = input.size() - consumed;
    hint = LZ4F_decompress(context, out.data() + produced, &out_bytes, input.data() + consumed,
                           &in_bytes, nullptr);
    if (LZ4F_isError(hint)) return std::string("lz4: ") + LZ4F_getErrorName(hint);
    consumed += in_bytes;
    produced += out_bytes;
    if (in_bytes == 0 && out_bytes == 0) {
      if (consumed == input.size()) return "lz4: the data ends inside a frame";
      return "lz4: the data makes no progress";
    }
  }
  if (produced > size) return too_much("lz4", size);
  if (produced != size) return too_little("lz4", produced, size);
  out.resize(produced);
  return std::nullopt;
}

}  // namespace tidal::log
