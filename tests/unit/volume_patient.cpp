// The patient package: everything survives bit for bit, and damaged or foreign files are named.
#include "volume/patient.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "support/volumes.hpp"

namespace tidal::volume {
namespace {

using testing::read_bytes;
using testing::write_bytes;

class Patient : public testing::ScratchFolder {};

PatientPackage sample_patient(const Geometry& g) {
  PatientPackage patient;
  patient.ct = testing::random_ct(g);
  patient.labels = testing::random_labels(g, 70000);  // beyond int16: stored as int32
  patient.a1 = testing::random_field(g, 11);
  patient.a2 = testing::random_field(g, 12);
  patient.a3 = testing::random_field(g, 13);
  patient.meta.volume_min_ml = -12.5;
  patient.meta.volume_max_ml = 612.25;
  patient.meta.flow_min_ml_s = -400.125;
  patient.meta.flow_max_ml_s = 380.0 / 3.0;
  patient.meta.reference_phase = 7;
  patient.meta.phase_count = 14;
  patient.meta.provenance = "phantom seed 4; tidal model fit, 14 phases";
  return patient;
}

TEST_F(Patient, RoundTripsEverythingBitForBit) {
  const Geometry g = testing::oblique_grid();
  const PatientPackage patient = sample_patient(g);
  write_patient(file("patient.vdb"), patient);
  const PatientPackage back = read_patient(file("patient.vdb"));
  testing::expect_same_geometry(back.ct.geometry, g);
  testing::expect_same_geometry(back.labels.geometry, g);
  EXPECT_TRUE(testing::same_bits(back.ct, patient.ct));
  EXPECT_TRUE(testing::same_bits(back.labels, patient.labels));
  ASSERT_TRUE(back.a1 && back.a2 && back.a3);
  testing::expect_same_geometry(back.a3->geometry, g);
  EXPECT_TRUE(testing::same_bits(*back.a1, *patient.a1));
  EXPECT_TRUE(testing::same_bits(*back.a2, *patient.a2));
  EXPECT_TRUE(testing::same_bits(*back.a3, *patient.a3));
  EXPECT_EQ(back.meta.volume_min_ml, patient.meta.volume_min_ml);
  EXPECT_EQ(back.meta.volume_max_ml, patient.meta.volume_max_ml);
  EXPECT_EQ(back.meta.flow_min_ml_s, patient.meta.flow_min_ml_s);
  EXPECT_EQ(back.meta.flow_max_ml_s, patient.meta.flow_max_ml_s);
  EXPECT_EQ(back.meta.reference_phase, 7);
  EXPECT_EQ(back.meta.phase_count, 14);
  EXPECT_EQ(back.meta.units, patient.meta.units);
  EXPECT_EQ(back.meta.provenance, patient.meta.provenance);
  EXPECT_EQ(back.meta.format_version, kPatientFormatVersion);
  // Nothing but the package: its temporary was renamed.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(folder_), {}), 1);
}

TEST_F(Patient, StoresACtAndLabelsWithoutAModel) {
  PatientPackage patient = sample_patient(testing::turned_grid());
  patient.a1.reset();
  patient.a2.reset();
  patient.a3.reset();
  write_patient(file("ct-only.vdb"), patient);
  const PatientPackage back = read_patient(file("ct-only.vdb"));
  EXPECT_TRUE(testing::same_bits(back.ct, patient.ct));
  EXPECT_FALSE(back.a1 || back.a2 || back.a3);
}

TEST_F(Patient, RefusesGridsOffTheCtsGrid) {
  PatientPackage patient = sample_patient(testing::turned_grid());
  patient.labels.geometry.origin_mm.x += 0.5;
  EXPECT_IO_ERROR(write_patient(file("p.vdb"), patient), file("p.vdb"),
                  "labels (7×6×5 voxels of 0.75×1.25×2.5 mm) is not on the CT's grid");
  patient = sample_patient(testing::turned_grid());
  patient.a2 = testing::random_field(testing::turned_grid({7, 6, 4}));
  EXPECT_IO_ERROR(write_patient(file("p.vdb"), patient), file("p.vdb"), "a2 (7×6×4");
  patient = sample_patient(testing::turned_grid());
  patient.a3.reset();
  EXPECT_IO_ERROR(write_patient(file("p.vdb"), patient), file("p.vdb"), "2 of its 3 coefficient");
  EXPECT_FALSE(std::filesystem::exists(file("p.vdb")));
}

TEST_F(Patient, RefusesFilesThatAreNotPackages) {
  EXPECT_IO_ERROR(read_patient(file("absent.vdb")), file("absent.vdb"), "does not exist");
  write_bytes(file("text.vdb"), "not a volume\n");
  EXPECT_IO_ERROR(read_patient(file("text.vdb")), file("text.vdb"),
                  "does not end in a Tidal integrity trailer");
  write_patient(file("whole.vdb"), sample_patient(testing::turned_grid()));
  const std::string whole = read_bytes(file("whole.vdb"));
  write_bytes(file("cut.vdb"), whole.substr(0, whole.size() / 2));
  EXPECT_IO_ERROR(read_patient(file("cut.vdb")), file("cut.vdb"), "cut short");
  // The OpenVDB file alone, as Tidal wrote packages before the trailer.
  write_bytes(file("old.vdb"), whole.substr(0, whole.size() - 24));
  EXPECT_IO_ERROR(read_patient(file("old.vdb")), file("old.vdb"),
                  "does not end in a Tidal integrity trailer");
}

// The integrity trailer's fields, each damaged alone: every one is named.
TEST_F(Patient, NamesWhatIsWrongWithTheTrailer) {
  write_patient(file("whole.vdb"), sample_patient(testing::turned_grid()));
  const std::string whole = read_bytes(file("whole.vdb"));
  const std::size_t trailer = whole.size() - 24;
  EXPECT_EQ(whole.substr(trailer, 8), "TIDALPKG");
  const auto damaged = [&](std::size_t at, char value) {
    std::string bytes = whole;
    bytes[at] = value;
    write_bytes(file("damaged.vdb"), bytes);
    return file("damaged.vdb");
  };
  EXPECT_IO_ERROR(read_patient(damaged(trailer + 8, 2)), file("damaged.vdb"),
                  "its integrity trailer has version 2; this Tidal reads version 1");
  EXPECT_IO_ERROR(read_patient(damaged(trailer + 16, char(whole[trailer + 16] ^ 1))),
                  file("damaged.vdb"), "its integrity trailer counts");
  EXPECT_IO_ERROR(read_patient(damaged(trailer + 12, char(whole[trailer + 12] ^ 1))),
                  file("damaged.vdb"), "it fails its integrity check");
  EXPECT_IO_ERROR(read_patient(damaged(100, char(whole[100] ^ 1))), file("damaged.vdb"),
                  "it fails its integrity check");
}

// Random byte flips (one or two bytes, anywhere) and cuts of a small package, seeded: each one
// is an IoError naming the file in one short line; none crashes, none gives a patient.
TEST_F(Patient, EveryFlipAndCutIsAnErrorNeverADifferentPatient) {
  write_patient(file("whole.vdb"), sample_patient(testing::turned_grid()));
  const std::string whole = read_bytes(file("whole.vdb"));
  std::mt19937 random(20240611);
  std::uniform_int_distribution<std::size_t> anywhere(0, whole.size() - 1);
  std::uniform_int_distribution<int> nonzero(1, 255);
  std::vector<std::string> variants;
  for (int n = 0; n < 240; ++n) {
    std::string bytes = whole;
    const int flips = n % 2 + 1;
    for (int f = 0; f < flips; ++f) bytes[anywhere(random)] ^= char(nonzero(random));
    if (bytes != whole) variants.push_back(bytes);
  }
  for (std::size_t at = whole.size() - 24; at < whole.size(); ++at) {  // every trailer byte
    variants.push_back(whole);
    variants.back()[at] ^= char(nonzero(random));
  }
  for (int n = 0; n < 60; ++n) variants.push_back(whole.substr(0, anywhere(random)));
  variants.push_back(whole + "x");  // something appended
  ASSERT_GE(variants.size(), 300u);

  int refused = 0;
  for (std::size_t n = 0; n < variants.size(); ++n) {
    write_bytes(file("damaged.vdb"), variants[n]);
    try {
      read_patient(file("damaged.vdb"));
      ADD_FAILURE() << "variant " << n << " was read as a patient";
    } catch (const IoError& e) {
      const std::string message = e.what();
      EXPECT_TRUE(message.starts_with(path("damaged.vdb") + ": ")) << message;
      EXPECT_LT(message.size(), 400u) << "variant " << n;
      EXPECT_EQ(message.find('\n'), std::string::npos) << message;
      ++refused;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "variant " << n << ": not an IoError but " << e.what();
    }
  }
  EXPECT_EQ(refused, int(variants.size()));
}

}  // namespace
}  // namespace tidal::volume
