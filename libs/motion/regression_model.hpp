// The regression motion model of the paper (Mastmeyer et al. 2017, eq. 2; ARCHITECTURE §1.2):
//   φ(x, t) = a1(x)·v(t) + a2(x)·v'(t) + a3(x)
// with v the breathing volume [ml] and v' its rate [ml/s]. φ(x, t) points from where the patient
// is seen at time t into the reference image, like the registered fields u_j it is fitted to.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <span>
#include <vector>

#include "base/error.hpp"
#include "base/thread_team.hpp"
#include "motion/breathing_state.hpp"
#include "volume/volume.hpp"

namespace tidal::motion {

// A fit that cannot be made (a degenerate surrogate, mismatched or unusable fields).
struct ModelError : Error {
  using Error::Error;
};

// The (v, v') the model was fitted on; outside it the model extrapolates.
struct SurrogateRange {
  double volume_min_ml = 0;
  double volume_max_ml = 0;
  double flow_min_ml_s = 0;
  double flow_max_ml_s = 0;

  bool contains(const BreathingState& state) const {
    return state.volume_ml >= volume_min_ml && state.volume_ml <= volume_max_ml &&
           state.flow_ml_s >= flow_min_ml_s && state.flow_ml_s <= flow_max_ml_s;
  }
};

enum class EvaluateStatus {
  ok,
  wrong_buffer_size,  // the buffer does not hold exactly 3·voxel_count() floats
  not_finite,         // v or v' is NaN or infinite: nothing was written
};

// Immutable once made: its const functions may be called from any number of threads at once.
class RegressionModel {
 public:
  // Coefficients as flat arrays of 3·voxel_count() floats (x, y, z per voxel, i fastest, the
  // layout of DisplacementField and of the MotionField message). a1 is in mm/ml, a2 in
  // mm/(ml/s), a3 in mm. Throws ModelError if a size does not match the grid.
  RegressionModel(const volume::Geometry& grid, std::vector<float> a1, std::vector<float> a2,
                  std::vector<float> a3, const SurrogateRange& training);
  // From coefficient fields (as a patient package holds them); they must share one grid.
  static RegressionModel from_fields(const volume::DisplacementField& a1,
                                     const volume::DisplacementField& a2,
                                     const volume::DisplacementField& a3,
                                     const SurrogateRange& training);

  const volume::Geometry& grid() const { return grid_; }
  std::size_t voxel_count() const { return grid_.voxel_count(); }
  const SurrogateRange& training_range() const { return training_; }
  bool extrapolates(const BreathingState& state) const { return !training_.contains(state); }

  // The coefficients, flat (see the constructor) and as fields (k = 1, 2, 3; another k throws
  // std::out_of_range).
  std::span<const float> coefficient_values(int k) const;
  volume::DisplacementField coefficient(int k) const;

  // φ at `state` for every voxel, written into `out` (3·voxel_count() floats, the layout above),
  // by the threads of `team`. For the model service's hot path: never throws and allocates
  // nothing; the result is the same bit for bit whatever the team's size. Extrapolation is not
  // an error here: check extrapolates() and flag it.
  EvaluateStatus evaluate_into(const BreathingState& state, std::span<float> out,
                               ThreadTeam& team) const noexcept;
  // The same into a new field on grid(), for offline use. Throws ModelError on a non-finite
  // state.
  volume::DisplacementField evaluate(const BreathingState& state, unsigned threads = 0) const;

 private:
  volume::Geometry grid_;
  std::vector<float> a1_, a2_, a3_;
  SurrogateRange training_;
};

// What the fit saw, for reports.
struct FitReport {
  std::size_t phases = 0;
  // Of SᵀS with the columns of S scaled to unit length, so that it does not depend on the
  // units of v and v': 1 for uncorrelated (v, v', 1), infinite for a degenerate surrogate.
  double condition_number = 0;
  // P = (SᵀS)⁻¹Sᵀ: (P_1j, P_2j, P_3j) per phase j.
  std::vector<std::array<double, 3>> pseudo_inverse;
};

// Above this the fit is refused: the coefficients would be dominated by rounding and noise.
inline constexpr double kMaxConditionNumber = 1e8;

// Condition number of SᵀS (columns scaled, see FitReport) for these surrogate states.
double surrogate_condition_number(std::span<const BreathingState> phases);

// Loads the registered field u_j of phase j (0-based, in the order of the surrogate states);
// called exactly once per phase, in order, so that only one field need be in memory.
using FieldLoader = std::function<volume::DisplacementField(std::size_t phase)>;
// Told after each phase is accumulated (phase j of `phases` done).
using FitProgress = std::function<void(std::size_t done, std::size_t phases)>;

struct FitOptions {
  unsigned threads = 0;
  FitProgress progress;
};

// Least-squares fit of a1..a3 to the fields u_j at the surrogate states (v_j, v'_j): with S
// the N×3 matrix of rows (v_j, v'_j, 1), P = (SᵀS)⁻¹Sᵀ once, then a_k(x) = Σ_j P_kj u_j(x) in
// one streamed pass over the phases. Throws ModelError for fewer than 3 phases, a degenerate
// surrogate (all v equal, v' ≡ 0, v' a linear function of v; the message gives the condition
// number), non-finite states or fields, or fields on different grids. The training range is
// the bounding box of the states.
RegressionModel fit_regression_model(std::span<const BreathingState> phases,
                                     const FieldLoader& load_field, const FitOptions& options = {},
                                     FitReport* report = nullptr);

// How far the model is from a field it should reproduce: |φ(x; state) − u(x)| over the voxels.
struct ModelResidual {
  double mean_mm = 0;
  double max_mm = 0;
};
// Throws ModelError if u lies on another grid than the model or `state` is not finite.
ModelResidual model_residual(const RegressionModel& model, const BreathingState& state,
                             const volume::DisplacementField& u, unsigned threads = 0);

}  // namespace tidal::motion
