#include "services/render/stereo.hpp"

#include <array>
#include <utility>

namespace tidal::services::render {

namespace {
constexpr std::array<std::pair<StereoMode, std::string_view>, 6> kNames{{
    {StereoMode::mono, "mono"},
    {StereoMode::side_by_side, "side-by-side"},
    {StereoMode::top_bottom, "top-bottom"},
    {StereoMode::anaglyph, "anaglyph"},
    {StereoMode::interlaced, "interlaced"},
    {StereoMode::quad, "quad"},
}};
}  // namespace

std::optional<StereoMode> stereo_mode_named(std::string_view name) {
  for (const auto& [mode, mode_name] : kNames)
    if (mode_name == name) return mode;
  return std::nullopt;
}

std::string_view name_of(StereoMode mode) {
  for (const auto& [each, name] : kNames)
    if (each == mode) return name;
  return "?";
}

std::string stereo_mode_names() {
  std::string names;
  for (const auto& [mode, name] : kNames) names += (names.empty() ? "" : " | ") + std::string(name);
  return names;
}

std::vector<Eye> eyes_of(StereoMode mode) {
  if (mode == StereoMode::mono) return {Eye::centre};
  return {Eye::left, Eye::right};
}

glm::ivec2 picture_size(StereoMode mode, glm::ivec2 eye_size) {
  switch (mode) {
    case StereoMode::side_by_side:
      return {2 * eye_size.x, eye_size.y};
    case StereoMode::top_bottom:
      return {eye_size.x, 2 * eye_size.y};
    default:
      return eye_size;
  }
}

}  // namespace tidal::services::render
