// MetaImage (.mha with the voxels inside, .mhd with a separate .raw/.zraw), ITK's own format,
// written here from its description; there is no packaged MetaIO library.
//
// MetaImage is LPS like Tidal: Offset is the origin, ElementSpacing the spacing, and
// TransformMatrix lists the direction's columns one after another (the i axis first), as ITK
// writes it. Numbers are written in shortest round-trip form, so a Geometry survives exactly.
// Fields are MET_FLOAT with ElementNumberOfChannels = 3, components interleaved per voxel.
#pragma once

#include <filesystem>

#include "volume/io_error.hpp"
#include "volume/volume.hpp"

namespace tidal::volume {

// Reads a 3-D scalar image of any MET_ integer or float type as float. Throws IoError on
// unreadable, truncated or inconsistent files (naming the header line), unsupported element
// types and NaN or infinite voxels (naming the first).
Image read_metaimage_image(const std::filesystem::path& path);
// Reads labels stored as MET_UCHAR, MET_CHAR, MET_SHORT, MET_USHORT or MET_INT.
Labels read_metaimage_labels(const std::filesystem::path& path);
// Reads a 3-channel MET_FLOAT or MET_DOUBLE image.
DisplacementField read_metaimage_field(const std::filesystem::path& path);

// Writers: `compress` stores the voxels zlib-compressed (CompressedData = True).
void write_metaimage_image(const std::filesystem::path& path, const Image& image,
                           bool compress = true);
// MET_SHORT when every label fits, MET_INT otherwise.
void write_metaimage_labels(const std::filesystem::path& path, const Labels& labels,
                            bool compress = true);
void write_metaimage_field(const std::filesystem::path& path, const DisplacementField& field,
                           bool compress = true);

}  // namespace tidal::volume
