#include "services/render/transfer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "motion/phantom.hpp"

namespace tidal::services::render {

float CtWindow::at(float hu) const {
  return std::clamp((hu - (level_hu - 0.5f * width_hu)) / width_hu, 0.0f, 1.0f);
}

const std::vector<WindowPreset>& window_presets() {
  static const std::vector<WindowPreset> presets{
      {"abdomen", {40, 400}}, {"liver", {80, 150}}, {"lung", {-600, 1500}}, {"bone", {500, 2000}}};
  return presets;
}

std::optional<CtWindow> window_preset(std::string_view name) {
  for (const WindowPreset& preset : window_presets())
    if (preset.name == name) return preset.window;
  return std::nullopt;
}

bool TransferFunction::set(std::string_view name, const LabelStyle& style) {
  const std::optional<std::int32_t> label = label_named(name);
  if (!label) return false;
  set(*label, style);
  return true;
}

float TransferFunction::step_opacity(std::int32_t label, float step_mm) const {
  const float opacity = std::clamp(at(label).opacity_mm, 0.0f, 1.0f);
  return 1.0f - std::pow(1.0f - opacity, step_mm);
}

glm::vec4 TransferFunction::sample(std::int32_t label, float hu, float step_mm) const {
  const float shade = 0.35f + 0.65f * window.at(hu);
  return glm::vec4(at(label).colour * shade, step_opacity(label, step_mm));
}

TransferFunction default_transfer() {
  using motion::Tissue;
  TransferFunction look;
  const LabelStyle body{{0.85f, 0.62f, 0.52f}, 0.004f};
  for (std::int32_t label = 1; label < TransferFunction::kLabels; ++label) look.set(label, body);
  const auto style = [&](Tissue tissue, glm::vec3 colour, float opacity_mm) {
    look.set(std::int32_t(tissue), LabelStyle{colour, opacity_mm});
  };
  style(Tissue::background, {0, 0, 0}, 0.0f);
  style(Tissue::lung_left, {0.55f, 0.65f, 0.85f}, 0.0015f);
  style(Tissue::lung_right, {0.55f, 0.65f, 0.85f}, 0.0015f);
  style(Tissue::liver, {0.72f, 0.30f, 0.22f}, 0.06f);
  style(Tissue::tumour, {0.95f, 0.85f, 0.20f}, 0.30f);
  style(Tissue::ribs, {0.95f, 0.93f, 0.86f}, 0.25f);
  style(Tissue::spine, {0.95f, 0.93f, 0.86f}, 0.25f);
  style(Tissue::sternum, {0.95f, 0.93f, 0.86f}, 0.25f);
  style(Tissue::heart, {0.80f, 0.15f, 0.18f}, 0.05f);
  style(Tissue::kidney_left, {0.60f, 0.25f, 0.45f}, 0.06f);
  style(Tissue::kidney_right, {0.60f, 0.25f, 0.45f}, 0.06f);
  style(Tissue::spleen, {0.55f, 0.20f, 0.35f}, 0.06f);
  style(Tissue::stomach, {0.80f, 0.70f, 0.55f}, 0.03f);
  style(Tissue::aorta, {0.90f, 0.10f, 0.10f}, 0.10f);
  return look;
}

std::optional<std::int32_t> label_named(std::string_view name) {
  for (const auto& [tissue, tissue_name] : motion::tissue_names())
    if (tissue_name == name) return std::int32_t(tissue);
  return std::nullopt;
}

std::string label_name(std::int32_t label) {
  for (const auto& [tissue, tissue_name] : motion::tissue_names())
    if (std::int32_t(tissue) == label) return std::string(tissue_name);
  return fmt::format("label {}", label);
}

}  // namespace tidal::services::render
