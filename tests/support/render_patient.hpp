// The phantom patient the renderer's tests draw: a 64³ CT and labels of patient 1 at maximum
// inhalation (the reference) and its true motion fields on a coarser 32³ grid, so that a test
// knows where every organ is and how it moves (motion/phantom.hpp).
#pragma once

#include <glm/glm.hpp>
#include <vector>

#include "motion/phantom.hpp"
#include "volume/displaced.hpp"
#include "volume/volume.hpp"

namespace tidal::testing {

inline volume::Geometry render_grid(int n) {
  volume::Geometry g;
  g.size = glm::ivec3(n);
  g.spacing_mm = glm::dvec3(352.0 / n);  // the trunk, 352 mm a side
  g.origin_mm = glm::dvec3(-0.5 * (n - 1) * g.spacing_mm.x);
  return g;
}

struct RenderPatient {
  motion::Patient patient = motion::Patient::from_seed(1);
  motion::BreathingState inhale{patient.breathing.tidal_volume_ml, 0};
  motion::BreathingState exhale{0, 0};
  volume::Image ct;
  volume::Labels labels;
  motion::Phantom coarse{patient, render_grid(32), inhale};

  explicit RenderPatient(int n = 64) {
    const motion::Phantom fine(patient, render_grid(n), inhale);
    motion::Phantom::Frame reference = fine.frame(inhale);
    ct = std::move(reference.ct);
    labels = std::move(reference.labels);
  }

  // The true field at `state` on the 32³ grid, as a MotionField's floats.
  struct Field {
    volume::Geometry geometry;
    std::vector<float> values;
    volume::DisplacementView view() const { return {geometry, values.data()}; }
  };
  Field field(motion::BreathingState state) const {
    Field field{coarse.grid(), {}};
    for (const glm::vec3& u : coarse.field(state).voxels)
      field.values.insert(field.values.end(), {u.x, u.y, u.z});
    return field;
  }
};

}  // namespace tidal::testing
