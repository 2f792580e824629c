// NIfTI-1 single files (.nii, .nii.gz), read and written through Debian's libnifti2.
//
// NIfTI positions are RAS; Tidal's are LPS like ITK and DICOM, so x and y of the origin and of
// the direction are negated on the way in and out. Displacement vectors are stored as ITK and
// plastimatch store them (tests/integration/volume_peers.cpp): LPS components, unconverted,
// in a 5-D image (dim[0]=5, dim[4]=1, dim[5]=3, intent VECTOR, components slowest).
// The header stores spacing, origin and direction as float32: a Geometry survives a round
// trip bit for bit when its numbers are floats (axis-aligned or permuted directions), to float
// precision otherwise.
#pragma once

#include <filesystem>

#include "volume/io_error.hpp"
#include "volume/volume.hpp"

namespace tidal::volume {

// Reads a 3-D scalar image of any integer or float datatype as float, with scl_slope and
// scl_inter applied. Throws IoError on unreadable, truncated or inconsistent files,
// unsupported datatypes, more than one volume, and NaN or infinite voxels (naming the first).
Image read_nifti_image(const std::filesystem::path& path);
// Reads a label map stored as uint8, int8, int16, uint16 or int32 without scaling.
Labels read_nifti_labels(const std::filesystem::path& path);
// Reads a vector image with three float32 or float64 components per voxel.
DisplacementField read_nifti_field(const std::filesystem::path& path);

// Writes float32. Throws IoError if the file cannot be written.
void write_nifti_image(const std::filesystem::path& path, const Image& image);
// Writes int16 when every label fits (the usual type of label maps), int32 otherwise.
void write_nifti_labels(const std::filesystem::path& path, const Labels& labels);
// Writes float32 intent VECTOR, the layout ITK reads as a displacement field.
void write_nifti_field(const std::filesystem::path& path, const DisplacementField& field);

}  // namespace tidal::volume
