// Where a grid of voxels sits in the patient: size, spacing, origin and direction, like ITK.
// Voxel indices are ijk (i fastest in memory); physical points are xyz in mm, LPS.
// Every conversion between the two goes through a Geometry, never by hand.
#pragma once

#include <cstddef>
#include <cstdint>
#include <glm/glm.hpp>
#include <string>

namespace tidal::volume {

struct Geometry {
  glm::ivec3 size{0};          // voxels along i, j, k
  glm::dvec3 spacing_mm{1.0};  // voxel size along i, j, k
  glm::dvec3 origin_mm{0.0};   // centre of voxel (0, 0, 0), LPS
  glm::dmat3 direction{1.0};   // columns are the unit i, j, k axes in LPS

  std::size_t voxel_count() const {
    return static_cast<std::size_t>(size.x) * static_cast<std::size_t>(size.y) *
           static_cast<std::size_t>(size.z);
  }
  std::size_t index(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * size.y + j) * size.x + i;
  }
  bool contains(int i, int j, int k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < size.x && j < size.y && k < size.z;
  }
  // Physical point of a (continuous) voxel index, and back.
  glm::dvec3 to_xyz(const glm::dvec3& ijk) const {
    return origin_mm + direction * (spacing_mm * ijk);
  }
  glm::dvec3 to_ijk(const glm::dvec3& xyz) const {
    return (glm::transpose(direction) * (xyz - origin_mm)) / spacing_mm;
  }
  // Same size, and spacing, origin and direction within `tolerance` (mm or cosine).
  bool same_grid(const Geometry& other, double tolerance = 1e-4) const;
  // Empty when usable; otherwise what is wrong (non-positive size or spacing, a direction
  // that is not orthonormal, NaN).
  std::string problem() const;
  // "128×128×128 voxels of 1.5×1.5×1.5 mm" for messages.
  std::string describe() const;
};

}  // namespace tidal::volume
