#include "volume/io.hpp"

#include <string>

#include "volume/dicom.hpp"
#include "volume/metaimage.hpp"
#include "volume/nifti.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;

enum class Format { Nifti, MetaImage };

Format format_of(const fs::path& path) {
  const std::string name = path.filename().string();
  if (name.ends_with(".nii") || name.ends_with(".nii.gz")) return Format::Nifti;
  if (name.ends_with(".mha") || name.ends_with(".mhd")) return Format::MetaImage;
  throw IoError(path, "its extension names no volume format Tidal knows",
                "Use .nii.gz, .nii, .mha or .mhd (or a folder of DICOM files for a CT)");
}

}  // namespace

Image read_image(const fs::path& path) {
  if (fs::is_directory(path)) return read_dicom_series(path).ct;
  return format_of(path) == Format::Nifti ? read_nifti_image(path) : read_metaimage_image(path);
}

Labels read_labels(const fs::path& path) {
  return format_of(path) == Format::Nifti ? read_nifti_labels(path) : read_metaimage_labels(path);
}

DisplacementField read_field(const fs::path& path) {
  return format_of(path) == Format::Nifti ? read_nifti_field(path) : read_metaimage_field(path);
}

void write_image(const fs::path& path, const Image& image) {
  if (format_of(path) == Format::Nifti)
    write_nifti_image(path, image);
  else
    write_metaimage_image(path, image);
}

void write_labels(const fs::path& path, const Labels& labels) {
  if (format_of(path) == Format::Nifti)
    write_nifti_labels(path, labels);
  else
    write_metaimage_labels(path, labels);
}

void write_field(const fs::path& path, const DisplacementField& field) {
  if (format_of(path) == Format::Nifti)
    write_nifti_field(path, field);
  else
    write_metaimage_field(path, field);
}

}  // namespace tidal::volume
