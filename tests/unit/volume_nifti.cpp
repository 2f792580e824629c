// NIfTI-1 through libnifti: round trips, the header as other tools see it (RAS, ITK's vector
// layout), and every kind of bad file.
#include "volume/nifti.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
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

class Nifti : public testing::ScratchFolder {};

// The fields of a NIfTI-1 header that the tests set by hand.
struct HandMadeHeader {
  std::int32_t header_size = 348;
  std::int16_t dim[8] = {3, 4, 3, 2, 1, 1, 1, 1};
  std::int16_t intent_code = 0;
  std::int16_t datatype = 4;  // int16
  std::int16_t bitpix = 16;
  float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1};
  float vox_offset = 352;
  float scl_slope = 0, scl_inter = 0;
  char magic[4] = {'n', '+', '1', '\0'};

  std::string bytes() const {
    // Padding up to the voxels, within reason: tests also give absurd offsets.
    const float padded = std::clamp<float>(vox_offset, 352, 4096);
    std::string out(static_cast<std::size_t>(padded), '\0');
    const auto put = [&](std::size_t at, const void* value, std::size_t size) {
      std::memcpy(out.data() + at, value, size);
    };
    put(0, &header_size, 4);
    put(40, dim, sizeof dim);
    put(68, &intent_code, 2);
    put(70, &datatype, 2);
    put(72, &bitpix, 2);
    put(76, pixdim, sizeof pixdim);
    put(108, &vox_offset, 4);
    put(112, &scl_slope, 4);
    put(116, &scl_inter, 4);
    put(344, magic, 4);
    return out;
  }
};

template <typename T>
std::string values_bytes(const std::vector<T>& values) {
  return {reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T)};
}

// `bytes` as a .nii.gz holds them.
std::string gzipped(const std::string& bytes) {
  z_stream stream{};
  EXPECT_EQ(deflateInit2(&stream, 9, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&stream, bytes.size()), '\0');
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
  stream.avail_in = static_cast<uInt>(bytes.size());
  stream.next_out = reinterpret_cast<Bytef*>(out.data());
  stream.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&stream, Z_FINISH), Z_STREAM_END);
  out.resize(stream.total_out);
  deflateEnd(&stream);
  return out;
}

template <typename T>
T header_value(const std::string& bytes, std::size_t at) {
  T value;
  std::memcpy(&value, bytes.data() + at, sizeof value);
  return value;
}

TEST_F(Nifti, RoundTripsImagesBitForBitWithTheirGeometry) {
  const Image ct = testing::random_ct(testing::turned_grid());
  for (const char* name : {"ct.nii.gz", "ct.nii"}) {
    write_nifti_image(file(name), ct);
    const Image back = read_nifti_image(file(name));
    testing::expect_same_geometry(back.geometry, ct.geometry);
    EXPECT_TRUE(testing::same_bits(back, ct)) << name;
  }
}

TEST_F(Nifti, RoundTripsLabelsAndFieldsBitForBit) {
  const Geometry g = testing::turned_grid();
  const Labels labels = testing::random_labels(g);
  write_nifti_labels(file("labels.nii.gz"), labels);
  const Labels labels_back = read_nifti_labels(file("labels.nii.gz"));
  testing::expect_same_geometry(labels_back.geometry, g);
  EXPECT_TRUE(testing::same_bits(labels_back, labels));

  const DisplacementField field = testing::random_field(g);
  write_nifti_field(file("field.nii.gz"), field);
  const DisplacementField field_back = read_nifti_field(file("field.nii.gz"));
  testing::expect_same_geometry(field_back.geometry, g);
  EXPECT_TRUE(testing::same_bits(field_back, field));
}

TEST_F(Nifti, KeepsAnObliqueGeometryToFloatPrecision) {
  const Image ct = testing::random_ct(testing::oblique_grid());
  write_nifti_image(file("oblique.nii"), ct);
  const Geometry back = read_nifti_image(file("oblique.nii")).geometry;
  const Geometry& g = ct.geometry;
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(back.origin_mm[a], g.origin_mm[a], 1e-4);
    EXPECT_NEAR(back.spacing_mm[a], g.spacing_mm[a], 1e-6);
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(back.direction[a][r], g.direction[a][r], 1e-6);
  }
}

TEST_F(Nifti, WritesRasPositionsInBothSformAndQform) {
  const Image ct = testing::random_ct(testing::turned_grid());
  write_nifti_image(file("ct.nii"), ct);
  const std::string header = read_bytes(file("ct.nii"));
  EXPECT_EQ(header_value<std::int16_t>(header, 252), 1);      // qform_code: scanner anatomical
  EXPECT_EQ(header_value<std::int16_t>(header, 254), 1);      // sform_code
  EXPECT_EQ(header_value<float>(header, 280 + 12), 120.5f);   // srow_x[3] = -origin x (LPS)
  EXPECT_EQ(header_value<float>(header, 296 + 12), -33.25f);  // srow_y[3] = -origin y
  EXPECT_EQ(header_value<float>(header, 312 + 12), 7.0f);     // srow_z[3] = origin z
  // The i axis is +y in LPS, so -y in RAS: srow_y[0] = -spacing_i.
  EXPECT_EQ(header_value<float>(header, 296), -0.75f);
  EXPECT_EQ(header_value<float>(header, 268), 120.5f);  // qoffset_x agrees with the sform
}

TEST_F(Nifti, WritesFieldsInTheVectorLayoutOfItk) {
  const Geometry g = testing::turned_grid();
  const DisplacementField field = testing::random_field(g);
  write_nifti_field(file("field.nii"), field);
  const std::string bytes = read_bytes(file("field.nii"));
  const std::int16_t expected_dim[8] = {5, 7, 6, 5, 1, 3, 1, 1};
  for (int a = 0; a < 8; ++a)
    EXPECT_EQ(header_value<std::int16_t>(bytes, 40 + 2 * a), expected_dim[a]);
  EXPECT_EQ(header_value<std::int16_t>(bytes, 68), 1007);  // NIFTI_INTENT_VECTOR
  EXPECT_EQ(header_value<std::int16_t>(bytes, 70), 16);    // float32
  // Components slowest: every x, then every y; LPS components as ITK stores them.
  const std::size_t count = g.voxel_count();
  EXPECT_EQ(header_value<float>(bytes, 352), field.voxels[0].x);
  EXPECT_EQ(header_value<float>(bytes, 352 + 4), field.voxels[1].x);
  EXPECT_EQ(header_value<float>(bytes, 352 + 4 * count), field.voxels[0].y);
  EXPECT_EQ(header_value<float>(bytes, 352 + 8 * count + 4), field.voxels[1].z);
}

TEST_F(Nifti, WritesLabelsAsInt16WhenTheyFitAndInt32Otherwise) {
  Labels labels = testing::random_labels(testing::turned_grid());
  write_nifti_labels(file("small.nii"), labels);
  EXPECT_EQ(header_value<std::int16_t>(read_bytes(file("small.nii")), 70), 4);  // int16
  labels.voxels[3] = 40000;
  write_nifti_labels(file("large.nii"), labels);
  EXPECT_EQ(header_value<std::int16_t>(read_bytes(file("large.nii")), 70), 8);  // int32
  EXPECT_TRUE(testing::same_bits(read_nifti_labels(file("large.nii")), labels));
}

TEST_F(Nifti, AppliesSlopeAndInterceptToIntegerImages) {
  HandMadeHeader header;
  header.scl_slope = 2.0f;
  header.scl_inter = -1024.0f;
  std::vector<std::int16_t> stored(24);
  for (std::size_t n = 0; n < stored.size(); ++n) stored[n] = static_cast<std::int16_t>(n * 100);
  write_bytes(file("scaled.nii"), header.bytes() + values_bytes(stored));
  const Image image = read_nifti_image(file("scaled.nii"));
  ASSERT_EQ(image.geometry.size, glm::ivec3(4, 3, 2));
  for (std::size_t n = 0; n < stored.size(); ++n)
    EXPECT_EQ(image.voxels[n], 2.0f * stored[n] - 1024.0f);
  // No sform or qform: NIfTI's spacing-only grid, which is RAS, so LPS x and y point back.
  EXPECT_EQ(image.geometry.direction[0], glm::dvec3(-1, 0, 0));
  EXPECT_EQ(image.geometry.direction[1], glm::dvec3(0, -1, 0));
}

TEST_F(Nifti, ReadsBigEndianFiles) {
  HandMadeHeader header;
  header.scl_slope = 1.0f;
  header.scl_inter = 0.5f;
  std::string bytes = header.bytes();
  // Swap every header field the reader looks at, then the voxels.
  const auto swap_at = [&](std::size_t at, std::size_t width) {
    std::reverse(bytes.begin() + at, bytes.begin() + at + width);
  };
  swap_at(0, 4);
  for (int a = 0; a < 8; ++a) swap_at(40 + 2 * a, 2);
  swap_at(68, 2);
  swap_at(70, 2);
  swap_at(72, 2);
  for (int a = 0; a < 8; ++a) swap_at(76 + 4 * a, 4);
  for (std::size_t at : {108, 112, 116}) swap_at(at, 4);
  for (int n = 0; n < 24; ++n) {
    const auto value = static_cast<std::uint16_t>(300 * n - 3000);
    bytes += static_cast<char>(value >> 8);
    bytes += static_cast<char>(value & 0xff);
  }
  write_bytes(file("big.nii"), bytes);
  const Image image = read_nifti_image(file("big.nii"));
  ASSERT_EQ(image.geometry.size, glm::ivec3(4, 3, 2));
  for (int n = 0; n < 24; ++n) EXPECT_EQ(image.voxels[n], 300.0f * n - 3000 + 0.5f);
}

TEST_F(Nifti, ReadsUint8Labels) {
  HandMadeHeader header;
  header.datatype = 2;
  header.bitpix = 8;
  std::vector<std::uint8_t> ids(24);
  for (std::size_t n = 0; n < ids.size(); ++n) ids[n] = static_cast<std::uint8_t>(200 + n);
  write_bytes(file("labels.nii"), header.bytes() + values_bytes(ids));
  const Labels labels = read_nifti_labels(file("labels.nii"));
  for (std::size_t n = 0; n < ids.size(); ++n) EXPECT_EQ(labels.voxels[n], ids[n]);
}

TEST_F(Nifti, RefusesMissingShortAndForeignFiles) {
  EXPECT_IO_ERROR(read_nifti_image(file("absent.nii")), file("absent.nii"), "cannot open");
  write_bytes(file("short.nii"), std::string(100, '\0'));
  EXPECT_IO_ERROR(read_nifti_image(file("short.nii")), file("short.nii"), "fewer than a NIfTI-1");
  write_bytes(file("text.nii"), std::string(400, 'x'));
  EXPECT_IO_ERROR(read_nifti_image(file("text.nii")), file("text.nii"), "not NIfTI-1");
  HandMadeHeader pair;
  std::memcpy(pair.magic, "ni1", 4);
  write_bytes(file("pair.nii"), pair.bytes() + std::string(48, '\0'));
  EXPECT_IO_ERROR(read_nifti_image(file("pair.nii")), file("pair.nii"), ".hdr/.img pair");
}

TEST_F(Nifti, RefusesDimensionsBelowOne) {
  HandMadeHeader header;
  header.dim[2] = 0;
  write_bytes(file("empty.nii"), header.bytes());
  EXPECT_IO_ERROR(read_nifti_image(file("empty.nii")), file("empty.nii"), "dim[2] is 0");
  header.dim[2] = -3;
  write_bytes(file("negative.nii"), header.bytes());
  EXPECT_IO_ERROR(read_nifti_image(file("negative.nii")), file("negative.nii"), "dim[2] is -3");
  header.dim[2] = 3;
  header.dim[0] = 0;
  write_bytes(file("none.nii"), header.bytes());
  EXPECT_IO_ERROR(read_nifti_image(file("none.nii")), file("none.nii"), "dim[0] is 0");
}

TEST_F(Nifti, RefusesAVoxOffsetInsideTheHeader) {
  HandMadeHeader header;
  header.vox_offset = 200;
  write_bytes(file("offset.nii"), header.bytes() + std::string(48, '\0'));
  EXPECT_IO_ERROR(read_nifti_image(file("offset.nii")), file("offset.nii"), "vox_offset is 200");
  header.vox_offset = 1e30f;  // found by the fuzzer: beyond any integer type
  write_bytes(file("far.nii"), header.bytes() + std::string(48, '\0'));
  EXPECT_IO_ERROR(read_nifti_image(file("far.nii")), file("far.nii"), "vox_offset is 1e+30");
}

TEST_F(Nifti, RefusesUnsupportedDatatypes) {
  HandMadeHeader header;
  header.datatype = 128;  // RGB24
  header.bitpix = 24;
  write_bytes(file("rgb.nii"), header.bytes() + std::string(72, '\0'));
  EXPECT_IO_ERROR(read_nifti_image(file("rgb.nii")), file("rgb.nii"), "datatype 128");
}

TEST_F(Nifti, RefusesTruncatedFiles) {
  const Image ct = testing::random_ct(testing::turned_grid());
  write_nifti_image(file("whole.nii"), ct);
  const std::string whole = read_bytes(file("whole.nii"));
  write_bytes(file("cut.nii"), whole.substr(0, whole.size() - 10));
  EXPECT_IO_ERROR(
      read_nifti_image(file("cut.nii")), file("cut.nii"),
      fmt::format("it has {} bytes but its header needs {}", whole.size() - 10, whole.size()));
  write_nifti_image(file("whole.nii.gz"), ct);
  const std::string packed = read_bytes(file("whole.nii.gz"));
  write_bytes(file("cut.nii.gz"), packed.substr(0, packed.size() / 2));
  EXPECT_IO_ERROR(read_nifti_image(file("cut.nii.gz")), file("cut.nii.gz"),
                  "its compressed data end early");
}

TEST_F(Nifti, NamesTheFirstNanVoxel) {
  HandMadeHeader header;
  header.datatype = 16;
  header.bitpix = 32;
  std::vector<float> values(24, 1.0f);
  values[2 + 4 * 1] = std::numeric_limits<float>::quiet_NaN();  // voxel (2, 1, 0)
  values[20] = std::numeric_limits<float>::quiet_NaN();
  write_bytes(file("nan.nii"), header.bytes() + values_bytes(values));
  EXPECT_IO_ERROR(read_nifti_image(file("nan.nii")), file("nan.nii"), "voxel (2, 1, 0) is nan");
}

TEST_F(Nifti, RefusesTheWrongKindOfVolume) {
  const Geometry g = testing::turned_grid();
  write_nifti_field(file("field.nii"), testing::random_field(g));
  EXPECT_IO_ERROR(read_nifti_image(file("field.nii")), file("field.nii"), "vector image");
  write_nifti_image(file("ct.nii"), testing::random_ct(g));
  EXPECT_IO_ERROR(read_nifti_field(file("ct.nii")), file("ct.nii"), "not a displacement field");
  EXPECT_IO_ERROR(read_nifti_labels(file("ct.nii")), file("ct.nii"), "stored as FLOAT32");
  HandMadeHeader phases;
  phases.dim[0] = 4;
  phases.dim[4] = 2;
  write_bytes(file("phases.nii"), phases.bytes() + std::string(96, '\0'));
  EXPECT_IO_ERROR(read_nifti_image(file("phases.nii")), file("phases.nii"), "2 values per voxel");
}

TEST_F(Nifti, RefusesToWriteWhereItCannot) {
  const Image ct = testing::random_ct(testing::turned_grid());
  EXPECT_IO_ERROR(write_nifti_image(file("ct.png"), ct), file("ct.png"), ".nii or .nii.gz");
  EXPECT_IO_ERROR(write_nifti_image(file("absent/ct.nii"), ct), file("absent/ct.nii"),
                  "does not exist");
  Image broken = ct;
  broken.voxels.pop_back();
  EXPECT_IO_ERROR(write_nifti_image(file("broken.nii"), broken), file("broken.nii"), "209 values");
}

// A flipped byte inside the compressed data is "damaged", not "0 bytes" or "too short".
TEST_F(Nifti, SaysADamagedGzipFileIsDamaged) {
  write_nifti_image(file("whole.nii.gz"), testing::random_ct(testing::turned_grid({30, 30, 30})));
  const std::string whole = read_bytes(file("whole.nii.gz"));
  for (const std::size_t at : {std::size_t{40}, whole.size() / 2, whole.size() - 6}) {
    std::string bytes = whole;
    bytes[at] ^= 0x10;
    write_bytes(file("flipped.nii.gz"), bytes);
    EXPECT_IO_ERROR(read_nifti_image(file("flipped.nii.gz")), file("flipped.nii.gz"),
                    "its compressed data are damaged (zlib: ");
  }
}

// Cut just before gzip's 8-byte trailer, every voxel still inflates; only the CRC-32 at the
// end tells that the file is not whole, so it is read to its end.
TEST_F(Nifti, RefusesAGzipFileCutBeforeItsChecksum) {
  write_nifti_image(file("whole.nii.gz"), testing::random_ct(testing::turned_grid()));
  const std::string whole = read_bytes(file("whole.nii.gz"));
  write_bytes(file("cut.nii.gz"), whole.substr(0, whole.size() - 8));
  EXPECT_IO_ERROR(read_nifti_image(file("cut.nii.gz")), file("cut.nii.gz"),
                  "its compressed data end before their checksum: the file is cut short");
}

// A few KB of gzip whose header claims 1000³ int16 (2 GB): refused before the voxels are
// allocated; the child may use only 256 MB more address space than it starts with.
TEST_F(Nifti, RefusesACompressedFileThatCannotHoldWhatTheHeaderClaims) {
  if (!testing::kAddressSpaceCanBeLimited) GTEST_SKIP() << "AddressSanitizer: no RLIMIT_AS";
  HandMadeHeader header;
  header.dim[1] = header.dim[2] = header.dim[3] = 1000;
  write_bytes(file("bomb.nii.gz"), gzipped(header.bytes() + std::string(1 << 20, '\0')));
  const int exit_code = testing::in_limited_child({.more_address_space_bytes = 256 << 20}, [&] {
    try {
      read_nifti_image(file("bomb.nii.gz"));
      return 2;
    } catch (const IoError& e) {
      return std::string(e.what()).find("cannot hold the 2000000352 bytes") != std::string::npos
                 ? 0
                 : 3;
    } catch (const std::bad_alloc&) {
      return 4;
    }
  });
  EXPECT_EQ(exit_code, 0);
}

// A write past the file size limit (libnifti would only print NWAD) is an error; the file that
// was there stays, whole.
TEST_F(Nifti, AFailedWriteKeepsTheOldFile) {
  const Image small = testing::random_ct(testing::turned_grid());
  const Image large = testing::random_ct(testing::turned_grid({40, 40, 40}));
  for (const char* name : {"ct.nii", "ct.nii.gz"}) {
    write_nifti_image(file(name), small);
    const std::string old_bytes = read_bytes(file(name));
    const int exit_code = testing::in_limited_child({.file_size_bytes = 4096}, [&] {
      try {
        write_nifti_image(file(name), large);
        return 2;
      } catch (const IoError& e) {
        return std::string(e.what()).find("File too large") != std::string::npos ? 0 : 3;
      }
    });
    EXPECT_EQ(exit_code, 0) << name;
    EXPECT_EQ(read_bytes(file(name)), old_bytes) << name;
    EXPECT_TRUE(testing::same_bits(read_nifti_image(file(name)), small)) << name;
  }
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(folder_), {}), 2);
}

}  // namespace
}  // namespace tidal::volume
