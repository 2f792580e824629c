// Inside the motion library: where a voxel of one grid, moved by a displacement in mm, lands in
// the continuous voxel index of another grid, and interpolation there. The mapping is set up
// once per pair of grids, so per-voxel code does no geometry work beyond one affine map; for
// identical grids it is exactly the identity, which keeps whole-voxel shifts exact.
#pragma once

#include <algorithm>
#include <cmath>
#include <glm/glm.hpp>

#include "volume/volume.hpp"

namespace tidal::motion::detail {

class IndexMapping {
 public:
  IndexMapping(const volume::Geometry& from, const volume::Geometry& into)
      : rotation_into_(glm::transpose(into.direction)), spacing_into_(into.spacing_mm) {
    // ijk_into = (R_intoᵀ (o_from + R_from S_from ijk_from - o_into)) / S_into
    const glm::dmat3 from_axes_mm =
        from.direction * glm::dmat3(glm::dvec3(from.spacing_mm.x, 0, 0),
                                    glm::dvec3(0, from.spacing_mm.y, 0),
                                    glm::dvec3(0, 0, from.spacing_mm.z));
    const glm::dmat3 axes_in_into = rotation_into_ * from_axes_mm;
    for (int column = 0; column < 3; ++column)
      voxel_[column] = axes_in_into[column] / spacing_into_;
    offset_ = (rotation_into_ * (from.origin_mm - into.origin_mm)) / spacing_into_;
  }

  // Continuous index in `into` of voxel (i, j, k) of `from` moved by `displacement_mm`.
  glm::dvec3 operator()(int i, int j, int k, const glm::vec3& displacement_mm) const {
    return voxel_ * glm::dvec3(i, j, k) + offset_ +
           (rotation_into_ * glm::dvec3(displacement_mm)) / spacing_into_;
  }

 private:
  glm::dmat3 voxel_{1.0};  // columns: one voxel step of `from` along i, j, k, in `into` voxels
  glm::dvec3 offset_{0.0};
  glm::dmat3 rotation_into_;
  glm::dvec3 spacing_into_;
};

// One axis of a trilinear stencil: the lower voxel, the step to the upper one (0 on a
// one-voxel axis) and the weight of the upper one. `p` is clamped into the grid first.
struct Stencil1d {
  int lower;
  int step;
  float upper_weight;
};
inline Stencil1d stencil_1d(double p, int size) {
  if (size <= 1) return {0, 0, 0.0f};
  p = std::clamp(p, 0.0, double(size - 1));
  const int lower = std::min(int(p), size - 2);  // p ≥ 0, so int() is floor()
  return {lower, 1, float(p - lower)};
}

// Trilinear interpolation at a continuous index; border values continue outside. Written as
// a weighted sum so that at whole-voxel positions the weights are exactly 0 and 1 and the
// result is the voxel value itself, bit for bit.
template <typename T>
T interpolate_clamped(const volume::Volume<T>& volume, const glm::dvec3& p) {
  const glm::ivec3 size = volume.geometry.size;
  const Stencil1d x = stencil_1d(p.x, size.x), y = stencil_1d(p.y, size.y),
                  z = stencil_1d(p.z, size.z);
  const std::size_t sx = std::size_t(x.step), sy = std::size_t(y.step) * size.x,
                    sz = std::size_t(z.step) * size.x * size.y;
  const T* v = volume.voxels.data() + volume.geometry.index(x.lower, y.lower, z.lower);
  const float wx = x.upper_weight, wy = y.upper_weight, wz = z.upper_weight;
  const T c00 = (1 - wx) * v[0] + wx * v[sx];
  const T c10 = (1 - wx) * v[sy] + wx * v[sy + sx];
  const T c01 = (1 - wx) * v[sz] + wx * v[sz + sx];
  const T c11 = (1 - wx) * v[sz + sy] + wx * v[sz + sy + sx];
  return (1 - wz) * ((1 - wy) * c00 + wy * c10) + wz * ((1 - wy) * c01 + wy * c11);
}

// True where an image has a value: within half a voxel of the outermost voxel centres.
inline bool inside(const glm::ivec3& size, const glm::dvec3& p) {
  return p.x >= -0.5 && p.y >= -0.5 && p.z >= -0.5 && p.x <= size.x - 0.5 && p.y <= size.y - 0.5 &&
         p.z <= size.z - 0.5;
}

// The value of the nearest voxel, `outside` beyond the grid.
template <typename T>
T nearest(const volume::Volume<T>& volume, const glm::dvec3& p, const T& outside) {
  const int i = int(std::floor(p.x + 0.5)), j = int(std::floor(p.y + 0.5)),
            k = int(std::floor(p.z + 0.5));
  if (!volume.geometry.contains(i, j, k)) return outside;
  return volume.at(i, j, k);
}

}  // namespace tidal::motion::detail
