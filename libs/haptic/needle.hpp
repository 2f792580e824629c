// The virtual needle (docs/haptics.md "The force model"): a rigid shaft with a tip, pushed by
// the hand through the layers of the patient's tissue. Per layer the tip goes outside →
// touching (the surface springs back) → punctured (the surface gave: the force drops) →
// inserted (cutting at the tip, friction along the shaft) and, backing out, retracting. The
// inserted shaft is held by the tissue where it entered each layer, at points of the
// reference anatomy: when the breathing field moves those points, the shaft feels it sideways.
//
//   haptic::NeedleModel needle(haptic::default_tissues(), {.direction = {0, 1, 0}});
//   const glm::dvec3 in_reference = volume::displaced(field, tip_mm);     // x + u(x)
//   const haptic::NeedleOutput out = needle.step({tip_mm, in_reference,
//                                                label_at(in_reference), &field, 0.001});
//   device.command_force(out.force_n);   // ramped in, clamped to the device's limit
//
// step() never throws, allocates, locks or calls the system: the 1 kHz loop calls it. One
// thread uses a model.
#pragma once

#include <array>
#include <cstdint>
#include <glm/glm.hpp>

#include "haptic/tissue.hpp"
#include "volume/displaced.hpp"

namespace tidal::haptic {

struct NeedleSettings {
  glm::dvec3 direction{0, 1, 0};  // hub → tip, patient frame (LPS), made unit; a 3-axis
                                  // device has no orientation, so the shaft keeps this one
  double max_force_n = 8;         // the device's limit: |force| is clamped to it
  double ramp_s = 0.5;            // force ramped in over this at start and after a fault
  double anchor_relax_s = 0;      // tissue creeps back to the shaft over this; 0: never
  double slip_speed_mm_s = 1;     // friction reaches its full value at this sliding speed
  double speed_filter_s = 0.005;  // low-pass of the tip's speed along the shaft
};

enum class NeedlePhase : std::uint8_t {
  outside = 0,     // the tip touches nothing
  touching = 1,    // the tip presses on a surface that has not given yet
  punctured = 2,   // the surface just gave (within 1 mm past the puncture, advancing)
  inserted = 3,    // the tip is in tissue, advancing or still
  retracting = 4,  // the tip backs out along the shaft
};

struct NeedleInput {
  glm::dvec3 tip_mm{0.0};            // where the tip is seen, patient frame (mm, LPS)
  glm::dvec3 tip_reference_mm{0.0};  // the same point in the reference: x + u(x)
  std::int32_t label = 0;            // the label map's value at tip_reference_mm
  const volume::DisplacementView* field = nullptr;  // for the shaft's anchors; null: u = 0
  double dt_s = 0.001;
  bool device_ok = true;  // false: a device fault; the force is zero and ramps in again
};

struct NeedleOutput {
  glm::dvec3 force_n{0.0};          // on the hand, patient frame: ramped, clamped
  double axial_force_n = 0;         // along the shaft (+: pulls the needle in), before both
  glm::dvec3 lateral_force_n{0.0};  // across the shaft, from the anchors, before both
  NeedlePhase phase = NeedlePhase::outside;
  double depth_mm = 0;   // of the tip along the shaft below the skin's entry point; 0 outside
  int layers = 0;        // surfaces punctured on the way in
  bool clamped = false;  // the force exceeded max_force_n
};

class NeedleModel {
 public:
  static constexpr int kMaxLayers = 8;  // deeper punctures feel like the eighth layer

  NeedleModel(const TissueTable& tissues, const NeedleSettings& settings);
  NeedleOutput step(const NeedleInput& input);
  // Forgets every layer (needle out of the patient) and starts the ramp again.
  void reset();

  const NeedleSettings& settings() const { return settings_; }

 private:
  struct Layer {
    std::int32_t label = 0;
    double entry_mm = 0;                  // depth of its surface along the shaft
    glm::dvec3 anchor_reference_mm{0.0};  // where the shaft entered it, in the reference
  };
  double axial_force(const NeedleInput& input, double depth_mm, NeedleOutput& out);
  double friction_force(double depth_mm) const;
  glm::dvec3 lateral_force(const NeedleInput& input, double depth_mm);
  void begin_contact(const NeedleInput& input, double depth_mm);
  NeedleOutput finish(NeedleOutput out, double dt_s);

  TissueTable tissues_;  // a copy: 10 KiB, read every tick
  NeedleSettings settings_;
  std::array<Layer, kMaxLayers> layers_{};
  int layer_count_ = 0;
  glm::dvec3 entry_reference_mm_{0.0};  // skin contact point, the origin of depth
  bool in_patient_ = false;             // touching the skin or deeper
  bool touching_ = false;               // pressing on a surface not yet punctured
  std::int32_t contact_label_ = 0;
  double contact_mm_ = 0;  // depth where the pressed surface is
  glm::dvec3 contact_reference_mm_{0.0};
  double deepest_cut_mm_ = 0;  // tissue up to this depth is cut already
  double punctured_at_mm_ = -1;
  double previous_depth_mm_ = 0;
  double speed_mm_s_ = 0;  // along the shaft, relative to the tissue, filtered
  double ramp_elapsed_s_ = 0;
};

}  // namespace tidal::haptic
