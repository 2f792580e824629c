// How the two eyes reach the viewer (docs/rendering.md "Stereo"): which eyes a mode renders,
// and the size of the picture it makes from eyes of a given size.
#pragma once

#include <glm/glm.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "services/render/camera.hpp"

namespace tidal::services::render {

enum class StereoMode {
  mono,          // one centre eye
  side_by_side,  // left eye on the left half (headsets, projector pairs)
  top_bottom,    // left eye on the top half
  anaglyph,      // red: left eye's grey, cyan: right eye's colour (red-cyan glasses)
  interlaced,    // rows from the top: even left, odd right (passive polarised monitors)
  quad,          // quad-buffered: GL_BACK_LEFT and GL_BACK_RIGHT (a stereo visual, shutters)
};

std::optional<StereoMode> stereo_mode_named(std::string_view name);
std::string_view name_of(StereoMode mode);
// "mono | side-by-side | top-bottom | anaglyph | interlaced | quad" for help and errors.
std::string stereo_mode_names();

std::vector<Eye> eyes_of(StereoMode mode);
// The picture a mode makes of eyes of `eye_size` pixels (quad: one eye's size per buffer).
glm::ivec2 picture_size(StereoMode mode, glm::ivec2 eye_size);

}  // namespace tidal::services::render
