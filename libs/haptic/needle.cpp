#include "haptic/needle.hpp"

#include <algorithm>
#include <cmath>

namespace tidal::haptic {

namespace {

bool finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

}  // namespace

NeedleModel::NeedleModel(const TissueTable& tissues, const NeedleSettings& settings)
    : tissues_(tissues), settings_(settings) {
  const double length = glm::length(settings_.direction);
  settings_.direction = length > 0 ? settings_.direction / length : glm::dvec3(0, 1, 0);
}

void NeedleModel::reset() {
  layer_count_ = 0;
  in_patient_ = false;
  touching_ = false;
  deepest_cut_mm_ = 0;
  punctured_at_mm_ = -1;
  previous_depth_mm_ = 0;
  speed_mm_s_ = 0;
  ramp_elapsed_s_ = 0;
}

void NeedleModel::begin_contact(const NeedleInput& input, double depth_mm) {
  if (tissues_.at(input.label).puncture_force_n > 0) {
    touching_ = true;
    contact_label_ = input.label;
    contact_mm_ = depth_mm;
    contact_reference_mm_ = input.tip_reference_mm;
    return;
  }
  // No surface to break (air inside the body, say): the tip is simply in it.
  if (layer_count_ < kMaxLayers)
    layers_[std::size_t(layer_count_++)] = {input.label, depth_mm, input.tip_reference_mm};
  deepest_cut_mm_ = std::max(deepest_cut_mm_, depth_mm);
}

double NeedleModel::friction_force(double depth_mm) const {
  // Okamura 2004: friction grows with the length of shaft in each tissue.
  double force = 0;
  for (int i = 0; i < layer_count_; ++i) {
    const double end =
        i + 1 < layer_count_ ? std::min(depth_mm, layers_[i + 1].entry_mm) : depth_mm;
    force += tissues_.at(layers_[i].label).friction_n_mm * std::max(0.0, end - layers_[i].entry_mm);
  }
  return force;
}

double NeedleModel::axial_force(const NeedleInput& input, double depth_mm, NeedleOutput& out) {
  double force = 0;
  if (touching_) {
    const TissueParameters& surface = tissues_.at(contact_label_);
    const double indentation = depth_mm - contact_mm_;
    if (indentation < 0) {
      touching_ = false;  // backed off the surface before it gave
    } else if (surface.stiffness_n_mm * indentation < surface.puncture_force_n) {
      force -= surface.stiffness_n_mm * indentation;
    } else {  // the surface gives: the spring force is gone, cutting takes over
      touching_ = false;
      if (layer_count_ < kMaxLayers)
        layers_[std::size_t(layer_count_++)] = {contact_label_, contact_mm_, contact_reference_mm_};
      punctured_at_mm_ = depth_mm;
      deepest_cut_mm_ = std::max(deepest_cut_mm_, depth_mm);
    }
  }
  const double slip = std::max(settings_.slip_speed_mm_s, 1e-6);
  if (layer_count_ > 0) {
    int holding = 0;  // the layer the tip is in: the deepest one it has reached
    while (holding + 1 < layer_count_ && layers_[holding + 1].entry_mm <= depth_mm) ++holding;
    if (!touching_ && speed_mm_s_ > 0 && depth_mm >= deepest_cut_mm_ - 0.05) {
      force -=
          tissues_.at(layers_[holding].label).cutting_force_n * std::min(1.0, speed_mm_s_ / slip);
      deepest_cut_mm_ = std::max(deepest_cut_mm_, depth_mm);
    }
    // Coulomb friction against the sliding direction, smoothed below the slip speed (a
    // Karnopp-like band that keeps a held needle from chattering).
    force -= friction_force(depth_mm) * std::clamp(speed_mm_s_ / slip, -1.0, 1.0);
  }
  force -= tissues_.at(input.label).damping_n_s_mm * speed_mm_s_;
  out.layers = layer_count_;
  return force;
}

glm::dvec3 NeedleModel::lateral_force(const NeedleInput& input, double depth_mm) {
  const glm::dvec3 d = settings_.direction;
  glm::dvec3 force(0.0);
  const double relax =
      settings_.anchor_relax_s > 0 ? std::min(1.0, input.dt_s / settings_.anchor_relax_s) : 0.0;
  for (int i = 0; i < layer_count_; ++i) {
    Layer& layer = layers_[std::size_t(i)];
    if (layer.entry_mm >= depth_mm) continue;  // the tip backed out of it: it holds nothing
    // The shaft point that entered this layer, where it is seen now, mapped into the reference.
    const glm::dvec3 shaft_mm = input.tip_mm - d * (depth_mm - layer.entry_mm);
    const glm::dvec3 shaft_reference =
        input.field ? volume::displaced(*input.field, shaft_mm) : shaft_mm;
    // The tissue's point lies at shaft - (that - anchor) where it is seen (to first order in
    // ∇u): its spring pulls the shaft across towards it.
    const glm::dvec3 off = shaft_reference - layer.anchor_reference_mm;
    const glm::dvec3 across = off - d * glm::dot(off, d);
    force -= tissues_.at(layer.label).stiffness_n_mm * across;
    layer.anchor_reference_mm += across * relax;
  }
  return force;
}

NeedleOutput NeedleModel::step(const NeedleInput& input) {
  NeedleOutput out;
  if (!input.device_ok || !finite(input.tip_mm) || !finite(input.tip_reference_mm) ||
      !(input.dt_s > 0)) {
    ramp_elapsed_s_ = 0;  // zero now, ramped in again once the device is back
    out.phase = touching_ ? NeedlePhase::touching
                          : (in_patient_ ? NeedlePhase::inserted : NeedlePhase::outside);
    out.layers = layer_count_;
    return out;
  }
  const glm::dvec3 d = settings_.direction;
  if (!in_patient_) {
    if (input.label == 0) return finish(out, input.dt_s);
    in_patient_ = true;  // first contact with the body: the origin of depth
    entry_reference_mm_ = input.tip_reference_mm;
    previous_depth_mm_ = 0;
    speed_mm_s_ = 0;
    deepest_cut_mm_ = 0;
    begin_contact(input, 0.0);
  }
  const double depth = glm::dot(input.tip_reference_mm - entry_reference_mm_, d);
  if (depth < 0) {  // out of the skin again: the patient forgets the track
    const double ramp = ramp_elapsed_s_;
    reset();
    ramp_elapsed_s_ = ramp;
    return finish(out, input.dt_s);
  }
  const double raw_speed = (depth - previous_depth_mm_) / input.dt_s;
  speed_mm_s_ += (raw_speed - speed_mm_s_) * input.dt_s / (input.dt_s + settings_.speed_filter_s);
  previous_depth_mm_ = depth;
  const std::int32_t innermost = layer_count_ > 0 ? layers_[layer_count_ - 1].label : -1;
  if (!touching_ && depth > deepest_cut_mm_ && input.label != innermost)
    begin_contact(input, depth);  // a new surface ahead of the tip

  out.axial_force_n = axial_force(input, depth, out);
  out.lateral_force_n = lateral_force(input, depth);
  out.depth_mm = depth;
  if (touching_)
    out.phase = NeedlePhase::touching;
  else if (speed_mm_s_ < -settings_.slip_speed_mm_s)
    out.phase = NeedlePhase::retracting;
  else if (punctured_at_mm_ >= 0 && depth >= punctured_at_mm_ && depth - punctured_at_mm_ < 1.0)
    out.phase = NeedlePhase::punctured;
  else
    out.phase = NeedlePhase::inserted;
  return finish(out, input.dt_s);
}

NeedleOutput NeedleModel::finish(NeedleOutput out, double dt_s) {
  out.layers = layer_count_;
  const double ramp =
      settings_.ramp_s > 0 ? std::min(1.0, ramp_elapsed_s_ / settings_.ramp_s) : 1.0;
  ramp_elapsed_s_ += dt_s;
  glm::dvec3 force = (settings_.direction * out.axial_force_n + out.lateral_force_n) * ramp;
  if (!finite(force)) force = glm::dvec3(0.0);
  const double magnitude = glm::length(force);
  if (magnitude > settings_.max_force_n) {
    force *= settings_.max_force_n / magnitude;
    out.clamped = true;
  }
  out.force_n = force;
  return out;
}

}  // namespace tidal::haptic
