// libFuzzer target for the NIfTI and MetaImage readers: any bytes, under either name, must
// give a volume or an IoError, never a crash, a hang or a read out of bounds.
// Built with Clang only: see tests/fuzz/CMakeLists.txt.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "volume/metaimage.hpp"
#include "volume/nifti.hpp"

namespace {

const std::filesystem::path& scratch() {
  static const std::filesystem::path folder = [] {
    auto path = std::filesystem::temp_directory_path() /
                ("tidal-fuzz-volume-" + std::to_string(::getpid()));
    std::filesystem::create_directories(path);
    return path;
  }();
  return folder;
}

template <typename Read>
void read_as(const std::string& name, const std::uint8_t* data, std::size_t size, Read read) {
  const auto path = scratch() / name;
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    read(path);
  } catch (const tidal::volume::IoError&) {
    // the expected answer to most inputs
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tidal::volume;
  // The first byte picks the reader, so one corpus covers them all.
  if (size == 0) return 0;
  const std::uint8_t which = data[0] % 6;
  ++data;
  --size;
  switch (which) {
    case 0:
      read_as("in.nii", data, size, read_nifti_image);
      break;
    case 1:
      read_as("in.nii", data, size, read_nifti_labels);
      break;
    case 2:
      read_as("in.nii", data, size, read_nifti_field);
      break;
    case 3:
      read_as("in.mha", data, size, read_metaimage_image);
      break;
    case 4:
      read_as("in.mha", data, size, read_metaimage_labels);
      break;
    case 5:
      read_as("in.mha", data, size, read_metaimage_field);
      break;
  }
  return 0;
}
