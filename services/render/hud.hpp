// The heads-up display over the patient: the breathing curve of the last seconds against the
// model's training range, a warning while the model extrapolates, frame rate, the field's age,
// and the needle's depth, tissue and force. Drawn on the CPU (volume/picture.hpp's text), then
// laid over the frame by the renderer.
#pragma once

#include <deque>
#include <string>

#include "volume/picture.hpp"

namespace tidal::services::render {

struct BreathingPoint {
  double time_s = 0;  // seconds, any origin (the field's stamp)
  double volume_ml = 0;
};

struct HudState {
  std::deque<BreathingPoint> breathing;         // oldest first
  double volume_min_ml = 0, volume_max_ml = 0;  // the model's training range
  bool extrapolated = false;                    // the newest field's FLAG_EXTRAPOLATED
  bool have_field = false;
  double field_age_ms = 0;
  double fps = 0;
  bool have_needle = false;
  double depth_mm = 0;
  std::string tissue;
  double force_n = 0;
  std::string window;  // the CT window preset or "level/width"
};

inline constexpr double kHudSeconds = 10;  // the breathing curve's length
inline constexpr int kHudWidth = 300, kHudHeight = 132;
inline constexpr volume::Rgb kHudWarning{220, 30, 30};  // the extrapolation banner and frame

// The HUD as a kHudWidth × kHudHeight picture.
volume::Picture draw_hud(const HudState& state);
// Keeps the last kHudSeconds of the curve after adding a point.
void add_breathing(HudState& state, BreathingPoint point);

}  // namespace tidal::services::render
