#include "services/render/reference.hpp"

#include <algorithm>
#include <cmath>

#include "volume/sampling.hpp"

namespace tidal::services::render {

namespace {

std::int32_t nearest_label(const volume::Labels& labels, const glm::dvec3& ijk) {
  const glm::ivec3 at(glm::floor(ijk + 0.5));  // as the shader rounds
  if (!labels.geometry.contains(at.x, at.y, at.z)) return 0;
  return labels.at(at.x, at.y, at.z);
}

}  // namespace

glm::vec4 cast_ray(const Patient& patient, const volume::DisplacementView& field,
                   const EyeView& eye, int x, int y, const RaySettings& settings) {
  const Ray ray = eye.ray_through(x, y);
  const std::optional<Span> span = ray_through_box(ray, patient.ct.geometry);
  if (!span) return glm::vec4(0.0f);
  const double step = settings.step_for(patient.ct.geometry);
  const double offset = first_sample_offset(std::uint32_t(x), std::uint32_t(y), settings);
  const volume::DisplacementView none;
  glm::vec3 colour(0.0f);
  float opacity = 0.0f;
  for (double n = offset;; n += 1.0) {
    const double t = span->enter_mm + n * step;
    if (t >= span->exit_mm || opacity >= settings.termination_opacity) break;
    const glm::dvec3 seen = ray.origin_mm + ray.direction * t;
    if (cut_away(settings.cut, seen)) continue;
    const glm::dvec3 reference = volume::displaced(settings.bent ? field : none, seen);
    const glm::dvec3 ijk = patient.ct.geometry.to_ijk(reference);
    const std::int32_t label = nearest_label(patient.labels, ijk);
    if (patient.look.at(label).opacity_mm <= 0.0f) continue;
    const float hu = volume::sample_linear_ijk(patient.ct, ijk);
    const glm::vec4 sample = patient.look.sample(label, hu, float(step));
    colour += (1.0f - opacity) * sample.a * glm::vec3(sample);
    opacity += (1.0f - opacity) * sample.a;
  }
  return glm::vec4(colour, opacity);
}

volume::Picture render_reference(const Patient& patient, const volume::DisplacementView& field,
                                 const EyeView& eye, const RaySettings& settings) {
  volume::Picture picture(eye.width, eye.height);
  const auto to_byte = [](float value) {
    return std::uint8_t(std::lround(std::clamp(value, 0.0f, 1.0f) * 255.0f));
  };
  for (int y = 0; y < eye.height; ++y)
    for (int x = 0; x < eye.width; ++x) {
      const glm::vec4 ray = cast_ray(patient, field, eye, x, y, settings);
      const glm::vec3 c = glm::vec3(ray) + (1.0f - ray.a) * settings.background;
      picture.at(x, y) = {to_byte(c.r), to_byte(c.g), to_byte(c.b)};
    }
  return picture;
}

}  // namespace tidal::services::render
