// The only file that includes OpenVDB: each translation unit that does takes ~14 s to compile.
#include "volume/patient.hpp"

#include <fmt/format.h>
#include <log4cplus/consoleappender.h>
#include <log4cplus/logger.h>
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <exception>
#include <mutex>
#include <sstream>
#include <string>

#include "volume/atomic_file.hpp"
#include "volume/reading.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;
namespace vdb = openvdb;

constexpr float kCtBackground = -1000.0f;  // air, where a viewer looks outside the grid

void initialize_openvdb() {
  static std::once_flag once;
  std::call_once(once, [] {
    vdb::initialize();
    // OpenVDB logs its warnings to stdout, which carries results (`tidal model info --json`).
    log4cplus::Logger log = log4cplus::Logger::getInstance(LOG4CPLUS_TEXT("openvdb"));
    log.removeAllAppenders();
    log.addAppender(
        log4cplus::SharedAppenderPtr(new log4cplus::ConsoleAppender(/*logToStdErr=*/true)));
  });
}

vdb::Coord coord(int i, int j, int k) {
  return vdb::Coord(i, j, k);
}

// OpenVDB maps row vectors: world = (i, j, k, 1) · M, so rows hold the scaled axes and the
// origin.
vdb::math::Transform::Ptr transform_of(const Geometry& g) {
  vdb::math::Mat4d m = vdb::math::Mat4d::identity();
  for (int a = 0; a < 3; ++a) {
    for (int r = 0; r < 3; ++r) m(a, r) = g.direction[a][r] * g.spacing_mm[a];
    m(3, a) = g.origin_mm[a];
  }
  return vdb::math::Transform::createLinearTransform(m);
}

template <typename GridType, typename Value, typename Convert>
typename GridType::Ptr dense_grid(const Volume<Value>& volume, const char* name,
                                  const typename GridType::ValueType& background, Convert convert) {
  auto grid = GridType::create(background);
  grid->setName(name);
  grid->setTransform(transform_of(volume.geometry));
  auto accessor = grid->getAccessor();
  const glm::ivec3 size = volume.geometry.size;
  // Every voxel is set, background values too, so that reading gives back the same bits.
  for (int k = 0; k < size.z; ++k)
    for (int j = 0; j < size.y; ++j)
      for (int i = 0; i < size.x; ++i)
        accessor.setValue(coord(i, j, k), convert(volume.at(i, j, k)));
  return grid;
}

vdb::Vec3fGrid::Ptr coefficient_grid(const DisplacementField& field, const char* name) {
  auto grid = dense_grid<vdb::Vec3fGrid>(
      field, name, vdb::Vec3f(0.0f), [](const glm::vec3& u) { return vdb::Vec3f(u.x, u.y, u.z); });
  // Displacement-like: world-space vectors that a transform rotates but does not translate.
  grid->setVectorType(vdb::VEC_CONTRAVARIANT_RELATIVE);
  grid->setIsInWorldSpace(true);
  return grid;
}

template <typename Value>
void require_grid(const fs::path& path, const Volume<Value>& volume, const Geometry& ct,
                  const char* name) {
  if (volume.voxels.size() != volume.geometry.voxel_count())
    throw IoError(path,
                  fmt::format("{} has {} values for {}", name, volume.voxels.size(),
                              volume.geometry.describe()),
                  "Give it one value per voxel of its geometry");
  if (!volume.geometry.same_grid(ct, 0.0))
    throw IoError(path,
                  fmt::format("{} ({}) is not on the CT's grid ({})", name,
                              volume.geometry.describe(), ct.describe()),
                  "Resample it onto the CT's grid first");
}

class MetadataReader {
 public:
  MetadataReader(const fs::path& path, const vdb::MetaMap& meta) : path_(path), meta_(meta) {}
  template <typename MetadataType>
  auto get(const std::string& key) const {
    const auto value = meta_.getMetadata<MetadataType>(key);
    if (!value)
      throw IoError(path_,
                    fmt::format("its metadata lacks {} (or it is not a {})", key,
                                MetadataType::staticTypeName()),
                    "It is not a Tidal patient package: write one with `tidal model fit`");
    return value->value();
  }

 private:
  fs::path path_;
  const vdb::MetaMap& meta_;
};

template <typename GridType>
typename GridType::Ptr find_grid(const vdb::GridPtrVec& grids, const fs::path& path,
                                 const char* name) {
  const vdb::GridBase::Ptr found = vdb::findGridByName(grids, name);
  if (!found)
    throw IoError(path, fmt::format("it has no grid named \"{}\"", name),
                  "It is not a complete Tidal patient package: write it again");
  auto grid = vdb::gridPtrCast<GridType>(found);
  if (!grid)
    throw IoError(path, fmt::format("its grid \"{}\" is not a {}", name, GridType::gridType()),
                  "It is not a Tidal patient package: write it again");
  return grid;
}

template <typename GridType, typename Value, typename Convert>
Volume<Value> volume_of(const fs::path& path, const GridType& grid, const Geometry& g,
                        Convert convert) {
  Volume<Value> volume = allocate_volume<Value>(path, g);
  auto accessor = grid.getConstAccessor();
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        volume.at(i, j, k) = convert(accessor.getValue(coord(i, j, k)));
  return volume;
}

// The integrity trailer after the OpenVDB bytes (docs/files.md), little-endian:
// magic "TIDALPKG", trailer version, CRC-32 (zlib) of the bytes before it, their count.
constexpr char kTrailerMagic[8] = {'T', 'I', 'D', 'A', 'L', 'P', 'K', 'G'};
constexpr std::uint32_t kTrailerVersion = 1;
constexpr std::size_t kTrailerBytes = 24;
static_assert(std::endian::native == std::endian::little, "the trailer is written as it lies");

struct Trailer {
  char magic[8];
  std::uint32_t version;
  std::uint32_t crc32;
  std::uint64_t length;
};
static_assert(sizeof(Trailer) == kTrailerBytes);

std::uint32_t crc32_of(std::uint32_t crc, const char* bytes, std::size_t size) {
  while (size > 0) {  // zlib takes at most 4 GiB at a time
    const auto chunk = static_cast<uInt>(std::min<std::size_t>(size, 1u << 30));
    crc = static_cast<std::uint32_t>(crc32(crc, reinterpret_cast<const Bytef*>(bytes), chunk));
    bytes += chunk;
    size -= chunk;
  }
  return crc;
}

// OpenVDB's output on its way to an AtomicFile, counted into the trailer. OpenVDB's stream
// writing does not seek, so the CRC is taken as the bytes pass.
class PackageOut : public std::streambuf {
 public:
  explicit PackageOut(AtomicFile& file) : file_(file) { setp(buffer_, buffer_ + sizeof buffer_); }
  // The write error OpenVDB's stream swallowed, if there was one.
  void rethrow_write_failure() const {
    if (failure_) std::rethrow_exception(failure_);
  }
  // Writes what is buffered and the trailer.
  void finish() {
    drain();
    rethrow_write_failure();
    Trailer trailer{};
    std::copy(std::begin(kTrailerMagic), std::end(kTrailerMagic), trailer.magic);
    trailer.version = kTrailerVersion;
    trailer.crc32 = crc_;
    trailer.length = length_;
    file_.write(&trailer, sizeof trailer);
  }

 protected:
  int_type overflow(int_type c) override {
    drain();
    if (failure_) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) sputc(traits_type::to_char_type(c));
    return traits_type::not_eof(c);
  }
  int sync() override {
    drain();
    return failure_ ? -1 : 0;
  }

 private:
  void drain() {
    const std::size_t size = static_cast<std::size_t>(pptr() - pbase());
    setp(buffer_, buffer_ + sizeof buffer_);
    if (size == 0 || failure_) return;
    try {
      file_.write(buffer_, size);
    } catch (...) {
      failure_ = std::current_exception();
      return;
    }
    crc_ = crc32_of(crc_, buffer_, size);
    length_ += size;
  }

  AtomicFile& file_;
  char buffer_[1 << 16];
  std::uint32_t crc_ = 0;
  std::uint64_t length_ = 0;
  std::exception_ptr failure_;
};

// The whole file, its trailer checked; what remains are the OpenVDB bytes Tidal wrote.
std::string verified_package_bytes(const fs::path& path) {
  std::string bytes = read_file(path);
  const std::size_t size = bytes.size();

  Trailer trailer{};
  if (size >= kTrailerBytes)
    std::memcpy(&trailer, bytes.data() + size - kTrailerBytes, kTrailerBytes);
  if (size < kTrailerBytes ||
      !std::equal(std::begin(kTrailerMagic), std::end(kTrailerMagic), trailer.magic))
    throw IoError(path,
                  "it does not end in a Tidal integrity trailer: it is cut short, damaged, not a "
                  "patient package, or was written before Tidal checked packages",
                  "Write it again with `tidal model fit` or `tidal model build`");
  if (trailer.version != kTrailerVersion)
    throw IoError(path,
                  fmt::format("its integrity trailer has version {}; this Tidal reads version {}",
                              trailer.version, kTrailerVersion),
                  "Read it with the Tidal that wrote it, or upgrade this one; if neither wrote it, "
                  "the file is damaged: write it again");
  const std::uint64_t length = size - kTrailerBytes;
  if (trailer.length != length)
    throw IoError(path,
                  fmt::format("its integrity trailer counts {} bytes before it, but {} are there",
                              trailer.length, length),
                  "The file is damaged or cut short: write it again");
  if (const std::uint32_t crc = crc32_of(0, bytes.data(), length); crc != trailer.crc32)
    throw IoError(
        path,
        fmt::format("it fails its integrity check (CRC-32 {:08x}, the trailer says {:08x})", crc,
                    trailer.crc32),
        "The file is damaged: write it again with `tidal model fit` or `tidal model build`");
  bytes.resize(length);
  return bytes;
}

// The Geometry and PatientMetadata from the file metadata.
Geometry read_metadata(const fs::path& path, const vdb::MetaMap& map, PatientMetadata& m) {
  const MetadataReader meta(path, map);
  m.format_version = meta.get<vdb::Int32Metadata>("format_version");
  if (m.format_version > kPatientFormatVersion || m.format_version < 1)
    throw IoError(path,
                  fmt::format("it has format version {}; this Tidal reads versions 1 to {}",
                              m.format_version, kPatientFormatVersion),
                  "Read it with the Tidal that wrote it, or upgrade this one");
  Geometry g;
  const vdb::Vec3i size = meta.get<vdb::Vec3IMetadata>("size");
  const vdb::Vec3d spacing = meta.get<vdb::Vec3DMetadata>("spacing_mm");
  const vdb::Vec3d origin = meta.get<vdb::Vec3DMetadata>("origin_mm");
  const char* axis_keys[] = {"direction_i", "direction_j", "direction_k"};
  for (int a = 0; a < 3; ++a) {
    g.size[a] = size[a];
    g.spacing_mm[a] = spacing[a];
    g.origin_mm[a] = origin[a];
    const vdb::Vec3d axis = meta.get<vdb::Vec3DMetadata>(axis_keys[a]);
    g.direction[a] = glm::dvec3(axis[0], axis[1], axis[2]);
  }
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(path, "its geometry metadata is unusable: " + problem,
                  "The file is damaged: write it again");
  m.volume_min_ml = meta.get<vdb::DoubleMetadata>("volume_min_ml");
  m.volume_max_ml = meta.get<vdb::DoubleMetadata>("volume_max_ml");
  m.flow_min_ml_s = meta.get<vdb::DoubleMetadata>("flow_min_ml_s");
  m.flow_max_ml_s = meta.get<vdb::DoubleMetadata>("flow_max_ml_s");
  m.reference_phase = meta.get<vdb::Int32Metadata>("reference_phase");
  m.phase_count = meta.get<vdb::Int32Metadata>("phase_count");
  m.units = meta.get<vdb::StringMetadata>("units");
  m.provenance = meta.get<vdb::StringMetadata>("provenance");
  return g;
}

}  // namespace

void write_patient(const fs::path& path, const PatientPackage& patient) {
  initialize_openvdb();
  const Geometry& g = patient.ct.geometry;
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(path, "the CT to write has an unusable geometry: " + problem,
                  "Fix the CT's geometry before writing the package");
  require_grid(path, patient.ct, g, "ct");
  require_grid(path, patient.labels, g, "labels");
  const int coefficients =
      int(patient.a1.has_value()) + int(patient.a2.has_value()) + int(patient.a3.has_value());
  if (coefficients != 0 && coefficients != 3)
    throw IoError(path, fmt::format("the model has {} of its 3 coefficient fields", coefficients),
                  "Give all of a1, a2 and a3, or none");

  vdb::GridPtrVec grids;
  grids.push_back(
      dense_grid<vdb::FloatGrid>(patient.ct, "ct", kCtBackground, [](float hu) { return hu; }));
  auto labels = vdb::Int32Grid::create(0);
  labels->setName("labels");
  labels->setTransform(transform_of(g));
  {
    auto accessor = labels->getAccessor();
    for (int k = 0; k < g.size.z; ++k)
      for (int j = 0; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i)
          if (const std::int32_t id = patient.labels.at(i, j, k); id != 0)
            accessor.setValue(coord(i, j, k), id);
  }
  grids.push_back(labels);
  const std::pair<const std::optional<DisplacementField>*, const char*> fields[] = {
      {&patient.a1, "a1"}, {&patient.a2, "a2"}, {&patient.a3, "a3"}};
  for (const auto& [field, name] : fields) {
    if (!*field) continue;
    require_grid(path, **field, g, name);
    grids.push_back(coefficient_grid(**field, name));
  }

  const PatientMetadata& m = patient.meta;
  vdb::MetaMap meta;
  meta.insertMeta("creator", vdb::StringMetadata("Tidal"));
  meta.insertMeta("format_version", vdb::Int32Metadata(kPatientFormatVersion));
  meta.insertMeta("size", vdb::Vec3IMetadata(vdb::Vec3i(g.size.x, g.size.y, g.size.z)));
  meta.insertMeta("spacing_mm",
                  vdb::Vec3DMetadata(vdb::Vec3d(g.spacing_mm.x, g.spacing_mm.y, g.spacing_mm.z)));
  meta.insertMeta("origin_mm",
                  vdb::Vec3DMetadata(vdb::Vec3d(g.origin_mm.x, g.origin_mm.y, g.origin_mm.z)));
  const char* axis_keys[] = {"direction_i", "direction_j", "direction_k"};
  for (int a = 0; a < 3; ++a)
    meta.insertMeta(axis_keys[a], vdb::Vec3DMetadata(vdb::Vec3d(g.direction[a].x, g.direction[a].y,
                                                                g.direction[a].z)));
  meta.insertMeta("volume_min_ml", vdb::DoubleMetadata(m.volume_min_ml));
  meta.insertMeta("volume_max_ml", vdb::DoubleMetadata(m.volume_max_ml));
  meta.insertMeta("flow_min_ml_s", vdb::DoubleMetadata(m.flow_min_ml_s));
  meta.insertMeta("flow_max_ml_s", vdb::DoubleMetadata(m.flow_max_ml_s));
  meta.insertMeta("reference_phase", vdb::Int32Metadata(m.reference_phase));
  meta.insertMeta("phase_count", vdb::Int32Metadata(m.phase_count));
  meta.insertMeta("units", vdb::StringMetadata(m.units));
  meta.insertMeta("provenance", vdb::StringMetadata(m.provenance));

  // One pass through OpenVDB's stream writer into a temporary file, then the trailer.
  AtomicFile file(path);
  PackageOut out(file);
  try {
    std::ostream stream(&out);
    vdb::io::Stream(stream).write(grids, meta);
  } catch (const vdb::Exception& e) {
    out.rethrow_write_failure();  // the disk's error is the cause, if there was one
    throw IoError(path, fmt::format("OpenVDB could not write it ({})", excerpt(e.what(), 200)),
                  "Free memory and try again");
  }
  out.finish();
  file.commit();
}

PatientPackage read_patient(const fs::path& path) {
  initialize_openvdb();
  if (!fs::exists(path))
    throw IoError(path, "it does not exist",
                  "Check the path, or write the package with "
                  "`tidal model fit`");
  // Checked whole before OpenVDB parses a byte of it: OpenVDB trusts what it reads.
  std::string verified = verified_package_bytes(path);
  const std::size_t length = verified.size();
  std::istringstream bytes(std::move(verified));
  PatientPackage patient;
  try {
    vdb::io::Stream file(bytes, /*delayLoad=*/false);
    const vdb::GridPtrVecPtr grids = file.getGrids();
    const Geometry g = read_metadata(path, *file.getMetadata(), patient.meta);
    patient.ct = volume_of<vdb::FloatGrid, float>(
        path, *find_grid<vdb::FloatGrid>(*grids, path, "ct"), g, [](float hu) { return hu; });
    patient.labels = volume_of<vdb::Int32Grid, std::int32_t>(
        path, *find_grid<vdb::Int32Grid>(*grids, path, "labels"), g,
        [](std::int32_t id) { return id; });
    const char* names[] = {"a1", "a2", "a3"};
    const int coefficients = int(std::count_if(std::begin(names), std::end(names), [&](auto name) {
      return vdb::findGridByName(*grids, name) != nullptr;
    }));
    if (coefficients != 0 && coefficients != 3)
      throw IoError(path, fmt::format("it has {} of the model's 3 coefficient grids", coefficients),
                    "The package is incomplete: fit the model again");
    std::optional<DisplacementField>* fields[] = {&patient.a1, &patient.a2, &patient.a3};
    const auto to_glm = [](const vdb::Vec3f& u) { return glm::vec3(u.x(), u.y(), u.z()); };
    for (int n = 0; n < coefficients; ++n)
      *fields[n] = volume_of<vdb::Vec3fGrid, glm::vec3>(
          path, *find_grid<vdb::Vec3fGrid>(*grids, path, names[n]), g, to_glm);
  } catch (const vdb::Exception& e) {
    throw IoError(path, fmt::format("OpenVDB could not read it ({})", excerpt(e.what(), 200)),
                  "The file is damaged: write it again");
  } catch (const std::bad_alloc&) {  // OpenVDB's grids; the volumes name their own size
    throw_out_of_memory(path, length);
  }
  return patient;
}

}  // namespace tidal::volume
