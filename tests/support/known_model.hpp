// A patient package whose model coefficients are known in closed form and differ in every
// voxel and component, so that a test can compute a1·v + a2·v' + a3 by itself and check a
// published field against it, whatever the grid.
#pragma once

#include <glm/glm.hpp>

#include "volume/patient.hpp"

namespace tidal::testing {

inline glm::vec3 a1_at(int i, int j, int k) {
  return {0.01f * i, -0.02f * j, 0.005f * (k + 1)};
}
inline glm::vec3 a2_at(int i, int j, int k) {
  return {0.001f * (j + k), 0.002f * i, -0.003f * k};
}
inline glm::vec3 a3_at(int i, int j, int k) {
  return {0.5f * k - 1.0f, 0.25f * i, 0.125f * (i + j)};
}

// A CT of air and empty labels on `g`, with the coefficients above when `with_model`; the
// caller sets the metadata (training range, phases, provenance).
inline volume::PatientPackage known_model_package(const volume::Geometry& g,
                                                  bool with_model = true) {
  volume::PatientPackage patient;
  patient.ct = volume::Image(g, -1000.0f);
  patient.labels = volume::Labels(g);
  if (!with_model) return patient;
  patient.a1.emplace(g);
  patient.a2.emplace(g);
  patient.a3.emplace(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        patient.a1->at(i, j, k) = a1_at(i, j, k);
        patient.a2->at(i, j, k) = a2_at(i, j, k);
        patient.a3->at(i, j, k) = a3_at(i, j, k);
      }
  return patient;
}

}  // namespace tidal::testing
