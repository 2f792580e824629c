// MetaImage: round trips in every variant, headers as ITK writes them, and bad files.
#include "volume/metaimage.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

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
  EXPECT_IO_ERROR(read_metaimage_image(file("bad.mha")), file("bad.mha"), "are corrupt");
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

}  // namespace
}  // namespace tidal::volume
