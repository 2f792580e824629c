// DICOM import errors that need no DICOM writer; series written by plastimatch and DCMTK are
// imported in tests/integration/volume_peers.cpp.
#include "volume/dicom.hpp"

#include <gtest/gtest.h>

#include "support/volumes.hpp"

namespace tidal::volume {
namespace {

class Dicom : public testing::ScratchFolder {};

TEST_F(Dicom, RefusesAFolderWithoutDicomImages) {
  EXPECT_IO_ERROR(read_dicom_series(folder_), folder_, "no DICOM images (0 files looked at)");
  testing::write_bytes(file("notes.txt"), "CT of patient 4\n");
  testing::write_bytes(file("IM0001"), std::string(300, '\0'));
  EXPECT_IO_ERROR(read_dicom_series(folder_), folder_, "no DICOM images (2 files looked at)");
}

TEST_F(Dicom, RefusesAFile) {
  testing::write_bytes(file("slice.dcm"), "x");
  EXPECT_IO_ERROR(read_dicom_series(file("slice.dcm")), file("slice.dcm"), "not a folder");
}

}  // namespace
}  // namespace tidal::volume
