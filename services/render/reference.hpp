// The CPU reference ray caster: what the GPU should draw, computed plainly in double precision
// with the same camera (camera.hpp), sampling (rays.hpp), transfer function (transfer.hpp) and
// x ↦ x + u(x) (volume/displaced.hpp) as the shader. For tests; seconds per picture.
//
//   const volume::Picture expected =
//       render::render_reference({ct, labels, look}, volume::view_of(*field), eye, settings);
#pragma once

#include <glm/glm.hpp>

#include "services/render/camera.hpp"
#include "services/render/rays.hpp"
#include "services/render/transfer.hpp"
#include "volume/displaced.hpp"
#include "volume/picture.hpp"
#include "volume/volume.hpp"

namespace tidal::services::render {

// The reference patient as the renderer sees it (references: the data must outlive it).
struct Patient {
  const volume::Image& ct;
  const volume::Labels& labels;  // on the CT's grid
  const TransferFunction& look;
};

// One ray's colour (linear 0..1) and opacity, pixel (x, y) from the top left.
glm::vec4 cast_ray(const Patient& patient, const volume::DisplacementView& field,
                   const EyeView& eye, int x, int y, const RaySettings& settings);
// The eye's whole picture, colours rounded to 8 bits over the settings' background.
volume::Picture render_reference(const Patient& patient, const volume::DisplacementView& field,
                                 const EyeView& eye, const RaySettings& settings);

}  // namespace tidal::services::render
