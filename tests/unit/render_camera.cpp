// The orbit camera and the stereo rig's off-axis frusta (services/render/camera.hpp): parallax
// sign before, on and behind the convergence plane, rays through pixels, the picture's sides.
#include "services/render/camera.hpp"

#include <gtest/gtest.h>

namespace tidal::services::render {
namespace {

TEST(Camera, LooksFromAnteriorWithThePatientsRightOnThePictureLeft) {
  const Camera camera{.target_mm = {0, 0, 0}, .distance_mm = 500};
  EXPECT_NEAR(camera.position_mm().y, -500, 1e-9);
  const EyeView eye = eye_view(camera, {}, Eye::centre, 200, 100);
  const glm::dvec3 centre = eye.project({0, 0, 0});
  EXPECT_NEAR(centre.x, 99.5, 1e-9);  // the middle of 200 pixel centres 0 … 199
  EXPECT_NEAR(centre.y, 49.5, 1e-9);
  EXPECT_NEAR(centre.z, 500, 1e-9);
  EXPECT_GT(eye.project({50, 0, 0}).x, centre.x);  // +x is the patient's left
  EXPECT_LT(eye.project({0, 0, 50}).y, centre.y);  // superior is up
}

TEST(Camera, RaysThroughPixelsHitWhatProjectsThere) {
  const Camera camera{
      .target_mm = {10, 20, -30}, .distance_mm = 400, .azimuth_deg = 35, .elevation_deg = -20};
  for (const Eye which : {Eye::left, Eye::centre, Eye::right}) {
    const EyeView eye = eye_view(camera, {.eye_separation_mm = 70}, which, 160, 120);
    const glm::dvec3 point{40, -15, 5};
    const glm::dvec3 pixel = eye.project(point);
    const Ray ray = eye.ray_through(pixel.x, pixel.y);
    const glm::dvec3 to_point = glm::normalize(point - ray.origin_mm);
    EXPECT_NEAR(glm::dot(to_point, ray.direction), 1.0, 1e-12);
  }
}

// x in the right eye minus x in the left eye: 0 on the convergence plane, > 0 behind it.
double parallax(const Camera& camera, const StereoRig& rig, const glm::dvec3& point) {
  const EyeView left = eye_view(camera, rig, Eye::left, 256, 256);
  const EyeView right = eye_view(camera, rig, Eye::right, 256, 256);
  return right.project(point).x - left.project(point).x;
}

TEST(Camera, StereoParallaxIsZeroOnTheConvergencePlaneAndChangesSignThere) {
  const Camera camera{.target_mm = {0, 0, 0}, .distance_mm = 600};
  const StereoRig rig{.eye_separation_mm = 64, .convergence_mm = 500};
  // The convergence plane lies 500 mm in front of the eyes: y = -100.
  EXPECT_NEAR(parallax(camera, rig, {30, -100, 20}), 0.0, 1e-9);
  EXPECT_GT(parallax(camera, rig, {30, 50, 20}), 1.0);     // behind: uncrossed
  EXPECT_LT(parallax(camera, rig, {30, -250, 20}), -1.0);  // before: crossed
  // Without a convergence distance the target's plane has none.
  EXPECT_NEAR(parallax(camera, {.eye_separation_mm = 64}, {-40, 0, 10}), 0.0, 1e-9);
}

TEST(Camera, EyesSitHalfTheSeparationEitherSideAlongThePicturesRight) {
  const Camera camera{.distance_mm = 600, .azimuth_deg = 90};  // from the patient's left
  EXPECT_NEAR(camera.position_mm().x, 600, 1e-9);
  const EyeView left = eye_view(camera, {.eye_separation_mm = 60}, Eye::left, 64, 64);
  const EyeView right = eye_view(camera, {.eye_separation_mm = 60}, Eye::right, 64, 64);
  EXPECT_NEAR(glm::distance(left.position_mm, right.position_mm), 60, 1e-9);
  EXPECT_NEAR(glm::dot(right.position_mm - left.position_mm, camera.right()), 60, 1e-9);
}

}  // namespace
}  // namespace tidal::services::render
