#include "log/compression.hpp"

#include <gtest/gtest.h>
#include <lz4frame.h>
#include <zstd.h>

#include <random>

namespace tidal::log {
namespace {

// Half random bytes, half runs: data that compresses, but not to nothing.
std::vector<std::byte> sample(std::size_t size, unsigned seed = 1) {
  std::mt19937 random(seed);
  std::vector<std::byte> out(size);
  for (std::size_t i = 0; i < size; ++i)
    out[i] = static_cast<std::byte>((i / 64) % 2 == 0 ? random() : i / 512);
  return out;
}

TEST(Compression, NamesAreTheOnesChunksCarry) {
  EXPECT_EQ(compression_name(Compression::None), "");
  EXPECT_EQ(compression_name(Compression::Zstd), "zstd");
  EXPECT_EQ(compression_name(Compression::Lz4), "lz4");
  EXPECT_EQ(compression_from_name("none"), Compression::None);
  EXPECT_EQ(compression_from_name(""), Compression::None);
  EXPECT_EQ(compression_from_name("lz4"), Compression::Lz4);
  EXPECT_EQ(compression_from_name("bz2"), std::nullopt);
}

TEST(Compression, RoundTripsEachCompression) {
  Decompressor decompressor;
  for (const Compression compression : {Compression::None, Compression::Zstd, Compression::Lz4}) {
    Compressor compressor(compression);
    for (const std::size_t size : {std::size_t{1}, std::size_t{1000}, std::size_t{3} << 20}) {
      const auto input = sample(size);
      const auto packed = compressor.compress(input);
      std::vector<std::byte> out;
      EXPECT_EQ(decompressor.decompress(compression_name(compression), packed, size, out),
                std::nullopt);
      EXPECT_EQ(out, input) << compression_name(compression) << " " << size;
      if (compression != Compression::None && size > 1000) {
        EXPECT_LT(packed.size(), size);
      }
    }
  }
}

TEST(Compression, WritesZstdFramesAndLz4Frames) {
  const auto input = sample(4096);
  Compressor zstd(Compression::Zstd);
  const auto zstd_frame = zstd.compress(input);
  EXPECT_EQ(std::to_integer<int>(zstd_frame[0]), 0x28);  // zstd frame magic 0xFD2FB528
  EXPECT_EQ(ZSTD_getFrameContentSize(zstd_frame.data(), zstd_frame.size()), input.size());
  Compressor lz4(Compression::Lz4);
  const auto lz4_frame = lz4.compress(input);
  EXPECT_EQ(std::to_integer<int>(lz4_frame[0]), 0x04);  // LZ4 frame magic 0x184D2204
  EXPECT_EQ(std::to_integer<int>(lz4_frame[3]), 0x18);
}

TEST(Compression, RefusesDataOfAnotherSizeThanDeclared) {
  Decompressor decompressor;
  const auto input = sample(5000);
  for (const Compression compression : {Compression::None, Compression::Zstd, Compression::Lz4}) {
    Compressor compressor(compression);
    const auto packed = compressor.compress(input);
    std::vector<std::byte> out;
    const auto name = compression_name(compression);
    const auto smaller = decompressor.decompress(name, packed, 4999, out);
    ASSERT_TRUE(smaller.has_value()) << name;
    EXPECT_NE(smaller->find("4999"), std::string::npos) << *smaller;
    const auto larger = decompressor.decompress(name, packed, 5001, out);
    ASSERT_TRUE(larger.has_value()) << name;
    EXPECT_NE(larger->find("5001"), std::string::npos) << *larger;
    // And the decompressor is still good after the faults.
    EXPECT_EQ(decompressor.decompress(name, packed, 5000, out), std::nullopt);
    EXPECT_EQ(out, input);
  }
}

TEST(Compression, ReadsFramesThatDoNotSayTheirSize) {
  // Other writers stream their frames: no content size, perhaps several frames in a chunk.
  const auto input = sample(300'000);
  ZSTD_CCtx* context = ZSTD_createCCtx();
  ZSTD_CCtx_setParameter(context, ZSTD_c_contentSizeFlag, 0);
  std::vector<std::byte> frames(ZSTD_compressBound(input.size()) * 2);
  const std::size_t half = input.size() / 2;
  const std::size_t first =
      ZSTD_compress2(context, frames.data(), frames.size(), input.data(), half);
  const std::size_t second = ZSTD_compress2(context, frames.data() + first, frames.size() - first,
                                            input.data() + half, input.size() - half);
  ZSTD_freeCCtx(context);
  ASSERT_FALSE(ZSTD_isError(first) || ZSTD_isError(second));
  frames.resize(first + second);
  Decompressor decompressor;
  std::vector<std::byte> out;
  EXPECT_EQ(decompressor.decompress("zstd", frames, input.size(), out), std::nullopt);
  EXPECT_EQ(out, input);
  // Declared too small, the output stops one byte past what was declared.
  const auto fault = decompressor.decompress("zstd", frames, 1000, out);
  ASSERT_TRUE(fault.has_value());
  EXPECT_EQ(*fault, "zstd data decompresses to more than the 1000 bytes the chunk declares");
  EXPECT_LE(out.size(), 1001u);

  LZ4F_preferences_t preferences{};  // contentSize 0: unknown
  std::vector<std::byte> lz4(LZ4F_compressFrameBound(input.size(), &preferences));
  lz4.resize(LZ4F_compressFrame(lz4.data(), lz4.size(), input.data(), input.size(), &preferences));
  EXPECT_EQ(decompressor.decompress("lz4", lz4, input.size(), out), std::nullopt);
  EXPECT_EQ(out, input);
}

TEST(Compression, RefusesWhatIsNotCompressedData) {
  Decompressor decompressor;
  const auto garbage = sample(2000, 7);
  std::vector<std::byte> out;
  const auto zstd = decompressor.decompress("zstd", garbage, 2000, out);
  ASSERT_TRUE(zstd.has_value());
  EXPECT_EQ(zstd->rfind("zstd: ", 0), 0u) << *zstd;
  const auto lz4 = decompressor.decompress("lz4", garbage, 2000, out);
  ASSERT_TRUE(lz4.has_value());
  EXPECT_EQ(lz4->rfind("lz4: ", 0), 0u) << *lz4;
  EXPECT_EQ(*decompressor.decompress("bz2", garbage, 2000, out),
            "unknown compression \"bz2\" (MCAP knows \"\", zstd, lz4)");
  // A frame cut short.
  Compressor compressor(Compression::Lz4);
  const auto input = sample(100'000);
  const auto packed = compressor.compress(input);
  const auto cut =
      decompressor.decompress("lz4", packed.first(packed.size() / 2), input.size(), out);
  ASSERT_TRUE(cut.has_value());
}

}  // namespace
}  // namespace tidal::log
