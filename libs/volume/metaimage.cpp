#include "volume/metaimage.hpp"

#include <fmt/format.h>
#include <zlib.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "volume/atomic_file.hpp"
#include "volume/reading.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;

const std::string kRewrite = "The file is damaged or was not written completely: write it again";

enum class ElementType {
  UChar,
  Char,
  Short,
  UShort,
  Int,
  UInt,
  LongLong,
  ULongLong,
  Float,
  Double
};

struct ElementInfo {
  std::string_view name;
  ElementType type;
  int bytes;
};

// MET_LONG is 4 bytes in MetaIO, whatever the platform's long.
constexpr ElementInfo kElementTypes[] = {
    {"MET_UCHAR", ElementType::UChar, 1},
    {"MET_CHAR", ElementType::Char, 1},
    {"MET_SHORT", ElementType::Short, 2},
    {"MET_USHORT", ElementType::UShort, 2},
    {"MET_INT", ElementType::Int, 4},
    {"MET_UINT", ElementType::UInt, 4},
    {"MET_LONG", ElementType::Int, 4},
    {"MET_ULONG", ElementType::UInt, 4},
    {"MET_LONG_LONG", ElementType::LongLong, 8},
    {"MET_ULONG_LONG", ElementType::ULongLong, 8},
    {"MET_FLOAT", ElementType::Float, 4},
    {"MET_DOUBLE", ElementType::Double, 8},
};

// A parsed header with its voxel bytes, swapped to this machine's order.
struct MetaFile {
  Geometry geometry;
  ElementInfo element{};
  int channels = 1;
  Bytes bytes;
  std::size_t size = 0;  // voxel count × channels × element bytes
};

std::string_view trim(std::string_view text) {
  const auto first = text.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = text.find_last_not_of(" \t\r");
  return text.substr(first, last - first + 1);
}

// One "Key = Value" line, remembered with its line number for messages.
struct Entry {
  std::string value;
  int line = 0;
};

// A header's lines by key, read as numbers or flags; every error names the line and the key
// and quotes at most a few dozen bytes of the file.
class Header {
 public:
  Header(fs::path path, std::map<std::string, Entry> entries)
      : path_(std::move(path)), entries_(std::move(entries)) {}

  const fs::path& path() const { return path_; }
  const Entry* find(const std::string& key) const {
    const auto it = entries_.find(key);
    return it == entries_.end() ? nullptr : &it->second;
  }
  const Entry& require(const std::string& key) const {
    if (const Entry* entry = find(key)) return *entry;
    throw IoError(path_, fmt::format("its header has no {}", key),
                  "Add it, or write the file again with ITK or Tidal");
  }
  // Exactly `count` numbers; floating-point ones must be finite.
  template <typename Number>
  std::vector<Number> numbers(const std::string& key, std::size_t count) const {
    const Entry& entry = require(key);
    std::vector<Number> values;
    const char* at = entry.value.data();
    const char* end = at + entry.value.size();
    while (at < end) {
      while (at < end && (*at == ' ' || *at == '\t')) ++at;
      if (at == end) break;
      Number value{};
      const auto [next, error] = std::from_chars(at, end, value);
      if (error != std::errc{}) break;
      values.push_back(value);
      at = next;
    }
    if (values.size() != count || at < end)
      throw IoError(path_,
                    fmt::format("line {}: {} = {} should be {} numbers", entry.line, excerpt(key),
                                excerpt(entry.value), count),
                    kRewrite);
    if constexpr (std::is_floating_point_v<Number>)
      for (const Number value : values)
        if (!std::isfinite(value))
          throw IoError(path_,
                        fmt::format("line {}: {} = {} holds {}, not a finite number", entry.line,
                                    key, excerpt(entry.value), value),
                        kRewrite);
    return values;
  }
  bool flag(const std::string& key, bool otherwise) const {
    const Entry* entry = find(key);
    if (!entry) return otherwise;
    if (entry->value == "True" || entry->value == "true" || entry->value == "1") return true;
    if (entry->value == "False" || entry->value == "false" || entry->value == "0") return false;
    throw IoError(path_,
                  fmt::format("line {}: {} = {} should be True or False", entry->line, key,
                              excerpt(entry->value)),
                  kRewrite);
  }
  // The first key of `keys` that is present (MetaIO accepts synonyms for some).
  std::string first_of(std::initializer_list<const char*> keys) const {
    for (const char* key : keys)
      if (find(key)) return key;
    return *keys.begin();
  }

 private:
  fs::path path_;
  std::map<std::string, Entry> entries_;
};

// The "Key = Value" lines up to ElementDataFile, which ends the header; `data_start` is where
// a .mha's voxels begin, right after that line.
Header parse_header(const fs::path& path, const std::string& content, std::size_t& data_start) {
  std::map<std::string, Entry> entries;
  std::size_t at = 0;
  int line_number = 0;
  bool data_file_seen = false;
  while (at < content.size() && !data_file_seen) {
    const std::size_t newline = content.find('\n', at);
    const std::size_t end = newline == std::string::npos ? content.size() : newline;
    const std::string_view line(content.data() + at, end - at);
    at = newline == std::string::npos ? content.size() : newline + 1;
    ++line_number;
    if (trim(line).empty()) continue;
    const std::size_t equals = line.find('=');
    if (equals == std::string_view::npos)
      throw IoError(path,
                    fmt::format("line {} is not \"Key = Value\" (ElementDataFile, which "
                                "ends the header, is missing or comes too late)",
                                line_number),
                    "Give a MetaImage file (.mha or .mhd)");
    const std::string key(trim(line.substr(0, equals)));
    entries[key] = {std::string(trim(line.substr(equals + 1))), line_number};
    data_file_seen = key == "ElementDataFile";
  }
  if (!data_file_seen)
    throw IoError(path, "its header has no ElementDataFile",
                  "Give a MetaImage file (.mha or .mhd)");
  data_start = at;
  return Header(path, std::move(entries));
}

// NDims, DimSize, ElementSpacing, Offset and TransformMatrix (or their synonyms).
Geometry read_geometry(const Header& header) {
  const fs::path& path = header.path();
  if (const Entry* type = header.find("ObjectType"); type && type->value != "Image")
    throw IoError(
        path, fmt::format("line {}: ObjectType is {}, not Image", type->line, excerpt(type->value)),
        "Give a MetaImage image");
  const int dimensions = header.numbers<int>("NDims", 1)[0];
  if (dimensions != 3 && dimensions != 2)
    throw IoError(path,
                  fmt::format("line {}: NDims = {}; Tidal reads 2-D and 3-D images",
                              header.require("NDims").line, dimensions),
                  "Split it into 3-D files");
  const auto axes = static_cast<std::size_t>(dimensions);
  Geometry g;
  const auto size = header.numbers<int>("DimSize", axes);
  for (std::size_t a = 0; a < axes; ++a) {
    if (size[a] <= 0)
      throw IoError(path,
                    fmt::format("line {}: DimSize has {} voxels along axis {}",
                                header.require("DimSize").line, size[a], a),
                    "Every axis needs at least one voxel: write the file again");
    g.size[a] = size[a];
  }
  g.size.z = dimensions == 3 ? size[2] : 1;
  if (header.find("ElementSpacing")) {
    const auto spacing = header.numbers<double>("ElementSpacing", axes);
    for (std::size_t a = 0; a < axes; ++a) g.spacing_mm[a] = spacing[a];
  }
  const std::string offset_key = header.first_of({"Offset", "Position", "Origin"});
  if (header.find(offset_key)) {
    const auto origin = header.numbers<double>(offset_key, axes);
    for (std::size_t a = 0; a < axes; ++a) g.origin_mm[a] = origin[a];
  }
  const std::string matrix_key = header.first_of({"TransformMatrix", "Rotation", "Orientation"});
  if (header.find(matrix_key)) {
    const auto matrix = header.numbers<double>(matrix_key, axes * axes);
    for (std::size_t a = 0; a < axes; ++a)
      for (std::size_t b = 0; b < axes; ++b) g.direction[a][b] = matrix[a * axes + b];
  }
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(path, "its geometry is unusable: " + problem, kRewrite);
  return g;
}

// ElementType and ElementNumberOfChannels, and the bytes they promise on the geometry.
void read_element(const Header& header, MetaFile& file) {
  const fs::path& path = header.path();
  const Entry& type = header.require("ElementType");
  for (const ElementInfo& info : kElementTypes)
    if (type.value == info.name) file.element = info;
  if (file.element.bytes == 0)
    throw IoError(
        path,
        fmt::format("line {}: ElementType {} is not supported", type.line, excerpt(type.value)),
        "Store the voxels as MET_UCHAR … MET_DOUBLE");
  if (header.find("ElementNumberOfChannels"))
    file.channels = header.numbers<int>("ElementNumberOfChannels", 1)[0];
  if (file.channels < 1 || file.channels > 4096)
    throw IoError(path,
                  fmt::format("line {}: ElementNumberOfChannels is {}",
                              header.require("ElementNumberOfChannels").line, file.channels),
                  kRewrite);
  // Checked before any multiplication can overflow; no volume is this big.
  constexpr double kMostBytes = double(std::uint64_t{1} << 42);
  const Geometry& g = file.geometry;
  if (double(g.size.x) * g.size.y * g.size.z * file.channels * file.element.bytes > kMostBytes)
    throw IoError(path,
                  fmt::format("DimSize {}×{}×{} of {} promises more than {} bytes", g.size.x,
                              g.size.y, g.size.z, file.element.name, kMostBytes),
                  kRewrite);
}

// Where the voxel bytes are: after the header of a .mha, or in the data file a .mhd names
// (read into `external`, past its HeaderSize). `data_path` becomes the file that holds them.
std::string_view locate_voxels(const Header& header, std::string_view content, std::size_t expected,
                               std::string& external, fs::path& data_path) {
  const Entry& data_file = header.require("ElementDataFile");
  data_path = header.path();
  if (data_file.value == "LOCAL") return content;
  if (data_file.value == "LIST" || data_file.value.find('%') != std::string::npos)
    throw IoError(header.path(),
                  fmt::format("line {}: ElementDataFile = {} (one file per slice) is not "
                              "supported",
                              data_file.line, excerpt(data_file.value)),
                  "Convert it to a single .mha, e.g. with `plastimatch convert`");
  data_path = header.path().parent_path() / data_file.value;
  external = read_file(data_path);
  std::string_view data = external;
  // HeaderSize skips a foreign header in the raw file; -1 means "the voxels end the file".
  if (header.find("HeaderSize")) {
    const long skip = header.numbers<long>("HeaderSize", 1)[0];
    const std::size_t start = skip >= 0 ? static_cast<std::size_t>(skip)
                                        : (data.size() >= expected ? data.size() - expected : 0);
    data = data.substr(std::min(start, data.size()));
  }
  return data;
}

void swap_bytes(unsigned char* bytes, std::size_t size, int width) {
  for (std::size_t at = 0; at + width <= size; at += width)
    std::reverse(bytes + at, bytes + at + width);
}

// The voxel bytes `file` promises, inflated if compressed, in this machine's byte order.
void read_voxels(const Header& header, std::string_view data, const fs::path& data_path,
                 MetaFile& file) {
  const Geometry& g = file.geometry;
  const std::size_t expected = g.voxel_count() * static_cast<std::size_t>(file.channels) *
                               static_cast<std::size_t>(file.element.bytes);
  if (header.flag("CompressedData", false)) {
    if (header.find("CompressedDataSize")) {
      const auto stored = header.numbers<std::size_t>("CompressedDataSize", 1)[0];
      if (stored > data.size())
        throw IoError(data_path,
                      fmt::format("it holds {} compressed bytes; the header (line {}) says {}",
                                  data.size(), header.require("CompressedDataSize").line, stored),
                      kRewrite);
      data = data.substr(0, stored);
    }
    require_inflatable(data_path, data.size(), expected);
    file.bytes = allocate_bytes(data_path, expected);
    inflate_exactly(data_path, data, 0, file.bytes.get(), expected);
  } else {
    if (data.size() < expected)
      throw IoError(data_path,
                    fmt::format("its voxels end early: {} bytes where {} ({} of {}, {} channel(s) "
                                "of {}) are needed",
                                data.size(), expected, g.describe(), file.element.name,
                                file.channels, file.element.bytes),
                    kRewrite);
    file.bytes = allocate_bytes(data_path, expected);
    std::memcpy(file.bytes.get(), data.data(), expected);
  }
  file.size = expected;
  const bool big_endian =
      header.flag(header.first_of({"BinaryDataByteOrderMSB", "ElementByteOrderMSB"}), false);
  if (big_endian && file.element.bytes > 1)
    swap_bytes(file.bytes.get(), file.size, file.element.bytes);
}

MetaFile read_meta(const fs::path& path) {
  const std::string content = read_file(path);
  std::size_t data_start = 0;
  const Header header = parse_header(path, content, data_start);
  MetaFile file;
  file.geometry = read_geometry(header);
  read_element(header, file);
  if (!header.flag("BinaryData", true))
    throw IoError(path, "its voxels are stored as text (BinaryData = False)",
                  "Write it with binary data");
  const std::size_t expected =
      file.geometry.voxel_count() * std::size_t(file.channels) * std::size_t(file.element.bytes);
  std::string external;
  fs::path data_path;
  const std::string_view data = locate_voxels(header, std::string_view(content).substr(data_start),
                                              expected, external, data_path);
  read_voxels(header, data, data_path, file);
  return file;
}

template <typename Visit>
void visit_values(const MetaFile& file, Visit&& visit) {
  const unsigned char* bytes = file.bytes.get();
  switch (file.element.type) {
    case ElementType::UChar:
      return visit(reinterpret_cast<const std::uint8_t*>(bytes));
    case ElementType::Char:
      return visit(reinterpret_cast<const std::int8_t*>(bytes));
    case ElementType::Short:
      return visit(reinterpret_cast<const std::int16_t*>(bytes));
    case ElementType::UShort:
      return visit(reinterpret_cast<const std::uint16_t*>(bytes));
    case ElementType::Int:
      return visit(reinterpret_cast<const std::int32_t*>(bytes));
    case ElementType::UInt:
      return visit(reinterpret_cast<const std::uint32_t*>(bytes));
    case ElementType::LongLong:
      return visit(reinterpret_cast<const std::int64_t*>(bytes));
    case ElementType::ULongLong:
      return visit(reinterpret_cast<const std::uint64_t*>(bytes));
    case ElementType::Float:
      return visit(reinterpret_cast<const float*>(bytes));
    case ElementType::Double:
      return visit(reinterpret_cast<const double*>(bytes));
  }
}

void require_channels(const MetaFile& file, int channels, const fs::path& path) {
  if (file.channels == channels) return;
  throw IoError(
      path,
      fmt::format("it has {} channel(s) per voxel where {} are expected", file.channels, channels),
      channels == 1 ? "Give a scalar image (a field is read as a field)"
                    : "Give a displacement field (ElementNumberOfChannels = 3)");
}

// ITK's letters: each axis is named by the side it starts from (identity LPS is "RAI").
std::string anatomical_orientation(const glm::dmat3& direction) {
  std::string letters;
  for (int a = 0; a < 3; ++a) {
    int dominant = 0;
    for (int r = 1; r < 3; ++r)
      if (std::abs(direction[a][r]) > std::abs(direction[a][dominant])) dominant = r;
    constexpr char kStartsFrom[3][2] = {{'L', 'R'}, {'P', 'A'}, {'S', 'I'}};
    letters += kStartsFrom[dominant][direction[a][dominant] > 0 ? 1 : 0];
  }
  return letters;
}

void write_meta(const fs::path& path, const Geometry& g, std::string_view element_type,
                int channels, const void* values, std::size_t byte_count, bool compress) {
  const std::string name = path.filename().string();
  const bool local = name.ends_with(".mha");
  if (!local && !name.ends_with(".mhd"))
    throw IoError(path, "a MetaImage file name must end in .mha or .mhd", "Rename the output");
  const fs::path folder = path.parent_path();
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(path, "the volume to write has an unusable geometry: " + problem,
                  "Fix the volume's geometry before writing it");

  std::vector<unsigned char> packed;
  const auto* data = static_cast<const unsigned char*>(values);
  std::size_t data_size = byte_count;
  if (compress) {
    uLongf packed_size = compressBound(static_cast<uLong>(byte_count));
    packed.resize(packed_size);
    // Fastest level: float voxels barely compress further, and fields are large.
    if (compress2(packed.data(), &packed_size, data, static_cast<uLong>(byte_count),
                  Z_BEST_SPEED) != Z_OK)
      throw IoError(path, "zlib could not compress the voxels", "Free memory and try again");
    packed.resize(packed_size);
    data = packed.data();
    data_size = packed.size();
  }

  const std::string data_name =
      local ? "LOCAL" : path.stem().string() + (compress ? ".zraw" : ".raw");
  const glm::dmat3& d = g.direction;
  std::string header = "ObjectType = Image\nNDims = 3\nBinaryData = True\n";
  header += "BinaryDataByteOrderMSB = False\n";
  header += fmt::format("CompressedData = {}\n", compress ? "True" : "False");
  if (compress) header += fmt::format("CompressedDataSize = {}\n", data_size);
  header += fmt::format("TransformMatrix = {} {} {} {} {} {} {} {} {}\n", d[0][0], d[0][1], d[0][2],
                        d[1][0], d[1][1], d[1][2], d[2][0], d[2][1], d[2][2]);
  header += fmt::format("Offset = {} {} {}\n", g.origin_mm.x, g.origin_mm.y, g.origin_mm.z);
  header += "CenterOfRotation = 0 0 0\n";
  header += fmt::format("AnatomicalOrientation = {}\n", anatomical_orientation(d));
  header +=
      fmt::format("ElementSpacing = {} {} {}\n", g.spacing_mm.x, g.spacing_mm.y, g.spacing_mm.z);
  header += fmt::format("DimSize = {} {} {}\n", g.size.x, g.size.y, g.size.z);
  if (channels > 1) header += fmt::format("ElementNumberOfChannels = {}\n", channels);
  header += fmt::format("ElementType = {}\n", element_type);
  header += fmt::format("ElementDataFile = {}\n", data_name);

  // A .mhd's two files are both written completely before either replaces what was there.
  AtomicFile header_file(path);
  header_file.write(header);
  if (local) {
    header_file.write(data, data_size);
    header_file.commit();
    return;
  }
  AtomicFile data_file(folder / data_name);
  data_file.write(data, data_size);
  data_file.commit();
  header_file.commit();
}

void require_voxel_count(const fs::path& path, const Geometry& g, std::size_t count) {
  if (count != g.voxel_count())
    throw IoError(path,
                  fmt::format("the volume to write has {} values for {}", count, g.describe()),
                  "Give it one value per voxel of its geometry");
}

}  // namespace

Image read_metaimage_image(const fs::path& path) {
  const MetaFile file = read_meta(path);
  require_channels(file, 1, path);
  Image image = allocate_volume<float>(path, file.geometry);
  visit_values(file, [&](const auto* values) {
    for (std::size_t n = 0; n < image.voxels.size(); ++n)
      image.voxels[n] = static_cast<float>(values[n]);
  });
  const glm::ivec3 size = image.geometry.size;
  for (std::size_t n = 0; n < image.voxels.size(); ++n) {
    if (std::isfinite(image.voxels[n])) continue;
    throw IoError(path,
                  fmt::format("voxel ({}, {}, {}) is {}", n % size.x, n / size.x % size.y,
                              n / (std::size_t(size.x) * size.y), image.voxels[n]),
                  "Fix the image where it was made (NaN or infinite CT values cannot be shown or "
                  "registered)");
  }
  return image;
}

Labels read_metaimage_labels(const fs::path& path) {
  const MetaFile file = read_meta(path);
  require_channels(file, 1, path);
  const ElementType type = file.element.type;
  if (type != ElementType::UChar && type != ElementType::Char && type != ElementType::Short &&
      type != ElementType::UShort && type != ElementType::Int)
    throw IoError(path,
                  fmt::format("its labels are stored as {}; label maps must be MET_UCHAR, "
                              "MET_CHAR, MET_SHORT, MET_USHORT or MET_INT",
                              file.element.name),
                  "Convert it, e.g. `plastimatch convert --input IN --output OUT.mha "
                  "--output-type short`");
  Labels labels = allocate_volume<std::int32_t>(path, file.geometry);
  visit_values(file, [&](const auto* values) {
    for (std::size_t n = 0; n < labels.voxels.size(); ++n)
      labels.voxels[n] = static_cast<std::int32_t>(values[n]);
  });
  return labels;
}

DisplacementField read_metaimage_field(const fs::path& path) {
  const MetaFile file = read_meta(path);
  require_channels(file, 3, path);
  if (file.element.type != ElementType::Float && file.element.type != ElementType::Double)
    throw IoError(path,
                  fmt::format("its vectors are stored as {}; fields must be MET_FLOAT or "
                              "MET_DOUBLE",
                              file.element.name),
                  "Write the field as float");
  DisplacementField field = allocate_volume<glm::vec3>(path, file.geometry);
  visit_values(file, [&](const auto* values) {
    for (std::size_t n = 0; n < field.voxels.size(); ++n)
      for (int c = 0; c < 3; ++c) field.voxels[n][c] = static_cast<float>(values[3 * n + c]);
  });
  const glm::ivec3 size = field.geometry.size;
  for (std::size_t n = 0; n < field.voxels.size(); ++n) {
    const glm::vec3& u = field.voxels[n];
    if (std::isfinite(u.x) && std::isfinite(u.y) && std::isfinite(u.z)) continue;
    throw IoError(path,
                  fmt::format("the vector at voxel ({}, {}, {}) is not finite", n % size.x,
                              n / size.x % size.y, n / (std::size_t(size.x) * size.y)),
                  "Fix the field where it was made");
  }
  return field;
}

void write_metaimage_image(const fs::path& path, const Image& image, bool compress) {
  require_voxel_count(path, image.geometry, image.voxels.size());
  write_meta(path, image.geometry, "MET_FLOAT", 1, image.voxels.data(),
             image.voxels.size() * sizeof(float), compress);
}

void write_metaimage_labels(const fs::path& path, const Labels& labels, bool compress) {
  require_voxel_count(path, labels.geometry, labels.voxels.size());
  bool fits_short = true;
  for (std::int32_t id : labels.voxels)
    fits_short = fits_short && id >= std::numeric_limits<std::int16_t>::min() &&
                 id <= std::numeric_limits<std::int16_t>::max();
  if (!fits_short) {
    write_meta(path, labels.geometry, "MET_INT", 1, labels.voxels.data(),
               labels.voxels.size() * sizeof(std::int32_t), compress);
    return;
  }
  const std::vector<std::int16_t> narrow(labels.voxels.begin(), labels.voxels.end());
  write_meta(path, labels.geometry, "MET_SHORT", 1, narrow.data(),
             narrow.size() * sizeof(std::int16_t), compress);
}

void write_metaimage_field(const fs::path& path, const DisplacementField& field, bool compress) {
  require_voxel_count(path, field.geometry, field.voxels.size());
  static_assert(sizeof(glm::vec3) == 3 * sizeof(float), "vectors are stored packed");
  write_meta(path, field.geometry, "MET_FLOAT", 3, field.voxels.data(),
             field.voxels.size() * sizeof(glm::vec3), compress);
}

}  // namespace tidal::volume
