// One entry point by file name, and the promise that matters most: a CT, its labels and a
// field go NIfTI → MetaImage → patient package → NIfTI without changing a bit.
#include "volume/io.hpp"

#include <gtest/gtest.h>

#include "support/volumes.hpp"
#include "volume/patient.hpp"

namespace tidal::volume {
namespace {

class VolumeFiles : public testing::ScratchFolder {};

TEST_F(VolumeFiles, CrossEveryFormatBitForBit) {
  // Exact in float, so that NIfTI's float32 header keeps the geometry too.
  const Geometry g = testing::turned_grid({9, 8, 7});
  const Image ct = testing::random_ct(g);
  const Labels labels = testing::random_labels(g);
  const DisplacementField field = testing::random_field(g);

  write_image(file("ct.nii.gz"), ct);
  write_labels(file("labels.nii.gz"), labels);
  write_field(file("field.nii.gz"), field);
  write_image(file("ct.mha"), read_image(file("ct.nii.gz")));
  write_labels(file("labels.mhd"), read_labels(file("labels.nii.gz")));
  write_field(file("field.mha"), read_field(file("field.nii.gz")));

  PatientPackage patient;
  patient.ct = read_image(file("ct.mha"));
  patient.labels = read_labels(file("labels.mhd"));
  patient.a1 = patient.a2 = patient.a3 = read_field(file("field.mha"));
  write_patient(file("patient.vdb"), patient);
  const PatientPackage back = read_patient(file("patient.vdb"));

  write_image(file("ct-again.nii"), back.ct);
  write_labels(file("labels-again.nii"), back.labels);
  write_field(file("field-again.nii"), *back.a3);
  const Image ct_again = read_image(file("ct-again.nii"));
  const Labels labels_again = read_labels(file("labels-again.nii"));
  const DisplacementField field_again = read_field(file("field-again.nii"));
  testing::expect_same_geometry(ct_again.geometry, g);
  testing::expect_same_geometry(labels_again.geometry, g);
  testing::expect_same_geometry(field_again.geometry, g);
  EXPECT_TRUE(testing::same_bits(ct_again, ct));
  EXPECT_TRUE(testing::same_bits(labels_again, labels));
  EXPECT_TRUE(testing::same_bits(field_again, field));
}

TEST_F(VolumeFiles, RefuseNamesOfUnknownFormats) {
  const Image ct = testing::random_ct(testing::turned_grid());
  EXPECT_IO_ERROR(write_image(file("ct.nrrd"), ct), file("ct.nrrd"), "Use .nii.gz, .nii, .mha");
  EXPECT_IO_ERROR(read_field(file("field.vtk")), file("field.vtk"), "no volume format");
}

TEST_F(VolumeFiles, ReadAFolderAsADicomSeries) {
  // Without GDCM (TIDAL_DICOM) the folder is refused for want of DICOM import.
  EXPECT_IO_ERROR(read_image(folder_), folder_,
                  TIDAL_HAVE_DICOM ? "no DICOM images" : "has no DICOM import");
}

}  // namespace
}  // namespace tidal::volume
