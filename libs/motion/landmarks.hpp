// Landmarks: point files as DIR-Lab and elastix write them, and the target registration error
// (TRE) of a displacement field at corresponding points, the way papers score registration.
//
//   const PointFile fixed = read_points("T50.txt", PointFormat::automatic, phase.geometry);
//   const PointFile moving = read_points("T00.txt", PointFormat::automatic, phase.geometry);
//   const TargetRegistrationError tre = target_registration_error(fixed, moving, &field);
//
// The field u maps the fixed image's points into the moving image (Tidal's convention,
// ARCHITECTURE §1: x + u(x) is where the tissue seen at x lies in the moving image), so the
// error at a pair is |p_fixed + u(p_fixed) − p_moving|. Readers throw PointFileError; nothing
// keeps state.
#pragma once

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "base/error.hpp"
#include "volume/volume.hpp"

namespace tidal::motion {

// A point file that cannot be used: "<file>:<line>: <problem>; <what to do>".
struct PointFileError : Error {
  using Error::Error;
};

enum class PointFormat {
  automatic,    // elastix when the first word is "point" or "index", else DIR-Lab
  dirlab,       // one point a line, "x y z": voxel indices from 1 (i, j, k of the image file)
  elastix,      // "point" (mm, LPS) or "index" (voxel indices from 0), the count, the points
  millimetres,  // one point a line, "x y z" in mm (LPS)
};

struct PointFile {
  std::filesystem::path path;
  std::string format;              // "dirlab", "elastix point", "elastix index" or "millimetres"
  std::vector<glm::dvec3> xyz_mm;  // physical points, LPS
  std::vector<int> lines;          // the line of each point in the file, from 1
};

// Reads `path`; voxel indices (DIR-Lab, elastix index) become points through `grid`, the
// geometry of the image the points were marked on. Whitespace of any kind separates the
// numbers; decimals are allowed (DIR-Lab's own files hold whole numbers); blank lines and
// lines that start with # are skipped. Throws
// PointFileError for a file that cannot be opened, a line that is not three finite numbers,
// an elastix count that differs from the points that follow, or no points at all.
PointFile read_points(const std::filesystem::path& path, PointFormat format,
                      const volume::Geometry& grid);

// The text of a DIR-Lab file (voxel indices of `grid` from 1, tab-separated, 4 decimals) and of
// an elastix "point" file (mm, 4 decimals) holding `xyz_mm`.
std::string dirlab_points(std::span<const glm::dvec3> xyz_mm, const volume::Geometry& grid);
std::string elastix_points(std::span<const glm::dvec3> xyz_mm);

struct TargetRegistrationError {
  std::vector<double> per_point_mm;
  double mean_mm = 0;
  double sd_mm = 0;   // sample standard deviation (n − 1), as papers report mean ± SD
  double p95_mm = 0;  // nearest rank (base/percentile.hpp)
  double max_mm = 0;
};

// |p_fixed + u(p_fixed) − p_moving| for each pair, u trilinear on its own grid; without a field
// (nullptr), |p_fixed − p_moving|: the distance before registration. The files must hold as
// many points as each other, and every fixed point must lie on the field's grid (within half
// a voxel of its outermost voxel centres); otherwise PointFileError naming the file and line.
TargetRegistrationError target_registration_error(const PointFile& fixed, const PointFile& moving,
                                                  const volume::DisplacementField* u);

}  // namespace tidal::motion
