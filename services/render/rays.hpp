// How a ray samples the breathing patient, shared by the GPU shader (shaders.cpp mirrors every
// formula here) and the CPU reference (reference.hpp): where samples fall along a ray, the
// seeded jitter of its first sample, the cut-away plane, and front-to-back compositing.
//
// Each sample at x (mm, where the patient is seen) reads the CT and labels at x + u(x)
// (volume/displaced.hpp): the ray is bent by the field, the volume is never warped.
#pragma once

#include <cstdint>
#include <glm/glm.hpp>
#include <optional>

#include "services/render/camera.hpp"
#include "volume/geometry.hpp"

namespace tidal::services::render {

// Removes what lies on the side its normal points to: dot(x - point, normal) > 0.
struct CutPlane {
  bool enabled = false;
  glm::dvec3 point_mm{0.0};
  glm::dvec3 normal{0.0, -1.0, 0.0};  // unit; the default removes what lies anterior of point
};

struct RaySettings {
  double step_mm = 0;   // distance between samples; 0: the CT's smallest spacing
  bool bent = true;     // false: straight rays (the reference anatomy, u ignored)
  bool jitter = false;  // first sample offset by a seeded hash of the pixel
  std::uint32_t jitter_seed = 0;
  float termination_opacity = 0.99f;  // early ray termination
  bool skipping = true;  // GPU only: empty-space skipping changes the speed, not the picture
  CutPlane cut{};
  glm::vec3 background{0.0f};

  double step_for(const volume::Geometry& ct) const;
};

// The offset of a pixel's first sample, in steps: 0.5 without jitter, else in [0, 1) from a
// hash of (x, y, seed) exact in float (24 bits), the same on the GPU.
float first_sample_offset(std::uint32_t x, std::uint32_t y, const RaySettings& settings);
std::uint32_t hash32(std::uint32_t value);

// Where a ray is inside the CT's box (voxel centres ± half a voxel): [enter, exit] in mm along
// the ray, enter >= 0; nothing when it misses.
struct Span {
  double enter_mm = 0, exit_mm = 0;
};
std::optional<Span> ray_through_box(const Ray& ray, const volume::Geometry& ct);

// Whether the cut-away plane removes a point.
inline bool cut_away(const CutPlane& cut, const glm::dvec3& xyz_mm) {
  return cut.enabled && glm::dot(xyz_mm - cut.point_mm, cut.normal) > 0.0;
}

}  // namespace tidal::services::render
