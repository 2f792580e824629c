// The viewer: an orbit camera around a point of the patient and a stereo rig with parallel eye
// axes and off-axis (asymmetric) frusta, so that points on the convergence plane show no
// parallax, points behind it positive (uncrossed) and points before it negative parallax.
//
//   render::Camera camera{.target_mm = centre, .distance_mm = 600};
//   const render::EyeView left = render::eye_view(camera, {.eye_separation_mm = 64}, Eye::left,
//                                                 256, 256);
//   const render::Ray ray = left.ray_through(x, y);   // pixel (x, y) from the top left
//
// Patient coordinates are mm, LPS (+x left, +y posterior, +z superior). Azimuth 0, elevation 0
// looks from anterior with superior up, the patient's right on the picture's left (as
// radiologists view a patient). Plain maths: any thread.
#pragma once

#include <glm/glm.hpp>
#include <string>

namespace tidal::services::render {

struct Camera {
  glm::dvec3 target_mm{0.0};  // the orbit centre: what the camera looks at
  double distance_mm = 700;   // from the target to the centre between the eyes
  double azimuth_deg = 0;     // about the patient's axis (+z); 90 looks from the patient's left
  double elevation_deg = 0;   // above the axial plane; 90 looks down from superior
  double fov_y_deg = 30;      // vertical field of view of each eye
  double near_mm = 10, far_mm = 5000;

  // Unit vectors: where the camera looks, and the picture's right and up in the patient.
  glm::dvec3 forward() const;
  glm::dvec3 right() const;
  glm::dvec3 up() const;
  glm::dvec3 position_mm() const { return target_mm - forward() * distance_mm; }
};

struct StereoRig {
  double eye_separation_mm = 64;  // interpupillary distance
  double convergence_mm = 0;      // distance of the zero-parallax plane; 0: the camera distance
};

enum class Eye { centre, left, right };

// A ray in patient space: origin (the eye) and unit direction.
struct Ray {
  glm::dvec3 origin_mm{0.0};
  glm::dvec3 direction{0.0, 1.0, 0.0};
};

// One eye's matrices (OpenGL conventions: view, then projection to clip space) and picture.
struct EyeView {
  glm::dmat4 view{1.0};
  glm::dmat4 projection{1.0};
  glm::dvec3 position_mm{0.0};
  int width = 0, height = 0;

  // The ray through the centre of pixel (x, y), counted from the top left.
  Ray ray_through(double x, double y) const;
  // Where a patient point lands in the picture (pixels from the top left; depth: its distance
  // along the view axis in mm). Points behind the eye have depth <= 0.
  glm::dvec3 project(const glm::dvec3& xyz_mm) const;
};

EyeView eye_view(const Camera& camera, const StereoRig& rig, Eye eye, int width, int height);

}  // namespace tidal::services::render
