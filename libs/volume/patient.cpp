// The only file that includes OpenVDB: each translation unit that does takes ~14 s to compile.
#include "volume/patient.hpp"

#include <fmt/format.h>
#include <openvdb/openvdb.h>

#include <mutex>
#include <string>

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;
namespace vdb = openvdb;

constexpr float kCtBackground = -1000.0f;  // air, where a viewer looks outside the grid

void initialize_openvdb() {
  static std::once_flag once;
  std::call_once(once, [] { vdb::initialize(); });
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
  MetadataReader(const fs::path& path, vdb::MetaMap::Ptr meta) : path_(path), meta_(meta) {}
  template <typename MetadataType>
  auto get(const std::string& key) const {
    const auto value = meta_->getMetadata<MetadataType>(key);
    if (!value)
      throw IoError(path_,
                    fmt::format("its metadata lacks {} (or it is not a {})", key,
                                MetadataType::staticTypeName()),
                    "It is not a Tidal patient package: write one with `tidal model fit`");
    return value->value();
  }

 private:
  fs::path path_;
  vdb::MetaMap::Ptr meta_;
};

template <typename GridType>
typename GridType::Ptr read_grid(vdb::io::File& file, const fs::path& path, const char* name) {
  if (!file.hasGrid(name))
    throw IoError(path, fmt::format("it has no grid named \"{}\"", name),
                  "It is not a complete Tidal patient package: write it again");
  auto grid = vdb::gridPtrCast<GridType>(file.readGrid(name));
  if (!grid)
    throw IoError(path, fmt::format("its grid \"{}\" is not a {}", name, GridType::gridType()),
                  "It is not a Tidal patient package: write it again");
  return grid;
}

template <typename GridType, typename Value, typename Convert>
Volume<Value> volume_of(const GridType& grid, const Geometry& g, Convert convert) {
  Volume<Value> volume(g);
  auto accessor = grid.getConstAccessor();
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        volume.at(i, j, k) = convert(accessor.getValue(coord(i, j, k)));
  return volume;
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
  const fs::path folder = path.parent_path();
  if (!folder.empty() && !fs::is_directory(folder))
    throw IoError(path, fmt::format("folder {} does not exist", folder.string()),
                  "Create it first");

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

  fs::path partial = path;
  partial += ".partial";
  try {
    vdb::io::File file(partial.string());
    file.write(grids, meta);
    file.close();
  } catch (const vdb::Exception& e) {
    std::error_code ignored;
    fs::remove(partial, ignored);
    throw IoError(path, fmt::format("OpenVDB could not write it ({})", e.what()),
                  "Check that the folder is writable and the disk is not full");
  }
  std::error_code error;
  fs::rename(partial, path, error);
  if (error)
    throw IoError(path, fmt::format("cannot replace it ({})", error.message()),
                  "Check the folder's permissions");
}

PatientPackage read_patient(const fs::path& path) {
  initialize_openvdb();
  if (!fs::exists(path))
    throw IoError(path, "it does not exist",
                  "Check the path, or write the package with "
                  "`tidal model fit`");
  vdb::io::File file(path.string());
  try {
    file.open();
  } catch (const vdb::Exception& e) {
    throw IoError(path, fmt::format("OpenVDB cannot open it ({})", e.what()),
                  "It is truncated, damaged or not a patient package: write it again with "
                  "`tidal model fit`");
  }
  PatientPackage patient;
  try {
    const MetadataReader meta(path, file.getMetadata());
    PatientMetadata& m = patient.meta;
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

    patient.ct = volume_of<vdb::FloatGrid, float>(*read_grid<vdb::FloatGrid>(file, path, "ct"), g,
                                                  [](float hu) { return hu; });
    patient.labels = volume_of<vdb::Int32Grid, std::int32_t>(
        *read_grid<vdb::Int32Grid>(file, path, "labels"), g, [](std::int32_t id) { return id; });
    const int coefficients =
        int(file.hasGrid("a1")) + int(file.hasGrid("a2")) + int(file.hasGrid("a3"));
    if (coefficients != 0 && coefficients != 3)
      throw IoError(path, fmt::format("it has {} of the model's 3 coefficient grids", coefficients),
                    "The package is incomplete: fit the model again");
    if (coefficients == 3) {
      const auto to_glm = [](const vdb::Vec3f& u) { return glm::vec3(u.x(), u.y(), u.z()); };
      patient.a1 = volume_of<vdb::Vec3fGrid, glm::vec3>(
          *read_grid<vdb::Vec3fGrid>(file, path, "a1"), g, to_glm);
      patient.a2 = volume_of<vdb::Vec3fGrid, glm::vec3>(
          *read_grid<vdb::Vec3fGrid>(file, path, "a2"), g, to_glm);
      patient.a3 = volume_of<vdb::Vec3fGrid, glm::vec3>(
          *read_grid<vdb::Vec3fGrid>(file, path, "a3"), g, to_glm);
    }
  } catch (const vdb::Exception& e) {
    throw IoError(path, fmt::format("OpenVDB could not read it ({})", e.what()),
                  "The file is damaged or truncated: write it again");
  }
  file.close();
  return patient;
}

}  // namespace tidal::volume
