#include "services/render/rays.hpp"

#include <algorithm>
#include <limits>

namespace tidal::services::render {

double RaySettings::step_for(const volume::Geometry& ct) const {
  if (step_mm > 0) return step_mm;
  return std::min({ct.spacing_mm.x, ct.spacing_mm.y, ct.spacing_mm.z});
}

std::uint32_t hash32(std::uint32_t x) {  // Wellons' lowbias32: cheap, well mixed, GLSL-friendly
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

float first_sample_offset(std::uint32_t x, std::uint32_t y, const RaySettings& settings) {
  if (!settings.jitter) return 0.5f;
  const std::uint32_t h = hash32(x + hash32(y + hash32(settings.jitter_seed)));
  return float(h >> 8) * (1.0f / 16777216.0f);
}

std::optional<Span> ray_through_box(const Ray& ray, const volume::Geometry& ct) {
  const glm::dvec3 origin = ct.to_ijk(ray.origin_mm);
  const glm::dvec3 step = ct.to_ijk(ray.origin_mm + ray.direction) - origin;  // ijk per mm
  double enter = 0, exit = std::numeric_limits<double>::infinity();
  for (int axis = 0; axis < 3; ++axis) {
    const double low = -0.5, high = ct.size[axis] - 0.5;
    if (std::abs(step[axis]) < 1e-12) {
      if (origin[axis] < low || origin[axis] > high) return std::nullopt;
      continue;
    }
    double a = (low - origin[axis]) / step[axis], b = (high - origin[axis]) / step[axis];
    if (a > b) std::swap(a, b);
    enter = std::max(enter, a);
    exit = std::min(exit, b);
  }
  if (enter >= exit) return std::nullopt;
  return Span{enter, exit};
}

}  // namespace tidal::services::render
