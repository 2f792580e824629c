// What each tissue feels like to a needle: the parameters of the force model (docs/haptics.md
// "The tissue table"), one row per label id of the patient's label map (motion/phantom.hpp's
// Tissue ids; 0 is air outside the body).
//
//   haptic::TissueTable table = haptic::default_tissues();   // documented defaults
//   table.set(motion::Tissue::liver, {.puncture_force_n = 1.2, ...});   // a station's tuning
//   const haptic::TissueParameters& liver = table.at(4);
//
// Plain data: nothing here allocates after construction, any thread may read a table.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

#include "motion/phantom.hpp"

namespace tidal::haptic {

// One tissue, after Okamura, Simone & O'Leary 2004 (IEEE TBME 51(10):1707): needle force =
// stiffness of the surface before its puncture + friction along the shaft + cutting at the tip.
struct TissueParameters {
  double stiffness_n_mm = 0;    // surface spring before puncture; also the anchor spring that
                                // holds an inserted shaft where it entered this tissue
  double puncture_force_n = 0;  // contact force at which the surface gives; 0: no surface
  double cutting_force_n = 0;   // at the tip while it advances into tissue not yet cut
  double friction_n_mm = 0;     // along the shaft, per mm of shaft inside this tissue
  double damping_n_s_mm = 0;    // viscous, on the tip's speed along the shaft in this tissue
};

class TissueTable {
 public:
  static constexpr std::int32_t kLabels = 256;  // label ids 0 … 255

  // `fallback` for every label until set().
  explicit TissueTable(const TissueParameters& fallback = {}) { rows_.fill(fallback); }
  void set(std::int32_t label, const TissueParameters& parameters) {
    rows_[std::size_t(label)] = parameters;
  }
  void set(motion::Tissue tissue, const TissueParameters& parameters) {
    set(std::int32_t(tissue), parameters);
  }
  // The row of `label`; labels outside 0 … 255 read as background (label 0).
  const TissueParameters& at(std::int32_t label) const {
    return rows_[label >= 0 && label < kLabels ? std::size_t(label) : 0];
  }

 private:
  std::array<TissueParameters, kLabels> rows_;
};

// The defaults of docs/haptics.md for every label of the phantom; labels without a row of
// their own (a patient with more labels) feel like "body".
TissueTable default_tissues();

// The label id of a tissue name of labels.json ("liver", "body"), nothing for an unknown name.
std::optional<std::int32_t> label_of(std::string_view name);

}  // namespace tidal::haptic
