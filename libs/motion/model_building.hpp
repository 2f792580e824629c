// Building a reference motion model from a 4D study and transferring it to a new patient
// (ARCHITECTURE §1, equations 1–4), the parts that do not register: the study folder and its
// checks, the regions every score is reported in, the leave-one-phase-out error of a model,
// and the transfer ψ⁻¹ ∘ φ_j ∘ ψ with its refit. The registrations themselves are the
// caller's (libs/registration depends on this library, not the other way round).
// Nothing keeps state; `threads` 0: one per core.
#pragma once

#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "base/error.hpp"
#include "motion/evaluation.hpp"
#include "motion/regression_model.hpp"
#include "motion/surrogate_table.hpp"
#include "volume/volume.hpp"

namespace tidal::motion {

// A study folder that cannot be used: "<file>: <problem>; <what to do>".
struct StudyError : Error {
  using Error::Error;
};

// A 4D study as `tidal phantom` writes patient-a (docs/motion-model.md):
//   phase-NN.nii.gz   one CT per phase (also .nii, .mha, .mhd), NN = 00 … N-1
//   labels-RR.nii.gz  the labels of the reference phase RR
//   surrogate.csv     phase,time_s,volume_ml,flow_ml_s,reference: one row per phase
struct Study {
  std::filesystem::path folder;
  SurrogateTable surrogate;
  std::vector<std::filesystem::path> phase_images;  // one per row, in phase order
  std::filesystem::path reference_labels;
};

// Finds the files of a study and checks that they match its surrogate table (a phase image
// per row and no other, the reference's labels). `reference_phase` replaces the table's
// reference. Throws StudyError or SurrogateTableError. The images are not read: their grids
// are the caller's to compare as it reads them.
Study find_study(const std::filesystem::path& folder,
                 std::optional<int> reference_phase = std::nullopt);

// A named region of the label grid, for scores: the voxels labelled with one of `ids`.
struct Region {
  std::string name;
  std::vector<std::int32_t> ids;
  Mask mask;
};

// Label ids of both lungs (the phantom's lung_left and lung_right).
inline constexpr std::int32_t kLungLabels[] = {2, 3};

// One region per phantom tissue (tissue_names(), background included), then "lungs" (both).
std::vector<Region> tissue_regions(const volume::Labels& labels);

// The regions the leave-one-phase-out error is reported in: "whole_body" (every phantom
// tissue but the background), "lungs", "liver".
std::vector<Region> summary_regions(const volume::Labels& labels);

// The error of predicting one phase from the others.
struct LeftOutPhase {
  int phase = 0;
  // Per region of `regions`, in their order; empty when the other phases cannot be fitted
  // (too few, or a degenerate surrogate without this one).
  std::vector<ErrorStats> error;
};

struct LeaveOneOut {
  std::vector<std::string> regions;
  std::vector<LeftOutPhase> phases;
  std::vector<double> mean_mm;  // per region: the mean over the phases that could be fitted
};

// For every phase j: fit on the other phases' fields, predict j's field at its (v, v') and
// compare with its own field in each region. `fields[j]` belongs to `states[j]`; all on one
// grid, the regions' too (else ModelError).
LeaveOneOut leave_one_phase_out(std::span<const BreathingState> states,
                                std::span<const volume::DisplacementField> fields,
                                std::span<const Region> regions, unsigned threads = 0);

// The states the transfer refits on and the folding check evaluates: a 3 × 3 grid over the
// training range (smallest, middle and largest v, each with smallest, middle and largest v'),
// which spans the range with (v, v') uncorrelated, so the refit is well posed
// whatever the reference's phases were.
std::vector<BreathingState> training_grid(const SurrogateRange& range);

// A model that folds nowhere over its training range. Composing the reference's motion with ψ
// and ψ⁻¹ and refitting can fold a transferred model near the body wall at the range's corners
// (the sliding tear carried onto another grid; ~1 % of the voxels at 96³), although the
// reference and ψ fold nowhere. Where det(I + ∂u/∂x) < min_determinant at any state of an n × n
// grid over the training range (dilated by one voxel), each coefficient a1, a2, a3 is replaced
// by the mean of itself and its six neighbours, round after round, until no state folds: the
// motion is smoothed only where it tore, and the least there.
struct UnfoldOptions {
  double min_determinant = 0.05;
  int states_per_axis = 5;  // n: the corners, the edges' midpoints, the inside
  int max_rounds = 400;
  unsigned threads = 0;
};
struct Unfolding {
  int rounds = 0;                 // smoothing rounds it took (0: it folded nowhere)
  bool settled = false;           // no state below min_determinant after the last round
  std::size_t folded_before = 0;  // the most voxels with det ≤ 0 at any state
  std::size_t folded_after = 0;
  double min_before = 0;  // the smallest det at any state
  double min_after = 0;
  std::size_t voxels_smoothed = 0;  // in the region smoothed, over all rounds
};
RegressionModel unfold_model(const RegressionModel& model, Unfolding& report,
                             const UnfoldOptions& options = {});

// The reference model carried to a new patient (paper eqs. 3–4): for each state,
// φ3D = ψ⁻¹ ∘ φ ∘ ψ (first ψ: target → reference, then the reference's motion, then
// ψ⁻¹ back), and the regression model refitted on those fields. ψ is the registration of the
// target CT (fixed) to the reference CT (moving), `psi_inverse` its inverse (invert()), both on
// the target's grid, which the result lies on. The training range stays the reference's:
// v and v' are the same spirometer quantities. Throws ModelError.
RegressionModel transfer_model(const RegressionModel& reference,
                               const volume::DisplacementField& psi,
                               const volume::DisplacementField& psi_inverse,
                               std::span<const BreathingState> states, unsigned threads = 0);

// A new patient's surrogate in the reference's terms. v in ml is not the same breath for two
// patients (another lung volume, another spirometer baseline), so the new patient's own range
// of v over a breathing cycle is mapped linearly onto the model's training range, and v' by the
// same factor (the same time axis): their deepest inhalations meet, and so do their exhalations.
struct SurrogateCalibration {
  double scale = 1;  // reference ml per own ml
  double own_min_ml = 0;
  double model_min_ml = 0;

  BreathingState operator()(const BreathingState& own) const {
    return {model_min_ml + (own.volume_ml - own_min_ml) * scale, own.flow_ml_s * scale};
  }
};

// From the new patient's states over a cycle. Throws ModelError if they all have one volume.
SurrogateCalibration calibrate_surrogate(std::span<const BreathingState> own,
                                         const SurrogateRange& training);

}  // namespace tidal::motion
