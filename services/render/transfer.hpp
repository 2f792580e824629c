// What each tissue looks like: a colour and an opacity per label (keyed by the label names of
// labels.json, docs/phantom.md), and the CT window that shades it. The GPU shader and the CPU
// reference (reference.hpp) read the same table.
//
//   render::TransferFunction look = render::default_transfer();
//   look.set("liver", {.colour = {0.7, 0.3, 0.2}, .opacity_mm = 0.08});
//   look.window = render::window_preset("liver").value();
//   const glm::vec4 rgba = look.sample(label, hu, step_mm);   // opacity for that step
//
// Plain data: any thread may read a table.
#pragma once

#include <array>
#include <cstdint>
#include <glm/glm.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace tidal::services::render {

struct LabelStyle {
  glm::vec3 colour{1.0f};   // linear 0..1
  float opacity_mm = 0.0f;  // opacity gathered per mm of this tissue (0: invisible)
};

// A CT window: values from level - width/2 (dark) to level + width/2 (bright), in HU.
struct CtWindow {
  float level_hu = 40;
  float width_hu = 400;
  // 0..1 across the window.
  float at(float hu) const;
};

struct WindowPreset {
  std::string_view name;
  CtWindow window;
};
// abdomen (40/400, the default), liver (80/150), lung (-600/1500), bone (500/2000).
const std::vector<WindowPreset>& window_presets();
std::optional<CtWindow> window_preset(std::string_view name);

class TransferFunction {
 public:
  static constexpr std::int32_t kLabels = 256;  // label ids 0 … 255; others read as 0
  TransferFunction() = default;

  // The style of a label name of labels.json; false for a name no label has.
  bool set(std::string_view name, const LabelStyle& style);
  void set(std::int32_t label, const LabelStyle& style) { styles_[std::size_t(label)] = style; }
  const LabelStyle& at(std::int32_t label) const {
    return styles_[label >= 0 && label < kLabels ? std::size_t(label) : 0];
  }
  // Opacity of one step of `step_mm` through `label`: 1 - (1 - opacity_mm)^step_mm.
  float step_opacity(std::int32_t label, float step_mm) const;
  // The colour (shaded by the CT window: 35 % at its bottom to 100 % at its top) and opacity
  // of one sample, as the shader computes it.
  glm::vec4 sample(std::int32_t label, float hu, float step_mm) const;

  CtWindow window;

 private:
  std::array<LabelStyle, kLabels> styles_{};
};

// The colours and opacities of docs/rendering.md for the phantom's labels (background and
// lungs nearly or fully clear, bone opaque); labels without a row of their own look like body.
TransferFunction default_transfer();

// The label id of a name of labels.json ("liver"), nothing for an unknown name.
std::optional<std::int32_t> label_named(std::string_view name);
// The name of a label id ("liver"), "label N" for an id without a name.
std::string label_name(std::int32_t label);

}  // namespace tidal::services::render
