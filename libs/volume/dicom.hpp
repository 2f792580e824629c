// DICOM CT series import (through GDCM): a folder of slices becomes one Image in HU.
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <string>

#include "volume/io_error.hpp"
#include "volume/volume.hpp"

namespace tidal::volume {

struct DicomSeries {
  Image ct;  // HU: stored values × RescaleSlope + RescaleIntercept
  std::string series_instance_uid;
  std::string series_description;
  std::size_t skipped_files = 0;  // files in the folder that are not DICOM images
};

// Reads the files directly inside `folder` (not its subfolders). Slices are sorted by their
// position along the slice normal (row × column axis of ImageOrientationPatient); the origin
// is the first slice's ImagePositionPatient, the k spacing the mean distance between slices.
// Throws IoError naming the folder (and the slice files at fault) when it holds no DICOM
// image, more than one series (naming each SeriesInstanceUID), a modality other than CT,
// slices of different sizes, orientations or pixel spacings, two slices at one position,
// uneven spacing (a missing slice), or slices that shift sideways (gantry tilt).
// `progress`, if given, is called after each file with the files read so far and in all.
DicomSeries read_dicom_series(
    const std::filesystem::path& folder,
    const std::function<void(std::size_t read, std::size_t files)>& progress = {});

}  // namespace tidal::volume
