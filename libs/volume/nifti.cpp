#include "volume/nifti.hpp"

#include <fmt/format.h>
#include <nifti2_io.h>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <string>

#include "volume/atomic_file.hpp"
#include "volume/reading.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;

constexpr int kHeaderBytes = 348;
constexpr int kNifti2HeaderBytes = 540;
constexpr int kFirstVoxelByte = 352;  // the header, then 4 bytes of extension flags
constexpr std::uint64_t kMostValues = std::uint64_t{1} << 40;
// NIfTI is RAS, Tidal LPS: the same point has x and y negated.
constexpr glm::dvec3 kRasFromLps{-1.0, -1.0, 1.0};

const std::string kRewrite = "The file is damaged or was not written completely: write it again";

struct NiftiFree {
  void operator()(nifti_image* image) const { nifti_image_free(image); }
};
using NiftiPtr = std::unique_ptr<nifti_image, NiftiFree>;

struct GzClose {
  void operator()(gzFile_s* file) const { gzclose(file); }
};

// libnifti prints its complaints to stderr; the IoError says it better.
void quiet_libnifti() {
  static std::once_flag once;
  std::call_once(once, [] { nifti_set_debug_level(0); });
}

int bytes_per_value(int datatype) {
  switch (datatype) {
    case DT_UINT8:
    case DT_INT8:
      return 1;
    case DT_INT16:
    case DT_UINT16:
      return 2;
    case DT_INT32:
    case DT_UINT32:
    case DT_FLOAT32:
      return 4;
    case DT_INT64:
    case DT_UINT64:
    case DT_FLOAT64:
      return 8;
    default:
      return 0;  // complex, RGB and the like: not a scalar Tidal can use
  }
}

std::int16_t header_i16(const unsigned char* bytes, int at, bool swapped) {
  std::uint16_t value;
  std::memcpy(&value, bytes + at, sizeof value);
  if (swapped) value = static_cast<std::uint16_t>((value >> 8) | (value << 8));
  return static_cast<std::int16_t>(value);
}

std::uint32_t header_u32(const unsigned char* bytes, int at, bool swapped) {
  std::uint32_t value;
  std::memcpy(&value, bytes + at, sizeof value);
  return swapped ? __builtin_bswap32(value) : value;
}

// An uncompressed file can be measured exactly; a .nii.gz only against the most that deflate
// can expand (load() finds it short while it reads the voxels).
void require_room(const fs::path& path, bool uncompressed, std::uint64_t vox_offset,
                  std::uint64_t values, int value_bytes) {
  const std::uint64_t needed = vox_offset + values * static_cast<std::uint64_t>(value_bytes);
  const std::uint64_t length = fs::file_size(path);
  if (!uncompressed) return require_inflatable(path, length, needed);
  if (length < needed)
    throw IoError(path,
                  fmt::format("it has {} bytes but its header needs {} ({} values of {} bytes "
                              "from byte {})",
                              length, needed, values, value_bytes, vox_offset),
                  kRewrite);
}

// zlib found the compressed header damaged: say so, not "0 bytes".
[[noreturn]] void throw_damaged_gzip(const fs::path& path, gzFile_s* file) {
  int error = Z_OK;
  std::string message = gzerror(file, &error);
  if (error == Z_ERRNO)
    throw IoError(path, fmt::format("cannot read it ({})", std::strerror(errno)),
                  "Check the file's permissions and the disk");
  if (message.starts_with(path.string() + ": "))  // gzerror names the file too
    message.erase(0, path.string().size() + 2);
  throw IoError(path, fmt::format("its compressed data are damaged (zlib: {})", excerpt(message)),
                kRewrite);
}

// Checks the header before libnifti reads the file, so that a bad file gets an error that
// names the exact field at fault instead of a null pointer. True if the file is compressed.
bool check_header(const fs::path& path) {
  std::unique_ptr<gzFile_s, GzClose> file(gzopen(path.c_str(), "rb"));
  if (!file)
    throw IoError(path, fmt::format("cannot open it ({})", std::strerror(errno)),
                  "Check the path and the file's permissions");
  unsigned char bytes[kHeaderBytes];
  const int got = gzread(file.get(), bytes, kHeaderBytes);
  if (got < 0) throw_damaged_gzip(path, file.get());
  const bool direct = gzdirect(file.get()) != 0;
  if (got < kHeaderBytes)
    throw IoError(path,
                  fmt::format("it has {} bytes{}, fewer than a NIfTI-1 header ({} bytes)", got,
                              direct ? "" : " once decompressed", kHeaderBytes),
                  kRewrite);
  file.reset();

  const std::uint32_t header_size = header_u32(bytes, 0, false);
  // The header size, 348, is also how NIfTI tells the writer's byte order.
  const bool swapped = __builtin_bswap32(header_size) == kHeaderBytes;
  if (header_size != kHeaderBytes && !swapped) {
    if (header_size == kNifti2HeaderBytes || __builtin_bswap32(header_size) == kNifti2HeaderBytes)
      throw IoError(path, "it is NIfTI-2; Tidal reads NIfTI-1",
                    "Convert it, e.g. `plastimatch convert --input IN --output OUT.nii.gz`");
    throw IoError(
        path,
        fmt::format("it is not NIfTI-1: its header size field reads {}, not 348", header_size),
        "Give a .nii or .nii.gz file");
  }
  if (std::memcmp(bytes + 344, "ni1", 4) == 0)
    throw IoError(path, "it is the header of a .hdr/.img pair; Tidal reads single .nii files",
                  "Convert it, e.g. `plastimatch convert --input IN.hdr --output OUT.nii.gz`");
  if (std::memcmp(bytes + 344, "n+1", 4) != 0)
    throw IoError(path, "its header lacks the NIfTI-1 magic \"n+1\"", kRewrite);

  std::int16_t dim[8];
  for (int a = 0; a < 8; ++a) dim[a] = header_i16(bytes, 40 + 2 * a, swapped);
  if (dim[0] < 1 || dim[0] > 7)
    throw IoError(path, fmt::format("dim[0] is {}; a NIfTI image has 1 to 7 dimensions", dim[0]),
                  kRewrite);
  std::uint64_t values = 1;
  for (int a = 1; a <= dim[0]; ++a) {
    if (dim[a] <= 0)
      throw IoError(path,
                    fmt::format("dim[{}] is {}; every dimension must be at least 1", a, dim[a]),
                    kRewrite);
    values *= static_cast<std::uint64_t>(dim[a]);
    // Beyond this a product of seven int16 dimensions could overflow; no volume is that big.
    if (values > kMostValues)
      throw IoError(path,
                    fmt::format("its dimensions ({} of them) promise more than {} values", dim[0],
                                kMostValues),
                    kRewrite);
  }
  const int datatype = header_i16(bytes, 70, swapped);
  const int value_bytes = bytes_per_value(datatype);
  if (value_bytes == 0)
    throw IoError(path,
                  fmt::format("its datatype {} ({}) is not supported", datatype,
                              nifti_datatype_string(datatype)),
                  "Store the voxels as an integer or float scalar type (uint8 … float64)");
  const float vox_offset = std::bit_cast<float>(header_u32(bytes, 108, swapped));
  if (!std::isfinite(vox_offset) || vox_offset < kFirstVoxelByte ||
      vox_offset != std::floor(vox_offset) || vox_offset > float(kMostValues))
    throw IoError(path,
                  fmt::format("vox_offset is {} but voxels of a .nii file start at a whole byte "
                              "number of at least {}",
                              vox_offset, kFirstVoxelByte),
                  kRewrite);
  require_room(path, direct, static_cast<std::uint64_t>(vox_offset), values, value_bytes);
  return !direct;
}

// Along axis 1..7; dimensions beyond dim[0] count as 1, whatever the header holds there.
std::int64_t extent(const nifti_image& image, int axis) {
  return axis <= image.dim[0] ? image.dim[axis] : 1;
}

// libnifti parses the header; the voxels are read here because libnifti's loader silently
// replaces NaN and infinite floats by zero, which would hide exactly what must be reported.
NiftiPtr load(const fs::path& path) {
  quiet_libnifti();
  const bool compressed = check_header(path);
  NiftiPtr image(nifti_image_read(path.c_str(), 0));
  if (!image) throw IoError(path, "libnifti could not read its header", kRewrite);
  const std::size_t bytes = static_cast<std::size_t>(image->nvox) * image->nbyper;
  image->data = std::malloc(std::max<std::size_t>(bytes, 1));  // nifti_image_free frees it
  if (!image->data) throw_out_of_memory(path, bytes);
  auto* voxels = static_cast<unsigned char*>(image->data);
  const auto offset = static_cast<std::uint64_t>(image->iname_offset);
  if (compressed) {
    // Inflated here, not by gzread: gzread takes a file cut inside gzip's trailer for whole.
    inflate_exactly(path, read_file(path), offset, voxels, bytes);
  } else {
    std::ifstream in(path, std::ios::binary);
    in.seekg(static_cast<std::streamoff>(offset));
    in.read(reinterpret_cast<char*>(voxels), static_cast<std::streamsize>(bytes));
    if (static_cast<std::size_t>(in.gcount()) != bytes)
      throw IoError(path,
                    fmt::format("its voxels end after {} of {} bytes (from byte {})", in.gcount(),
                                bytes, offset),
                    kRewrite);
  }
  if (image->byteorder != nifti_short_order() && image->swapsize > 1)
    nifti_swap_Nbytes(image->nvox, image->swapsize, image->data);
  return image;
}

Geometry geometry_of(const nifti_image& image, const fs::path& path) {
  // sform first (it may carry what qform cannot, and ITK writes both the same); without
  // either, libnifti's qto_xyz holds the spacing-only matrix of NIfTI's "method 1".
  const nifti_dmat44& m = image.sform_code > 0 ? image.sto_xyz : image.qto_xyz;
  const double pixdim[3] = {image.dx, image.dy, image.dz};
  Geometry g;
  g.size = {static_cast<int>(extent(image, 1)), static_cast<int>(extent(image, 2)),
            static_cast<int>(extent(image, 3))};
  for (int a = 0; a < 3; ++a) {
    const glm::dvec3 column{m.m[0][a], m.m[1][a], m.m[2][a]};
    const double length = glm::length(column);
    // pixdim is what the writer meant; the matrix column only repeats it, with rounding.
    const bool pixdim_agrees = std::abs(length - pixdim[a]) <= 1e-6 * pixdim[a];
    g.spacing_mm[a] = pixdim_agrees ? pixdim[a] : length;
    g.direction[a] = kRasFromLps * column / length;
    g.origin_mm[a] = kRasFromLps[a] * m.m[a][3];
  }
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(path, "its geometry (sform/qform, pixdim) is unusable: " + problem, kRewrite);
  return g;
}

// Calls `visit` with the voxel array as a pointer of its stored type.
template <typename Visit>
void visit_values(const nifti_image& image, Visit&& visit) {
  switch (image.datatype) {
    case DT_UINT8:
      return visit(static_cast<const std::uint8_t*>(image.data));
    case DT_INT8:
      return visit(static_cast<const std::int8_t*>(image.data));
    case DT_INT16:
      return visit(static_cast<const std::int16_t*>(image.data));
    case DT_UINT16:
      return visit(static_cast<const std::uint16_t*>(image.data));
    case DT_INT32:
      return visit(static_cast<const std::int32_t*>(image.data));
    case DT_UINT32:
      return visit(static_cast<const std::uint32_t*>(image.data));
    case DT_INT64:
      return visit(static_cast<const std::int64_t*>(image.data));
    case DT_UINT64:
      return visit(static_cast<const std::uint64_t*>(image.data));
    case DT_FLOAT32:
      return visit(static_cast<const float*>(image.data));
    case DT_FLOAT64:
      return visit(static_cast<const double*>(image.data));
    default:
      break;  // check_header let only these through
  }
}

std::string dims_of(const nifti_image& image) {
  std::string text = std::to_string(image.dim[1]);
  for (int a = 2; a <= image.dim[0]; ++a) text += "×" + std::to_string(image.dim[a]);
  return text;
}

// Values per voxel beyond the three spatial axes: time points, vector components, ...
std::int64_t values_per_voxel(const nifti_image& image) {
  return extent(image, 4) * extent(image, 5) * extent(image, 6) * extent(image, 7);
}

void require_one_volume(const nifti_image& image, const fs::path& path) {
  if (extent(image, 5) == 3 && values_per_voxel(image) == 3)
    throw IoError(path,
                  fmt::format("it is a vector image ({}), not a scalar volume", dims_of(image)),
                  "Read it as a displacement field, or give a 3-D scalar image");
  if (values_per_voxel(image) != 1)
    throw IoError(
        path,
        fmt::format("it holds {} values per voxel ({}) where Tidal expects one 3-D volume",
                    values_per_voxel(image), dims_of(image)),
        "Split it into 3-D files, one per phase or component");
}

void require_finite(const Image& image, const fs::path& path) {
  for (std::size_t n = 0; n < image.voxels.size(); ++n) {
    if (std::isfinite(image.voxels[n])) continue;
    const auto& size = image.geometry.size;
    const std::size_t i = n % size.x, j = n / size.x % size.y,
                      k = n / (std::size_t(size.x) * size.y);
    throw IoError(path, fmt::format("voxel ({}, {}, {}) is {}", i, j, k, image.voxels[n]),
                  "Fix the image where it was made (NaN or infinite CT values cannot be shown or "
                  "registered)");
  }
}

bool scaled(const nifti_image& image) {
  return image.scl_slope != 0.0 && (image.scl_slope != 1.0 || image.scl_inter != 0.0);
}

void check_writable(const fs::path& path) {
  const std::string name = path.filename().string();
  if (!name.ends_with(".nii") && !name.ends_with(".nii.gz"))
    throw IoError(path, "a NIfTI file name must end in .nii or .nii.gz", "Rename the output");
}

// Deflates bytes into a gzip stream (what a .nii.gz holds) on their way to `file`.
class GzipOut {
 public:
  explicit GzipOut(AtomicFile& file) : file_(file) {
    // 15 + 16: a gzip wrapper around deflate's largest window; level 6 as gzopen("wb") uses.
    if (deflateInit2(&stream_, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) !=
        Z_OK)
      throw IoError(file_.path(), "zlib could not start", "Free memory and try again");
  }
  ~GzipOut() { deflateEnd(&stream_); }
  GzipOut(const GzipOut&) = delete;
  GzipOut& operator=(const GzipOut&) = delete;

  void write(const void* bytes, std::size_t size) {
    const auto* at = static_cast<const unsigned char*>(bytes);
    while (size > 0) {  // zlib takes at most 4 GiB at a time
      const auto chunk = static_cast<uInt>(std::min<std::size_t>(size, 1u << 30));
      stream_.next_in = const_cast<Bytef*>(at);
      stream_.avail_in = chunk;
      deflate_until(Z_NO_FLUSH, [&] { return stream_.avail_in == 0; });
      at += chunk;
      size -= chunk;
    }
  }
  void finish() {
    deflate_until(Z_FINISH, [&] { return false; });
  }

 private:
  // Runs deflate, passing what it makes to the file, until `done` or the stream ends.
  template <typename Done>
  void deflate_until(int flush, Done done) {
    unsigned char out[1 << 16];
    while (true) {
      stream_.next_out = out;
      stream_.avail_out = sizeof out;
      const int result = deflate(&stream_, flush);
      if (result == Z_STREAM_ERROR)
        throw IoError(file_.path(), "zlib could not compress the voxels", "Try again");
      file_.write(out, sizeof out - stream_.avail_out);
      if (result == Z_STREAM_END || (stream_.avail_out != 0 && done())) return;
    }
  }

  AtomicFile& file_;
  z_stream stream_{};
};

// The bytes libnifti's nifti_image_write would write (header, 4 bytes saying "no extensions",
// voxels), through an AtomicFile: libnifti reports a failed write only on stderr.
void write_file(const fs::path& path, nifti_image& image) {
  nifti_set_iname_offset(&image, 1);  // 352: the header and the extension flags
  nifti_1_header header{};
  if (nifti_convert_nim2n1hdr(&image, &header) != 0)
    throw IoError(path, "libnifti could not make its header", "Check the volume's geometry");
  const char no_extensions[4] = {0, 0, 0, 0};
  const std::size_t voxel_bytes = static_cast<std::size_t>(image.nvox) * image.nbyper;
  AtomicFile file(path);
  if (path.filename().string().ends_with(".gz")) {
    GzipOut gzip(file);
    gzip.write(&header, sizeof header);
    gzip.write(no_extensions, sizeof no_extensions);
    gzip.write(image.data, voxel_bytes);
    gzip.finish();
  } else {
    file.write(&header, sizeof header);
    file.write(no_extensions, sizeof no_extensions);
    file.write(image.data, voxel_bytes);
  }
  file.commit();
}

// Writes voxels already in NIfTI order (components slowest) with Tidal's geometry as both
// sform and qform, as ITK does, so that every reader sees the same grid.
void write(const fs::path& path, const Geometry& g, int datatype, const void* values,
           std::size_t value_count, int components) {
  quiet_libnifti();
  check_writable(path);
  if (const std::string problem = g.problem(); !problem.empty())
    throw IoError(path, "the volume to write has an unusable geometry: " + problem,
                  "Fix the volume's geometry before writing it");
  if (value_count != g.voxel_count() * components)
    throw IoError(path,
                  fmt::format("the volume to write has {} values for {}", value_count / components,
                              g.describe()),
                  "Give it one value per voxel of its geometry");
  const std::int64_t dims[8] = {
      components > 1 ? 5 : 3, g.size.x, g.size.y, g.size.z, 1, components, 1, 1};
  NiftiPtr image(nifti_make_new_nim(dims, datatype, 1));
  if (!image || !image->data)
    throw IoError(path, "libnifti could not allocate the image", "Free memory and try again");
  std::memcpy(image->data, values, static_cast<std::size_t>(image->nvox) * image->nbyper);
  // Unused dimensions are 1, as ITK writes them; libnifti leaves them 0.
  for (int a = static_cast<int>(dims[0]) + 1; a < 8; ++a) image->dim[a] = 1;
  nifti_update_dims_from_array(image.get());
  image->nifti_type = NIFTI_FTYPE_NIFTI1_1;
  if (nifti_set_filenames(image.get(), path.c_str(), 0, 1) != 0)
    throw IoError(path, "libnifti refused the file name", "Name it NAME.nii or NAME.nii.gz");
  image->xyz_units = NIFTI_UNITS_MM;
  if (components > 1) image->intent_code = NIFTI_INTENT_VECTOR;
  std::strncpy(image->descrip, "Tidal", sizeof image->descrip - 1);

  nifti_dmat44 m{};
  for (int a = 0; a < 3; ++a) {
    for (int r = 0; r < 3; ++r) m.m[r][a] = kRasFromLps[r] * g.direction[a][r] * g.spacing_mm[a];
    m.m[a][3] = kRasFromLps[a] * g.origin_mm[a];
  }
  m.m[3][3] = 1.0;
  image->sform_code = image->qform_code = NIFTI_XFORM_SCANNER_ANAT;
  image->sto_xyz = m;
  image->sto_ijk = nifti_dmat44_inverse(m);
  double dx, dy, dz;  // the quaternion's own spacing; pixdim takes the exact one below
  nifti_dmat44_to_quatern(m, &image->quatern_b, &image->quatern_c, &image->quatern_d,
                          &image->qoffset_x, &image->qoffset_y, &image->qoffset_z, &dx, &dy, &dz,
                          &image->qfac);
  image->qto_xyz = nifti_quatern_to_dmat44(
      image->quatern_b, image->quatern_c, image->quatern_d, image->qoffset_x, image->qoffset_y,
      image->qoffset_z, g.spacing_mm.x, g.spacing_mm.y, g.spacing_mm.z, image->qfac);
  image->qto_ijk = nifti_dmat44_inverse(image->qto_xyz);
  image->pixdim[1] = image->dx = g.spacing_mm.x;
  image->pixdim[2] = image->dy = g.spacing_mm.y;
  image->pixdim[3] = image->dz = g.spacing_mm.z;

  write_file(path, *image);
}

}  // namespace

Image read_nifti_image(const fs::path& path) {
  const NiftiPtr nifti = load(path);
  require_one_volume(*nifti, path);
  Image image = allocate_volume<float>(path, geometry_of(*nifti, path));
  const bool apply_scaling = scaled(*nifti);
  const double slope = nifti->scl_slope, intercept = nifti->scl_inter;
  visit_values(*nifti, [&](const auto* values) {
    for (std::size_t n = 0; n < image.voxels.size(); ++n)
      image.voxels[n] = apply_scaling ? static_cast<float>(slope * values[n] + intercept)
                                      : static_cast<float>(values[n]);
  });
  require_finite(image, path);
  return image;
}

Labels read_nifti_labels(const fs::path& path) {
  const NiftiPtr nifti = load(path);
  require_one_volume(*nifti, path);
  const int type = nifti->datatype;
  if (type != DT_UINT8 && type != DT_INT8 && type != DT_INT16 && type != DT_UINT16 &&
      type != DT_INT32)
    throw IoError(path,
                  fmt::format("its labels are stored as {}; label maps must be uint8, int8, "
                              "int16, uint16 or int32",
                              nifti_datatype_string(type)),
                  "Convert it, e.g. `plastimatch convert --input IN --output OUT.nii.gz "
                  "--output-type short`");
  if (scaled(*nifti))
    throw IoError(path,
                  fmt::format("its labels are scaled (scl_slope {}, scl_inter {}); label ids are "
                              "stored as they are",
                              nifti->scl_slope, nifti->scl_inter),
                  "Write the label map without scaling");
  Labels labels = allocate_volume<std::int32_t>(path, geometry_of(*nifti, path));
  visit_values(*nifti, [&](const auto* values) {
    for (std::size_t n = 0; n < labels.voxels.size(); ++n)
      labels.voxels[n] = static_cast<std::int32_t>(values[n]);
  });
  return labels;
}

DisplacementField read_nifti_field(const fs::path& path) {
  const NiftiPtr nifti = load(path);
  const bool vector_intent = nifti->intent_code == NIFTI_INTENT_VECTOR ||
                             nifti->intent_code == NIFTI_INTENT_DISPVECT ||
                             nifti->intent_code == NIFTI_INTENT_NONE;
  if (extent(*nifti, 5) != 3 || values_per_voxel(*nifti) != 3 || !vector_intent)
    throw IoError(path,
                  fmt::format("it is not a displacement field: dims {}, intent {}; a field has "
                              "dims X×Y×Z×1×3 and intent VECTOR (1007)",
                              dims_of(*nifti), nifti->intent_code),
                  "Give a vector image as ITK or plastimatch write it");
  if (nifti->datatype != DT_FLOAT32 && nifti->datatype != DT_FLOAT64)
    throw IoError(path,
                  fmt::format("its vectors are stored as {}; fields must be float32 or float64",
                              nifti_datatype_string(nifti->datatype)),
                  "Write the field as float");
  if (scaled(*nifti))
    throw IoError(path, "its vectors are scaled (scl_slope/scl_inter)",
                  "Write the field without scaling");
  DisplacementField field = allocate_volume<glm::vec3>(path, geometry_of(*nifti, path));
  const std::size_t count = field.voxels.size();
  visit_values(*nifti, [&](const auto* values) {
    for (std::size_t n = 0; n < count; ++n)
      for (int c = 0; c < 3; ++c) field.voxels[n][c] = static_cast<float>(values[c * count + n]);
  });
  for (std::size_t n = 0; n < count; ++n) {
    const glm::vec3& u = field.voxels[n];
    if (std::isfinite(u.x) && std::isfinite(u.y) && std::isfinite(u.z)) continue;
    const auto& size = field.geometry.size;
    throw IoError(path,
                  fmt::format("the vector at voxel ({}, {}, {}) is not finite", n % size.x,
                              n / size.x % size.y, n / (std::size_t(size.x) * size.y)),
                  "Fix the field where it was made");
  }
  return field;
}

void write_nifti_image(const fs::path& path, const Image& image) {
  write(path, image.geometry, DT_FLOAT32, image.voxels.data(), image.voxels.size(), 1);
}

void write_nifti_labels(const fs::path& path, const Labels& labels) {
  bool fits_int16 = true;
  for (std::int32_t id : labels.voxels)
    fits_int16 = fits_int16 && id >= std::numeric_limits<std::int16_t>::min() &&
                 id <= std::numeric_limits<std::int16_t>::max();
  if (!fits_int16) {
    write(path, labels.geometry, DT_INT32, labels.voxels.data(), labels.voxels.size(), 1);
    return;
  }
  std::vector<std::int16_t> narrow(labels.voxels.begin(), labels.voxels.end());
  write(path, labels.geometry, DT_INT16, narrow.data(), narrow.size(), 1);
}

void write_nifti_field(const fs::path& path, const DisplacementField& field) {
  const std::size_t count = field.voxels.size();
  std::vector<float> planes(3 * count);  // x of every voxel, then y, then z
  for (std::size_t n = 0; n < count; ++n)
    for (int c = 0; c < 3; ++c) planes[c * count + n] = field.voxels[n][c];
  write(path, field.geometry, DT_FLOAT32, planes.data(), planes.size(), 3);
}

}  // namespace tidal::volume
