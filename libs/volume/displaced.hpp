// Where a point of the breathing patient lies in the reference: x ↦ x + u(x) (ARCHITECTURE §1,
// "what is seen is what is felt"). The haptics, the renderer's CPU reference and the tests map
// points with this one header; the renderer's GLSL mirrors it.
//
//   const volume::DisplacementView field = volume::view_of(*motion_field);  // no copy
//   const glm::dvec3 in_reference = volume::displaced(field, tip_xyz);
//   const std::int32_t label = volume::sample_nearest(labels, in_reference, 0);
//
// u is trilinear on the field's own grid (spacing, origin, direction: LPS mm), border voxels
// repeating outside it, as volume/sampling.hpp samples every field. Nothing here allocates,
// locks or throws: any thread, any hot path.
#pragma once

#include <cstddef>
#include <glm/glm.hpp>

#include "volume/geometry.hpp"
#include "volume/sampling.hpp"

namespace tidal::volume {

// A displacement grid that lives elsewhere (a MotionField in shared memory): its geometry and
// 3 floats per voxel (x, y, z in mm, LPS), i fastest. The floats must outlive the view.
struct DisplacementView {
  Geometry geometry;
  const float* displacement_mm = nullptr;
};

// The view of a MotionField-shaped message (size, spacing_mm, origin_mm, direction row-major,
// displacement_mm), or of anything with those members. Empty (null displacement) when the
// message holds fewer values than its size says.
template <typename Field>
DisplacementView view_of(const Field& field) {
  DisplacementView view;
  for (int axis = 0; axis < 3; ++axis) {
    view.geometry.size[axis] = int(field.size[axis]);
    view.geometry.spacing_mm[axis] = field.spacing_mm[axis];
    view.geometry.origin_mm[axis] = field.origin_mm[axis];
  }
  for (int row = 0; row < 3; ++row)
    for (int column = 0; column < 3; ++column)
      view.geometry.direction[column][row] = field.direction[row * 3 + column];  // glm: columns
  if (field.displacement_mm.size() >= 3 * view.geometry.voxel_count() &&
      view.geometry.voxel_count() > 0)
    view.displacement_mm = field.displacement_mm.data();
  return view;
}

// u(x) in mm at the physical point `xyz` (mm, LPS); zero for an empty view.
inline glm::dvec3 displacement_at(const DisplacementView& field, const glm::dvec3& xyz) {
  if (field.displacement_mm == nullptr) return glm::dvec3(0.0);
  // A voxel's 3 floats read as one glm::vec3, so that the one trilinear kernel serves.
  static_assert(sizeof(glm::vec3) == 3 * sizeof(float) && alignof(glm::vec3) == alignof(float));
  const auto* voxels = reinterpret_cast<const glm::vec3*>(field.displacement_mm);
  return glm::dvec3(sample_linear_ijk(field.geometry, voxels, field.geometry.to_ijk(xyz)));
}

// x + u(x): where the tissue seen at `xyz` lies in the reference image.
inline glm::dvec3 displaced(const DisplacementView& field, const glm::dvec3& xyz) {
  return xyz + displacement_at(field, xyz);
}

}  // namespace tidal::volume
