// Volume files by name: the format follows the extension.
//   .nii .nii.gz   NIfTI-1 (nifti.hpp)        .mha .mhd   MetaImage (metaimage.hpp)
//   a folder       a DICOM CT series (dicom.hpp), images only
// Every function throws IoError naming the file, what is wrong, and what to do.
#pragma once

#include <filesystem>

#include "volume/io_error.hpp"
#include "volume/volume.hpp"

namespace tidal::volume {

Image read_image(const std::filesystem::path& path);
Labels read_labels(const std::filesystem::path& path);
DisplacementField read_field(const std::filesystem::path& path);

void write_image(const std::filesystem::path& path, const Image& image);
void write_labels(const std::filesystem::path& path, const Labels& labels);
void write_field(const std::filesystem::path& path, const DisplacementField& field);

}  // namespace tidal::volume
