// A grid of values with its geometry: a CT (HU), a label map, or a displacement field.
#pragma once

#include <glm/glm.hpp>
#include <vector>

#include "volume/geometry.hpp"

namespace tidal::volume {

template <typename T>
struct Volume {
  Geometry geometry;
  std::vector<T> voxels;  // geometry.voxel_count() values, i fastest

  Volume() = default;
  explicit Volume(const Geometry& g, const T& fill = T{})
      : geometry(g), voxels(g.voxel_count(), fill) {}

  T& at(int i, int j, int k) { return voxels[geometry.index(i, j, k)]; }
  const T& at(int i, int j, int k) const { return voxels[geometry.index(i, j, k)]; }
};

using Image = Volume<float>;                  // CT values in HU (or any scalar)
using Labels = Volume<std::int32_t>;          // label ids, see labels.json; 0 is background
using DisplacementField = Volume<glm::vec3>;  // u(x) in mm, LPS: x maps to x + u(x)

}  // namespace tidal::volume
