// Values between voxel centres. Points are physical (xyz, mm); outside the grid, values are
// clamped to the border (fields) or `outside` (images), as plastimatch and ITK do by default.
#pragma once

#include <algorithm>
#include <cmath>
#include <glm/glm.hpp>

#include "volume/volume.hpp"

namespace tidal::volume {

// Trilinear interpolation at a continuous voxel index of `voxels` laid out on `g` (i fastest);
// border voxels repeat outside. For grids that live elsewhere than a Volume (a MotionField in
// shared memory: volume/displaced.hpp).
template <typename T>
T sample_linear_ijk(const Geometry& g, const T* voxels, const glm::dvec3& ijk) {
  const glm::dvec3 upper = glm::dvec3(g.size - 1);
  const glm::dvec3 p = glm::clamp(ijk, glm::dvec3(0.0), upper);
  const glm::ivec3 base = glm::min(glm::ivec3(glm::floor(p)), glm::max(g.size - 2, glm::ivec3(0)));
  const glm::dvec3 f = p - glm::dvec3(base);
  const glm::ivec3 step = glm::min(glm::ivec3(1), g.size - 1);  // 0 along a one-voxel axis
  const std::size_t sx = static_cast<std::size_t>(step.x);
  const std::size_t sy = static_cast<std::size_t>(step.y) * g.size.x;
  const std::size_t sz = static_cast<std::size_t>(step.z) * g.size.x * g.size.y;
  const T* v = voxels + g.index(base.x, base.y, base.z);
  const float fx = static_cast<float>(f.x), fy = static_cast<float>(f.y),
              fz = static_cast<float>(f.z);
  const T c00 = v[0] + (v[sx] - v[0]) * fx;
  const T c10 = v[sy] + (v[sy + sx] - v[sy]) * fx;
  const T c01 = v[sz] + (v[sz + sx] - v[sz]) * fx;
  const T c11 = v[sz + sy] + (v[sz + sy + sx] - v[sz + sy]) * fx;
  const T c0 = c00 + (c10 - c00) * fy;
  const T c1 = c01 + (c11 - c01) * fy;
  return c0 + (c1 - c0) * fz;
}

// Trilinear interpolation at a continuous voxel index; border voxels repeat outside.
template <typename T>
T sample_linear_ijk(const Volume<T>& volume, const glm::dvec3& ijk) {
  return sample_linear_ijk(volume.geometry, volume.voxels.data(), ijk);
}

// Trilinear interpolation at a physical point; border voxels repeat outside.
template <typename T>
T sample_linear(const Volume<T>& volume, const glm::dvec3& xyz) {
  return sample_linear_ijk(volume, volume.geometry.to_ijk(xyz));
}

// Trilinear at a physical point, `outside` beyond half a voxel past the border.
template <typename T>
T sample_linear(const Volume<T>& volume, const glm::dvec3& xyz, const T& outside) {
  const glm::dvec3 ijk = volume.geometry.to_ijk(xyz);
  const glm::dvec3 upper = glm::dvec3(volume.geometry.size) - 0.5;
  if (glm::any(glm::lessThan(ijk, glm::dvec3(-0.5))) || glm::any(glm::greaterThan(ijk, upper)))
    return outside;
  return sample_linear_ijk(volume, ijk);
}

// The value of the nearest voxel (labels), `outside` beyond the grid.
template <typename T>
T sample_nearest(const Volume<T>& volume, const glm::dvec3& xyz, const T& outside) {
  const glm::ivec3 ijk = glm::ivec3(glm::round(volume.geometry.to_ijk(xyz)));
  if (!volume.geometry.contains(ijk.x, ijk.y, ijk.z)) return outside;
  return volume.at(ijk.x, ijk.y, ijk.z);
}

// ∂image/∂xyz at voxel (i, j, k) by central differences (one-sided at the border), in value
// per mm, LPS: the spacing and direction of the grid are applied.
inline glm::vec3 gradient_xyz(const Image& image, int i, int j, int k) {
  const Geometry& g = image.geometry;
  const int at[3] = {i, j, k};
  glm::dvec3 d_ijk(0.0);
  for (int axis = 0; axis < 3; ++axis) {
    int lo[3] = {i, j, k}, hi[3] = {i, j, k};
    lo[axis] = std::max(at[axis] - 1, 0);
    hi[axis] = std::min(at[axis] + 1, g.size[axis] - 1);
    if (hi[axis] == lo[axis]) continue;
    d_ijk[axis] = (image.at(hi[0], hi[1], hi[2]) - image.at(lo[0], lo[1], lo[2])) /
                  double(hi[axis] - lo[axis]);
  }
  return glm::vec3(g.direction * (d_ijk / g.spacing_mm));
}

}  // namespace tidal::volume
