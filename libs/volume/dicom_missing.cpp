// DICOM import in a build without GDCM (TIDAL_DICOM=OFF, or libgdcm-dev missing): the one
// function says so, so `tidal import dicom` fails with a clear error instead of not existing.
#include "volume/dicom.hpp"

namespace tidal::volume {

DicomSeries read_dicom_series(const std::filesystem::path& folder,
                              const std::function<void(std::size_t, std::size_t)>&) {
  throw IoError(folder, "this build of Tidal has no DICOM import (configured without GDCM)",
                "Rebuild with libgdcm-dev installed and TIDAL_DICOM=AUTO or ON, or convert the "
                "series to NIfTI with another tool (e.g. plastimatch convert)");
}

}  // namespace tidal::volume
