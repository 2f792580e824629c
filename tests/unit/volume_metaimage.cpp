// MetaImage: round trips in every variant, headers as ITK writes them, and bad files.
#include "volume/metaimage.hpp"

#include <gtest/gtest.h>
#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "support/limits.hpp"
#include "support/volumes.hpp"

namespace tidal::volume {
namespace {

using testing::read_bytes;
using testing::write_bytes;

class MetaImage : public testing::ScratchFolder {};

template <typename T>
std::string values_bytes(const std::vector<T>& values) {
  return {reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T)};
}

const std::string kHeader4x3x2 =
    "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
    "DimSize = 4 3 2\n";

TEST_F(MetaImage, RoundTripsEveryVariantBitForBit) {
  const Geometry g = testing::oblique_grid();  // doubles in text survive exactly
  const Image ct = testing::random_ct(g);
  const Labels labels = testing::random_labels(g);
  const DisplacementField field = testing::random_field(g);
  for (const char* extension : {".mha", ".mhd"}) {
    for (bool compress : {true, false}) {
      const std::string tag = std::string(extension) + (compress ? " compressed" : " raw");
      write_metaimage_image(file(std::string("ct") + extension), ct, compress);
      write_metaimage_labels(file(std::string("labels") + extension), labels, compress);
      write_metaimage_field(file(std::string("field") + extension), field, compress);
      const Image ct_back = read_metaimage_image(file(std::string("ct") + extension));
      const Labels labels_back = read_metaimage_labels(file(std::string("labels") + extension));
      const DisplacementField field_back =
          read_metaimage_field(file(std::string("field") + extension));
      testing::expect_same_geometry(ct_back.geometry, g);
      testing::expect_same_geometry(labels_back.geometry, g);
      testing::expect_same_geometry(field_back.geometry, g);
      EXPECT_TRUE(testing::same_bits(ct_back, ct)) << tag;
      EXPECT_TRUE(testing::same_bits(labels_back, labels)) << tag;
      EXPECT_TRUE(testing::same_bits(field_back, field)) << tag;
    }
  }
  EXPECT_TRUE(std::filesystem::exists(file("ct.zraw")));
  EXPECT_TRUE(std::filesystem::exists(file("ct.raw")));
}

TEST_F(MetaImage, WritesTheHeaderAsItkDoes) {
  write_metaimage_field(file("field.mha"), testing::random_field(testing::turned_grid()), false);
  const std::string text = read_bytes(file("field.mha"));
  // TransformMatrix lists the direction's columns: i along +y first, then j along -x.
  EXPECT_NE(text.find("TransformMatrix = 0 1 0 -1 0 0 0 0 1\n"), std::string::npos) << text;
  EXPECT_NE(text.find("Offset = -120.5 33.25 7\n"), std::string::npos) << text;
  EXPECT_NE(text.find("ElementSpacing = 0.75 1.25 2.5\n"), std::string::npos) << text;
  EXPECT_NE(text.find("DimSize = 7 6 5\n"), std::string::npos) << text;
  EXPECT_NE(text.find("ElementNumberOfChannels = 3\nElementType = MET_FLOAT\n"), std::string::npos);
  EXPECT_NE(text.find("AnatomicalOrientation = ALI\n"), std::string::npos) << text;
  EXPECT_NE(text.find("ElementDataFile = LOCAL\n"), std::string::npos);
}

TEST_F(MetaImage, ReadsBigEndianShortsWithAForeignHeaderInTheRawFile) {
  std::vector<std::uint16_t> swapped(24);
  for (std::size_t n = 0; n < swapped.size(); ++n) {
    const auto value = static_cast<std::uint16_t>(static_cast<std::int16_t>(n * 10 - 100));
    swapped[n] = static_cast<std::uint16_t>((value >> 8) | (value << 8));
  }
  write_bytes(file("ct.raw"), std::string(16, 'h') + values_bytes(swapped));
  write_bytes(file("ct.mhd"),
              "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = True\n"
              "DimSize = 4 3 2\nElementSpacing = 2 2 3\nPosition = 1 2 3\nHeaderSize = 16\n"
              "ElementType = MET_SHORT\nElementDataFile = ct.raw\n");
  const Image ct = read_metaimage_image(file("ct.mhd"));
  for (std::size_t n = 0; n < 24; ++n) EXPECT_EQ(ct.voxels[n], static_cast<float>(n * 10) - 100);
  EXPECT_EQ(ct.geometry.origin_mm, glm::dvec3(1, 2, 3));
  EXPECT_EQ(ct.geometry.spacing_mm, glm::dvec3(2, 2, 3));
}

TEST_F(MetaImage, RefusesTruncatedVoxels) {
  write_metaimage_image(file("raw.mha"), testing::random_ct(testing::turned_grid()), false);
  const std::string raw = read_bytes(file("raw.mha"));
  write_bytes(file("raw-cut.mha"), raw.substr(0, raw.size() - 7));
  EXPECT_IO_ERROR(read_metaimage_image(file("raw-cut.mha")), file("raw-cut.mha"),
                  "its voxels end early");
  write_metaimage_image(file("packed.mha"), testing::random_ct(testing::turned_grid()), true);
  const std::string packed = read_bytes(file("packed.mha"));
  write_bytes(file("packed-cut.mha"), packed.substr(0, packed.size() - 100));
  EXPECT_IO_ERROR(read_metaimage_image(file("packed-cut.mha")), file("packed-cut.mha"),
                  "compressed bytes");
}

TEST_F(MetaImage, RefusesCorruptCompressedVoxels) {
  std::string bytes(200, '\x55');
  write_bytes(file("bad.mha"), kHeader4x3x2 +
                                   "CompressedData = True\nElementType = MET_FLOAT\n"
                                   "ElementDataFile = LOCAL\n" +
                                   bytes);
  EXPECT_IO_ERROR(read_metaimage_image(file("bad.mha")), file("bad.mha"),
                  "its compressed data are damaged (zlib: ");
}

TEST_F(MetaImage, NamesTheLineOfABadHeader) {
  write_bytes(file("words.mha"),
              "ObjectType = Image\nNDims = 3\nDimSize = 4 three 2\n"
              "ElementType = MET_FLOAT\nElementDataFile = LOCAL\n");
  EXPECT_IO_ERROR(read_metaimage_image(file("words.mha")), file("words.mha"),
                  "line 3: DimSize = 4 three 2 should be 3 numbers");
  write_bytes(file("zero.mha"),
              "NDims = 3\nDimSize = 4 0 2\nElementType = MET_FLOAT\n"
              "ElementDataFile = LOCAL\n");
  EXPECT_IO_ERROR(read_metaimage_image(file("zero.mha")), file("zero.mha"),
                  "DimSize has 0 voxels along axis 1");
  write_bytes(file("nosize.mha"), "NDims = 3\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n");
  EXPECT_IO_ERROR(read_metaimage_image(file("nosize.mha")), file("nosize.mha"), "no DimSize");
  write_bytes(file("noend.mha"), kHeader4x3x2 + "ElementType = MET_FLOAT\n");
  EXPECT_IO_ERROR(read_metaimage_image(file("noend.mha")), file("noend.mha"), "no ElementDataFile");
  write_bytes(file("garbage.mha"), std::string("\x89PNG\r\n\x1a\n", 8) + std::string(100, '\0'));
  EXPECT_IO_ERROR(read_metaimage_image(file("garbage.mha")), file("garbage.mha"),
                  "line 1 is not \"Key = Value\"");
  EXPECT_IO_ERROR(read_metaimage_image(file("absent.mha")), file("absent.mha"), "cannot open");
}

TEST_F(MetaImage, RefusesImplausibleSizesAndDataFiles) {
  write_bytes(file("huge.mha"),
              "NDims = 3\nDimSize = 2000000 2000000 2000000\n"
              "ElementType = MET_FLOAT\nElementDataFile = LOCAL\n");
  EXPECT_IO_ERROR(read_metaimage_image(file("huge.mha")), file("huge.mha"), "promises more than");
  write_bytes(file("folder.mhd"), kHeader4x3x2 + "ElementType = MET_FLOAT\nElementDataFile = .\n");
  EXPECT_IO_ERROR(read_metaimage_image(file("folder.mhd")), folder_, "cannot read it");
}

TEST_F(MetaImage, RefusesUnsupportedElementTypesAndChannels) {
  write_bytes(file("rgb.mha"), kHeader4x3x2 +
                                   "ElementType = MET_UCHAR_ARRAY\n"
                                   "ElementDataFile = LOCAL\n" +
                                   std::string(72, '\0'));
  EXPECT_IO_ERROR(read_metaimage_image(file("rgb.mha")), file("rgb.mha"),
                  "line 6: ElementType MET_UCHAR_ARRAY is not supported");
  const Geometry g = testing::turned_grid();
  write_metaimage_field(file("field.mha"), testing::random_field(g));
  EXPECT_IO_ERROR(read_metaimage_image(file("field.mha")), file("field.mha"), "3 channel(s)");
  write_metaimage_image(file("ct.mha"), testing::random_ct(g));
  EXPECT_IO_ERROR(read_metaimage_field(file("ct.mha")), file("ct.mha"), "1 channel(s)");
  EXPECT_IO_ERROR(read_metaimage_labels(file("ct.mha")), file("ct.mha"), "stored as MET_FLOAT");
}

TEST_F(MetaImage, NamesTheFirstNanVoxel) {
  std::vector<float> values(24, 0.0f);
  values[1 + 4 * 2 + 12] = std::numeric_limits<float>::quiet_NaN();  // voxel (1, 2, 1)
  write_bytes(file("nan.mha"), kHeader4x3x2 + "ElementType = MET_FLOAT\nElementDataFile = LOCAL\n" +
                                   values_bytes(values));
  EXPECT_IO_ERROR(read_metaimage_image(file("nan.mha")), file("nan.mha"), "voxel (1, 2, 1) is nan");
}

TEST_F(MetaImage, RefusesToWriteWhereItCannot) {
  const Image ct = testing::random_ct(testing::turned_grid());
  EXPECT_IO_ERROR(write_metaimage_image(file("ct.nrrd"), ct), file("ct.nrrd"), ".mha or .mhd");
  EXPECT_IO_ERROR(write_metaimage_image(file("absent/ct.mha"), ct), file("absent/ct.mha"),
                  "does not exist");
}

TEST_F(MetaImage, RefusesNonFiniteGeometryNamingTheKey) {
  const std::string voxels(24, '\0');
  for (const auto& [line, key] : std::vector<std::pair<std::string, std::string>>{
           {"TransformMatrix = nan 0 0 0 1 0 0 0 1\n", "TransformMatrix"},
           {"TransformMatrix = 1 0 0 0 1 0 0 0 inf\n", "TransformMatrix"},
           {"Offset = 0 -inf 0\n", "Offset"},
           {"ElementSpacing = 1 1 NaN\n", "ElementSpacing"}}) {
    write_bytes(file("nan.mha"), kHeader4x3x2 + line +
                                     "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n" + voxels);
    EXPECT_IO_ERROR(read_metaimage_image(file("nan.mha")), file("nan.mha"), "line 6: " + key);
    EXPECT_IO_ERROR(read_metaimage_image(file("nan.mha")), file("nan.mha"), "not a finite number");
  }
}

TEST_F(MetaImage, QuotesAtMostAFewDozenBytesOfTheFile) {
  const std::string long_value(100000, '7');
  write_bytes(file("long.mha"), "NDims = 3\nDimSize = " + long_value + "\nElementType = " +
                                    std::string(100000, 'X') + "\nElementDataFile = LOCAL\n");
  try {
    read_metaimage_image(file("long.mha"));
    ADD_FAILURE() << "no error";
  } catch (const IoError& e) {
    EXPECT_LT(std::string(e.what()).size(), 300u) << e.what();
    EXPECT_NE(std::string(e.what()).find("line 2: DimSize = 7777"), std::string::npos) << e.what();
  }
}

// Compressed data must end exactly after the voxels the header promises.
TEST_F(MetaImage, RefusesCompressedVoxelsThatHoldMoreOrLess) {
  for (const auto& [bytes, words] : std::vector<std::pair<std::size_t, std::string>>{
           {30, "its compressed data hold more than the 24 bytes"},
           {20, "its compressed data end early (20 of 24 bytes inflated)"}}) {
    const std::string raw(bytes, '\x07');
    uLongf packed_size = compressBound(raw.size());
    std::string packed(packed_size, '\0');
    ASSERT_EQ(compress2(reinterpret_cast<Bytef*>(packed.data()), &packed_size,
                        reinterpret_cast<const Bytef*>(raw.data()), raw.size(), 6),
              Z_OK);
    packed.resize(packed_size);
    write_bytes(file("packed.mha"), kHeader4x3x2 +
                                        "CompressedData = True\nElementType = MET_UCHAR\n"
                                        "ElementDataFile = LOCAL\n" +
                                        packed);
    EXPECT_IO_ERROR(read_metaimage_image(file("packed.mha")), file("packed.mha"), words);
  }
}

// 8 MB of labels, nearly all 0, compress to a few KB: inflated in growing steps, whole.
TEST_F(MetaImage, ReadsAHighlyCompressedVolumeWhole) {
  Labels labels(testing::turned_grid({200, 200, 100}));
  labels.voxels[12345] = 3;
  labels.voxels.back() = 7;  // the last step's last voxel
  write_metaimage_labels(file("labels.mha"), labels);
  ASSERT_LT(std::filesystem::file_size(file("labels.mha")), 100000u);
  EXPECT_TRUE(testing::same_bits(read_metaimage_labels(file("labels.mha")), labels));
}

// 16 KB of zlib data whose header claims 1000³ floats (4 GB): refused before anything of that
// size is allocated; the child may use only 256 MB more address space than it starts with.
TEST_F(MetaImage, RefusesCompressedVoxelsThatCannotHoldWhatTheHeaderClaims) {
  if (!testing::kAddressSpaceCanBeLimited) GTEST_SKIP() << "AddressSanitizer: no RLIMIT_AS";
  std::string zeros(16 * 1000 * 1000, '\0');
  uLongf packed_size = compressBound(zeros.size());
  std::string packed(packed_size, '\0');
  ASSERT_EQ(compress2(reinterpret_cast<Bytef*>(packed.data()), &packed_size,
                      reinterpret_cast<const Bytef*>(zeros.data()), zeros.size(), 9),
            Z_OK);
  packed.resize(packed_size);
  ASSERT_LT(packed.size(), 20000u);
  write_bytes(file("bomb.mha"),
              "NDims = 3\nDimSize = 1000 1000 1000\nCompressedData = True\n"
              "ElementType = MET_FLOAT\nElementDataFile = LOCAL\n" +
                  packed);
  const int exit_code = testing::in_limited_child({.more_address_space_bytes = 256 << 20}, [&] {
    try {
      read_metaimage_image(file("bomb.mha"));
      return 2;
    } catch (const IoError& e) {
      return std::string(e.what()).find("cannot hold the 4000000000 bytes") != std::string::npos
                 ? 0
                 : 3;
    } catch (const std::bad_alloc&) {
      return 4;
    }
  });
  EXPECT_EQ(exit_code, 0);
}

// Memory that runs out while a volume is read is an error naming the file and the bytes. The
// file is 1 GiB of zeros, sparse on disk; the child may use only 64 MB more address space.
TEST_F(MetaImage, NamesTheFileAndTheBytesWhenMemoryRunsOut) {
  if (!testing::kAddressSpaceCanBeLimited) GTEST_SKIP() << "AddressSanitizer: no RLIMIT_AS";
  const std::string header =
      "NDims = 3\nDimSize = 512 512 1024\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n";
  write_bytes(file("big.mha"), header);
  std::filesystem::resize_file(file("big.mha"), header.size() + (std::uintmax_t{1} << 30));
  const int exit_code = testing::in_limited_child({.more_address_space_bytes = 64 << 20}, [&] {
    try {
      read_metaimage_image(file("big.mha"));
      return 2;
    } catch (const IoError& e) {
      const std::string message = e.what();
      return message.starts_with(path("big.mha") + ": there is not enough memory to read it (") &&
                     message.find(" bytes asked for)") != std::string::npos
                 ? 0
                 : 3;
    } catch (const std::bad_alloc&) {
      return 4;  // an error that names no file
    }
  });
  EXPECT_EQ(exit_code, 0);
}

// A write past the file size limit is an error; the file that was there stays, whole.
TEST_F(MetaImage, AFailedWriteKeepsTheOldFile) {
  const Image ct = testing::random_ct(testing::turned_grid({40, 40, 40}));
  for (const char* name : {"ct.mha", "ct.mhd"}) {
    write_metaimage_image(file(name), testing::random_ct(testing::turned_grid()), false);
    const std::string old_header = read_bytes(file(name));
    const std::string old_raw = read_bytes(file("ct.raw"));
    const int exit_code = testing::in_limited_child({.file_size_bytes = 4096}, [&] {
      try {
        write_metaimage_image(file(name), ct, false);
        return 2;
      } catch (const IoError& e) {
        return std::string(e.what()).find("File too large") != std::string::npos ? 0 : 3;
      }
    });
    EXPECT_EQ(exit_code, 0) << name;
    EXPECT_EQ(read_bytes(file(name)), old_header) << name;
    EXPECT_EQ(read_bytes(file("ct.raw")), old_raw) << name;
    EXPECT_TRUE(testing::same_bits(read_metaimage_image(file(name)),
                                   testing::random_ct(testing::turned_grid())))
        << name;
  }
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(folder_), {}), 3);
}

}  // namespace
}  // namespace tidal::volume
