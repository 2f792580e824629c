#include "services/render/hud.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <glm/glm.hpp>

namespace tidal::services::render {

namespace {

constexpr volume::Rgb kPanel{18, 20, 26}, kText{230, 232, 236}, kRange{34, 78, 48},
    kCurve{120, 200, 255};
constexpr int kCurveTop = 22, kCurveHeight = 48, kMargin = 8;

void fill(volume::Picture& picture, int x0, int y0, int x1, int y1, volume::Rgb colour) {
  for (int y = std::max(y0, 0); y < std::min(y1, picture.height); ++y)
    for (int x = std::max(x0, 0); x < std::min(x1, picture.width); ++x) picture.at(x, y) = colour;
}

// The curve over the training range: the range fills the middle 60 % of the plot's height.
void draw_curve(volume::Picture& picture, const HudState& state) {
  const double low = state.volume_min_ml, high = std::max(state.volume_max_ml, low + 1.0);
  const double pad = 0.33 * (high - low);
  const auto row = [&](double volume_ml) {
    const double f = (volume_ml - (low - pad)) / (high - low + 2 * pad);
    return kCurveTop + kCurveHeight - 1 -
           int(std::lround(std::clamp(f, 0.0, 1.0) * (kCurveHeight - 1)));
  };
  const int plot_width = kHudWidth - 2 * kMargin;
  fill(picture, kMargin, row(high), kMargin + plot_width, row(low) + 1, kRange);
  if (state.breathing.empty()) return;
  const double now = state.breathing.back().time_s;
  bool first = true;
  glm::ivec2 previous{0};
  for (const BreathingPoint& point : state.breathing) {
    const glm::ivec2 at{
        kMargin + int(std::lround((1.0 - (now - point.time_s) / kHudSeconds) * (plot_width - 1))),
        row(point.volume_ml)};
    const glm::ivec2 from = first ? at : previous;
    // A line from the previous point: per column x, the rows between its y and the one before.
    const auto y_at = [&](int x) {
      const double f = at.x == from.x ? 1.0 : double(x - from.x) / double(at.x - from.x);
      return int(std::lround(from.y + f * (at.y - from.y)));
    };
    for (int x = from.x; x <= at.x; ++x) {
      const int y = y_at(x), before = x == from.x ? from.y : y_at(x - 1);
      fill(picture, x, std::min(y, before), x + 1, std::max(y, before) + 2, kCurve);
    }
    previous = at;
    first = false;
  }
}

}  // namespace

void add_breathing(HudState& state, BreathingPoint point) {
  state.breathing.push_back(point);
  while (!state.breathing.empty() && state.breathing.front().time_s < point.time_s - kHudSeconds)
    state.breathing.pop_front();
}

volume::Picture draw_hud(const HudState& state) {
  volume::Picture picture(kHudWidth, kHudHeight, kPanel);
  const volume::TextStyle text{.size_px = 12, .colour = kText};
  volume::draw_text(picture, kMargin, 15,
                    fmt::format("breathing {:.0f} s · trained {:.0f}–{:.0f} ml", kHudSeconds,
                                state.volume_min_ml, state.volume_max_ml),
                    text);
  draw_curve(picture, state);
  const std::string field = state.have_field
                                ? fmt::format("field age {:.0f} ms", state.field_age_ms)
                                : std::string("no field: reference anatomy");
  const std::string fps = state.fps > 0 ? fmt::format("{:.1f} fps", state.fps) : "first frame";
  volume::draw_text(picture, kMargin, 86, fmt::format("{} · {} · {}", fps, field, state.window),
                    text);
  const std::string needle = state.have_needle
                                 ? fmt::format("needle {:.1f} mm deep · {} · {:.2f} N",
                                               state.depth_mm, state.tissue, state.force_n)
                                 : std::string("no needle");
  volume::draw_text(picture, kMargin, 102, needle, text);
  if (state.extrapolated) {  // a red banner and frame: the model is outside what it was fitted on
    fill(picture, 0, 108, kHudWidth, kHudHeight, kHudWarning);
    for (int t = 0; t < 3; ++t) {
      fill(picture, 0, t, kHudWidth, t + 1, kHudWarning);
      fill(picture, 0, kHudHeight - 1 - t, kHudWidth, kHudHeight - t, kHudWarning);
      fill(picture, t, 0, t + 1, kHudHeight, kHudWarning);
      fill(picture, kHudWidth - 1 - t, 0, kHudWidth - t, kHudHeight, kHudWarning);
    }
    volume::draw_text(picture, kMargin, 125, "EXTRAPOLATING: outside the training range",
                      {.size_px = 11, .colour = {255, 255, 255}, .bold = true});
  }
  return picture;
}

}  // namespace tidal::services::render
