// From a haptic device's frame to the patient's (mm, LPS), and forces back: docs/haptics.md
// "Calibration". x_patient = R · (scale · x_device) + t; a force in the patient's frame goes to
// the device as Rᵀ · f (the scale is a length's, not a force's).
#pragma once

#include <cmath>
#include <glm/glm.hpp>
#include <string>

namespace tidal::haptic {

struct Calibration {
  glm::dmat3 rotation{1.0};  // columns: the device's x, y, z axes in the patient (LPS)
  glm::dvec3 translation_mm{0.0};
  double scale = 1.0;  // patient mm per device mm (a small device can reach a big patient)

  glm::dvec3 to_patient(const glm::dvec3& device_mm) const {
    return rotation * (device_mm * scale) + translation_mm;
  }
  glm::dvec3 force_to_device(const glm::dvec3& patient_n) const {
    return glm::transpose(rotation) * patient_n;
  }
};

// Empty when `rotation` is a proper rotation (orthonormal columns within 1e-6, determinant +1);
// otherwise what is wrong, for a configuration error.
inline std::string rotation_problem(const glm::dmat3& rotation) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      const double dot = glm::dot(rotation[a], rotation[b]);
      if (!std::isfinite(dot) || std::abs(dot - (a == b ? 1.0 : 0.0)) > 1e-6)
        return "is not orthonormal (each column a unit vector, the columns at right angles)";
    }
  if (glm::determinant(rotation) < 0) return "is a reflection (determinant -1), not a rotation";
  return {};
}

}  // namespace tidal::haptic
