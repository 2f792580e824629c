#include "volume/dicom.hpp"

#include <fmt/format.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmPixelFormat.h>
#include <gdcmTrace.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "volume/reading.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;

struct Slice {
  fs::path file;
  std::string series_uid, series_description, modality;
  glm::dvec3 position{0.0};                            // ImagePositionPatient, mm LPS
  glm::dvec3 row_axis{1, 0, 0}, column_axis{0, 1, 0};  // ImageOrientationPatient
  double column_spacing_mm = 1, row_spacing_mm = 1;    // along i and along j
  double thickness_mm = 0;
  int columns = 0, rows = 0;
  std::vector<float> hu;  // rows × columns, column index fastest
  double along_normal_mm = 0;
};

std::string text_of(const gdcm::DataSet& data, std::uint16_t group, std::uint16_t element) {
  const gdcm::Tag tag(group, element);
  if (!data.FindDataElement(tag)) return {};
  const gdcm::ByteValue* bytes = data.GetDataElement(tag).GetByteValue();
  if (!bytes) return {};
  std::string text(bytes->GetPointer(), bytes->GetLength());
  // DICOM pads values to an even length with a space or a NUL.
  while (!text.empty() && (text.back() == ' ' || text.back() == '\0')) text.pop_back();
  while (!text.empty() && text.front() == ' ') text.erase(0, 1);
  return text;
}

// A decimal-string value with backslash-separated parts ("0.5\0.5"); empty if absent or bad.
std::vector<double> numbers_of(const gdcm::DataSet& data, std::uint16_t group,
                               std::uint16_t element) {
  const std::string text = text_of(data, group, element);
  std::vector<double> values;
  const char* at = text.c_str();
  while (*at) {
    char* end = nullptr;
    const double value = std::strtod(at, &end);
    if (end == at) return {};
    values.push_back(value);
    at = end;
    while (*at == ' ' || *at == '\\') ++at;
  }
  return values;
}

template <typename Stored>
void rescale(const std::vector<char>& buffer, double slope, double intercept,
             std::vector<float>& hu) {
  const auto* stored = reinterpret_cast<const Stored*>(buffer.data());
  for (std::size_t n = 0; n < hu.size(); ++n)
    hu[n] = static_cast<float>(slope * static_cast<double>(stored[n]) + intercept);
}

// Reads one file; nothing if it is not a DICOM image (a text file, a DICOMDIR, a report).
std::optional<Slice> read_slice(const fs::path& file, const fs::path& folder) {
  gdcm::ImageReader reader;
  reader.SetFileName(file.c_str());
  if (!reader.Read()) return std::nullopt;
  const gdcm::Image& image = reader.GetImage();
  const gdcm::DataSet& data = reader.GetFile().GetDataSet();

  Slice slice;
  slice.file = file;
  slice.series_uid = text_of(data, 0x0020, 0x000e);
  slice.series_description = text_of(data, 0x0008, 0x103e);
  slice.modality = text_of(data, 0x0008, 0x0060);
  const auto position = numbers_of(data, 0x0020, 0x0032);
  const auto orientation = numbers_of(data, 0x0020, 0x0037);
  const auto pixel_spacing = numbers_of(data, 0x0028, 0x0030);
  const auto thickness = numbers_of(data, 0x0018, 0x0050);
  if (position.size() != 3 || orientation.size() != 6)
    throw IoError(folder,
                  fmt::format("slice {} lacks ImagePositionPatient or ImageOrientationPatient",
                              file.filename().string()),
                  "Export the series again as CT image storage with patient geometry");
  slice.position = {position[0], position[1], position[2]};
  slice.row_axis = glm::normalize(glm::dvec3{orientation[0], orientation[1], orientation[2]});
  slice.column_axis = glm::normalize(glm::dvec3{orientation[3], orientation[4], orientation[5]});
  // PixelSpacing is (between rows, between columns): j spacing first.
  if (pixel_spacing.size() == 2) {
    slice.row_spacing_mm = pixel_spacing[0];
    slice.column_spacing_mm = pixel_spacing[1];
  }
  if (thickness.size() == 1) slice.thickness_mm = thickness[0];

  const unsigned int* dims = image.GetDimensions();
  slice.columns = static_cast<int>(dims[0]);
  slice.rows = static_cast<int>(dims[1]);
  const gdcm::PixelFormat& format = image.GetPixelFormat();
  if (format.GetSamplesPerPixel() != 1 || (image.GetNumberOfDimensions() == 3 && dims[2] != 1))
    throw IoError(folder,
                  fmt::format("slice {} is not one greyscale frame", file.filename().string()),
                  "Give a CT series of single-frame greyscale slices");
  std::vector<char> buffer(image.GetBufferLength());
  if (!image.GetBuffer(buffer.data()))
    throw IoError(folder,
                  fmt::format("GDCM could not decode the pixels of {}", file.filename().string()),
                  "Convert the series to an uncompressed transfer syntax, e.g. `gdcmconv --raw`");
  const auto slope_value = numbers_of(data, 0x0028, 0x1053);
  const auto intercept_value = numbers_of(data, 0x0028, 0x1052);
  const double slope = slope_value.size() == 1 ? slope_value[0] : 1.0;
  const double intercept = intercept_value.size() == 1 ? intercept_value[0] : 0.0;
  slice.hu.resize(static_cast<std::size_t>(slice.columns) * slice.rows);
  if (buffer.size() < slice.hu.size() * format.GetPixelSize())
    throw IoError(
        folder,
        fmt::format("slice {} has fewer pixels than Rows × Columns", file.filename().string()),
        "Export the series again");
  switch (format.GetScalarType()) {
    case gdcm::PixelFormat::UINT8:
      rescale<std::uint8_t>(buffer, slope, intercept, slice.hu);
      break;
    case gdcm::PixelFormat::INT8:
      rescale<std::int8_t>(buffer, slope, intercept, slice.hu);
      break;
    case gdcm::PixelFormat::UINT16:
      rescale<std::uint16_t>(buffer, slope, intercept, slice.hu);
      break;
    case gdcm::PixelFormat::INT16:
      rescale<std::int16_t>(buffer, slope, intercept, slice.hu);
      break;
    case gdcm::PixelFormat::UINT32:
      rescale<std::uint32_t>(buffer, slope, intercept, slice.hu);
      break;
    case gdcm::PixelFormat::INT32:
      rescale<std::int32_t>(buffer, slope, intercept, slice.hu);
      break;
    default:
      throw IoError(folder,
                    fmt::format("slice {} stores pixels as {}", file.filename().string(),
                                format.GetScalarTypeAsString()),
                    "Give a CT series with 8-, 16- or 32-bit integer pixels");
  }
  return slice;
}

void require_one_series(const std::vector<Slice>& slices, const fs::path& folder) {
  std::map<std::string, std::pair<std::size_t, const Slice*>> series;
  for (const Slice& slice : slices) {
    auto& [count, first] = series[slice.series_uid];
    if (count++ == 0) first = &slice;
  }
  if (series.size() == 1) return;
  // At most 10 series, each with at most 64 bytes of its texts: a message, not a dump.
  std::string list;
  std::size_t listed = 0;
  for (const auto& [uid, entry] : series) {
    if (++listed > 10) {
      list += fmt::format("\n  … and {} more", series.size() - 10);
      break;
    }
    list += fmt::format("\n  {} ({} slices, {}{}{})",
                        uid.empty() ? "(no SeriesInstanceUID)" : excerpt(uid, 64), entry.first,
                        excerpt(entry.second->modality, 16),
                        entry.second->series_description.empty() ? "" : ", ",
                        excerpt(entry.second->series_description, 64));
  }
  throw IoError(folder, fmt::format("it holds {} series", series.size()),
                "Put each series in a folder of its own and import the CT's folder:" + list);
}

void require_same_frames(const std::vector<Slice>& slices, const fs::path& folder) {
  const Slice& first = slices.front();
  for (const Slice& slice : slices) {
    const auto name = [](const Slice& s) { return s.file.filename().string(); };
    if (slice.modality != "CT")
      throw IoError(folder,
                    fmt::format("slice {} has modality {}, not CT", name(slice),
                                slice.modality.empty() ? "(none)" : excerpt(slice.modality, 16)),
                    "Tidal imports CT series only (values in HU): give the folder of a CT");
    if (slice.columns != first.columns || slice.rows != first.rows)
      throw IoError(folder,
                    fmt::format("slice {} is {}×{} pixels but {} is {}×{}", name(slice),
                                slice.columns, slice.rows, name(first), first.columns, first.rows),
                    "Every slice of a CT has the same size: remove the odd slices (a scout or "
                    "another reconstruction)");
    if (glm::distance(slice.row_axis, first.row_axis) > 1e-4 ||
        glm::distance(slice.column_axis, first.column_axis) > 1e-4)
      throw IoError(
          folder, fmt::format("slice {} is oriented differently from {}", name(slice), name(first)),
          "Remove the slices that are not part of the axial stack (e.g. a scout)");
    if (std::abs(slice.row_spacing_mm - first.row_spacing_mm) > 1e-4 * first.row_spacing_mm ||
        std::abs(slice.column_spacing_mm - first.column_spacing_mm) >
            1e-4 * first.column_spacing_mm)
      throw IoError(folder,
                    fmt::format("slice {} has pixel spacing {}×{} mm but {} has {}×{} mm",
                                name(slice), slice.column_spacing_mm, slice.row_spacing_mm,
                                name(first), first.column_spacing_mm, first.row_spacing_mm),
                    "Every slice of a CT has the same pixel spacing: remove the odd slices");
  }
}

// Sorted slices: neighbours must be equally far apart, or a slice is missing. The k spacing
// is the mean step, which rounding in ImagePositionPatient affects least.
double slice_spacing_mm(const std::vector<Slice>& slices, const glm::dvec3& normal,
                        const fs::path& folder) {
  if (slices.size() == 1) return slices.front().thickness_mm > 0 ? slices.front().thickness_mm : 1;
  std::vector<double> steps;
  for (std::size_t n = 1; n < slices.size(); ++n) {
    steps.push_back(slices[n].along_normal_mm - slices[n - 1].along_normal_mm);
    if (steps.back() < 1e-3)
      throw IoError(folder,
                    fmt::format("slices {} and {} lie at the same position ({:.3f} mm along the "
                                "normal)",
                                slices[n - 1].file.filename().string(),
                                slices[n].file.filename().string(), slices[n].along_normal_mm),
                    "The folder holds more than one acquisition or a duplicate: keep one");
  }
  std::vector<double> sorted = steps;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double typical = sorted[sorted.size() / 2];
  for (std::size_t n = 0; n < steps.size(); ++n) {
    if (std::abs(steps[n] - typical) <= 0.01 * typical + 1e-3) continue;
    const long missing = std::lround(steps[n] / typical) - 1;
    throw IoError(folder,
                  fmt::format("slices are unevenly spaced: {} and {} are {:.3f} mm apart where "
                              "the others are {:.3f} mm{}",
                              slices[n].file.filename().string(),
                              slices[n + 1].file.filename().string(), steps[n], typical,
                              missing > 0 ? fmt::format(" ({} slice(s) missing)", missing) : ""),
                  "Export the complete series again; Tidal does not fill gaps");
  }
  const std::size_t last = slices.size() - 1;
  // Positions must advance along the normal; a sideways drift is a tilted gantry.
  const glm::dvec3 travel = slices[last].position - slices[0].position;
  const glm::dvec3 sideways = travel - normal * glm::dot(travel, normal);
  if (glm::length(sideways) > 0.01 * glm::length(travel) + 1e-3)
    throw IoError(folder,
                  fmt::format("the slices shift sideways by {:.2f} mm over the series (a tilted "
                              "gantry)",
                              glm::length(sideways)),
                  "Resample the series to an untilted grid before importing it");
  return (slices[last].along_normal_mm - slices[0].along_normal_mm) / static_cast<double>(last);
}

}  // namespace

DicomSeries read_dicom_series(const fs::path& folder,
                              const std::function<void(std::size_t, std::size_t)>& progress) {
  static std::once_flag quiet;  // GDCM would complain on stderr about every non-DICOM file
  std::call_once(quiet, [] {
    gdcm::Trace::WarningOff();
    gdcm::Trace::ErrorOff();
    gdcm::Trace::DebugOff();
  });
  if (!fs::is_directory(folder))
    throw IoError(folder, "it is not a folder", "Give the folder that holds the CT's DICOM files");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(folder))
    if (entry.is_regular_file()) files.push_back(entry.path());
  std::sort(files.begin(), files.end());

  DicomSeries result;
  std::vector<Slice> slices;
  for (std::size_t n = 0; n < files.size(); ++n) {
    if (auto slice = read_slice(files[n], folder))
      slices.push_back(std::move(*slice));
    else
      ++result.skipped_files;
    if (progress) progress(n + 1, files.size());
  }
  if (slices.empty())
    throw IoError(folder,
                  fmt::format("it holds no DICOM images ({} files looked at)", files.size()),
                  "Give the folder that holds the CT's DICOM files (subfolders are not searched)");
  require_one_series(slices, folder);
  require_same_frames(slices, folder);

  const Slice& first = slices.front();
  const glm::dvec3 normal = glm::normalize(glm::cross(first.row_axis, first.column_axis));
  for (Slice& slice : slices) slice.along_normal_mm = glm::dot(slice.position, normal);
  std::sort(slices.begin(), slices.end(),
            [](const Slice& a, const Slice& b) { return a.along_normal_mm < b.along_normal_mm; });

  Geometry g;
  g.size = {first.columns, first.rows, static_cast<int>(slices.size())};
  g.spacing_mm = {first.column_spacing_mm, first.row_spacing_mm,
                  slice_spacing_mm(slices, normal, folder)};
  g.origin_mm = slices.front().position;
  g.direction = glm::dmat3(first.row_axis, first.column_axis, normal);
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(folder, "its slices give an unusable geometry: " + problem,
                  "Check ImageOrientationPatient and PixelSpacing of the series");

  result.ct = allocate_volume<float>(folder, g);
  const std::size_t per_slice = static_cast<std::size_t>(first.columns) * first.rows;
  for (std::size_t k = 0; k < slices.size(); ++k)
    std::copy(slices[k].hu.begin(), slices[k].hu.end(),
              result.ct.voxels.begin() + static_cast<std::ptrdiff_t>(k * per_slice));
  result.series_instance_uid = first.series_uid;
  result.series_description = first.series_description;
  return result;
}

}  // namespace tidal::volume
