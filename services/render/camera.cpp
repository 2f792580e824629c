#include "services/render/camera.hpp"

#include <cmath>
#include <glm/gtc/matrix_transform.hpp>

namespace tidal::services::render {

namespace {
constexpr double kUp[3] = {0, 0, 1};  // superior
}

glm::dvec3 Camera::forward() const {
  const double a = glm::radians(azimuth_deg), e = glm::radians(elevation_deg);
  // Azimuth 0 stands anterior (-y) and looks posterior (+y); 90 stands left (+x).
  return glm::dvec3(-std::sin(a) * std::cos(e), std::cos(a) * std::cos(e), -std::sin(e));
}

glm::dvec3 Camera::right() const {
  const glm::dvec3 f = forward();
  glm::dvec3 r = glm::cross(f, glm::dvec3(kUp[0], kUp[1], kUp[2]));
  if (glm::length(r) < 1e-9) {  // looking straight up or down: the azimuth decides
    const double a = glm::radians(azimuth_deg);
    r = glm::dvec3(std::cos(a), std::sin(a), 0.0);
  }
  return glm::normalize(r);
}

glm::dvec3 Camera::up() const {
  return glm::cross(right(), forward());
}

EyeView eye_view(const Camera& camera, const StereoRig& rig, Eye eye, int width, int height) {
  const double side = eye == Eye::left ? -1.0 : eye == Eye::right ? 1.0 : 0.0;
  const double half_separation = 0.5 * rig.eye_separation_mm * side;
  const double convergence = rig.convergence_mm > 0 ? rig.convergence_mm : camera.distance_mm;
  EyeView view;
  view.width = width;
  view.height = height;
  view.position_mm = camera.position_mm() + camera.right() * half_separation;
  // Parallel axes (no toe-in): each eye looks along the camera's forward direction.
  view.view = glm::lookAt(view.position_mm, view.position_mm + camera.forward(), camera.up());
  const double n = camera.near_mm;
  const double top = n * std::tan(0.5 * glm::radians(camera.fov_y_deg));
  const double half_width = top * double(width) / double(height);
  // The frustum shifts against the eye's offset so that both meet on the convergence plane.
  const double shift = half_separation * n / convergence;
  view.projection =
      glm::frustum(-half_width - shift, half_width - shift, -top, top, n, camera.far_mm);
  return view;
}

Ray EyeView::ray_through(double x, double y) const {
  const glm::dvec4 ndc(2.0 * (x + 0.5) / width - 1.0, 1.0 - 2.0 * (y + 0.5) / height, -1.0, 1.0);
  const glm::dvec4 near = glm::inverse(projection * view) * ndc;
  return {position_mm, glm::normalize(glm::dvec3(near) / near.w - position_mm)};
}

glm::dvec3 EyeView::project(const glm::dvec3& xyz_mm) const {
  const glm::dvec4 eye = view * glm::dvec4(xyz_mm, 1.0);
  const glm::dvec4 clip = projection * eye;
  const glm::dvec2 ndc = glm::dvec2(clip) / clip.w;
  return {(ndc.x + 1.0) * 0.5 * width - 0.5, (1.0 - ndc.y) * 0.5 * height - 0.5, -eye.z};
}

}  // namespace tidal::services::render
