#include "volume/geometry.hpp"

#include <fmt/format.h>
#include <cmath>

namespace tidal::volume {

bool Geometry::same_grid(const Geometry& other, double tolerance) const {
  if (size != other.size) return false;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(spacing_mm[a] - other.spacing_mm[a]) > tolerance) return false;
    if (std::abs(origin_mm[a] - other.origin_mm[a]) > tolerance) return false;
    for (int b = 0; b < 3; ++b)
      if (std::abs(direction[a][b] - other.direction[a][b]) > tolerance) return false;
  }
  return true;
}

std::string Geometry::problem() const {
  for (int a = 0; a < 3; ++a) {
    if (size[a] <= 0) return fmt::format("size {}×{}×{} has an empty axis", size.x, size.y, size.z);
    if (!(spacing_mm[a] > 0) || !std::isfinite(spacing_mm[a]))
      return fmt::format("spacing {}×{}×{} mm is not positive", spacing_mm.x, spacing_mm.y,
                         spacing_mm.z);
    if (!std::isfinite(origin_mm[a])) return "origin is not a finite point";
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      if (!std::isfinite(direction[a][b])) return "direction is not finite";
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      const double dot = glm::dot(direction[a], direction[b]);
      if (std::abs(dot - (a == b ? 1.0 : 0.0)) > 1e-3)
        return "direction is not a rotation (its columns must be orthonormal)";
    }
  }
  return {};
}

std::string Geometry::describe() const {
  return fmt::format("{}×{}×{} voxels of {:g}×{:g}×{:g} mm", size.x, size.y, size.z, spacing_mm.x,
                     spacing_mm.y, spacing_mm.z);
}

}  // namespace tidal::volume
