// The regression model: the fit recovers what generated the fields, degenerate surrogates are
// refused with the reason, and evaluation is the same in a caller's buffer as offline.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <random>

#include "motion/phantom.hpp"
#include "motion/regression_model.hpp"

namespace tidal::motion {
namespace {

using volume::DisplacementField;
using volume::Geometry;

Geometry small_grid() {
  Geometry g;
  g.size = {9, 7, 6};
  g.spacing_mm = {2.0, 2.0, 3.0};
  g.origin_mm = {-10, 20, -30};
  return g;
}

// 14 phases of one irregular breath: v around 2.4 l (absolute lung volume, so v is far from 0
// and the offset is large), inhale and exhale at different rates (hysteresis).
std::vector<BreathingState> breathing_phases() {
  std::vector<BreathingState> phases;
  for (int j = 0; j < 14; ++j) {
    const double phase = 2 * std::numbers::pi * j / 14;
    phases.push_back({2400 + 300 * std::sin(phase) + 20 * std::sin(2 * phase),
                      300 * 1.3 * std::cos(phase) + 35 * std::sin(3 * phase)});
  }
  return phases;
}

struct TrueModel {
  std::vector<glm::dvec3> a1, a2, a3;
};

TrueModel random_model(std::size_t voxels, unsigned seed) {
  std::mt19937 random(seed);
  std::normal_distribution<double> normal;
  TrueModel m;
  for (std::size_t n = 0; n < voxels; ++n) {
    m.a1.emplace_back(0.01 * normal(random), 0.01 * normal(random), 0.03 * normal(random));
    m.a2.emplace_back(0.004 * normal(random), 0.004 * normal(random), 0.01 * normal(random));
    m.a3.emplace_back(5 * normal(random), 5 * normal(random), 10 * normal(random));
  }
  return m;
}

DisplacementField field_at(const Geometry& g, const TrueModel& m, const BreathingState& s) {
  DisplacementField u(g);
  for (std::size_t n = 0; n < u.voxels.size(); ++n)
    u.voxels[n] = glm::vec3(m.a1[n] * s.volume_ml + m.a2[n] * s.flow_ml_s + m.a3[n]);
  return u;
}

RegressionModel fit(const std::vector<BreathingState>& phases, const TrueModel& truth,
                    FitReport* report = nullptr) {
  const Geometry g = small_grid();
  return fit_regression_model(
      phases, [&](std::size_t j) { return field_at(g, truth, phases[j]); },
      {.threads = 2, .progress = {}}, report);
}

TEST(RegressionModel, FitRecoversKnownCoefficientsToFloatPrecision) {
  const std::vector<BreathingState> phases = breathing_phases();
  const TrueModel truth = random_model(small_grid().voxel_count(), 1);
  FitReport report;
  const RegressionModel model = fit(phases, truth, &report);
  EXPECT_EQ(report.phases, 14u);
  EXPECT_LT(report.condition_number, 1e4);
  ASSERT_TRUE(model.grid().same_grid(small_grid()));

  // The fields are exact up to float rounding (|u| ≲ 60 mm, so ~4e-6 mm); the coefficients can
  // be no better than that error spread over the range of v (~640 ml) and v' (~860 ml/s).
  double worst_a1 = 0, worst_a2 = 0, worst_a3 = 0;
  for (int k = 1; k <= 3; ++k) {
    const std::span<const float> fitted = model.coefficient_values(k);
    const std::vector<glm::dvec3>& expected = k == 1 ? truth.a1 : k == 2 ? truth.a2 : truth.a3;
    double& worst = k == 1 ? worst_a1 : k == 2 ? worst_a2 : worst_a3;
    for (std::size_t n = 0; n < expected.size(); ++n)
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(double(fitted[3 * n + c]) - expected[n][c]));
  }
  EXPECT_LT(worst_a1, 1e-7);  // mm/ml: ~6e-5 mm over the range of v
  EXPECT_LT(worst_a2, 1e-7);
  EXPECT_LT(worst_a3, 2e-4);  // mm: the offset carries v̄ = 2400 ml times a1's error

  // What matters in use: the model reproduces every training field to float precision, that
  // is a few units in the last place of its largest term (a1·v ≈ -a3 can be ~200 mm).
  for (const BreathingState& s : phases) {
    const DisplacementField u = field_at(small_grid(), truth, s);
    const DisplacementField phi = model.evaluate(s);
    for (std::size_t n = 0; n < u.voxels.size(); ++n) {
      const double scale = glm::length(truth.a1[n]) * s.volume_ml +
                           glm::length(truth.a2[n]) * std::abs(s.flow_ml_s) +
                           glm::length(truth.a3[n]);
      ASSERT_LT(glm::length(phi.voxels[n] - u.voxels[n]), 2e-6 * scale) << n;
    }
  }
}

// The phantom breathes mildly non-linearly, so the linear model has an error of its own: it
// must stay small next to the motion (centimetres at the diaphragm).
TEST(RegressionModel, FitToThePhantomLeavesOnlyTheNonLinearPart) {
  const Patient patient = Patient::from_seed(2);
  const Acquisition acquisition = acquire_cycle(SpirometrySignal(patient), 14);
  Geometry g;
  g.size = glm::ivec3(36);
  g.spacing_mm = glm::dvec3(10.0);
  g.origin_mm = glm::dvec3(-175.0);
  const Phantom phantom(patient, g, acquisition.phases[acquisition.reference].state);
  std::vector<BreathingState> states;
  for (const PhaseSample& sample : acquisition.phases) states.push_back(sample.state);
  const RegressionModel model =
      fit_regression_model(states, [&](std::size_t j) { return phantom.field(states[j], 2); },
                           {.threads = 2, .progress = {}});
  double error_sum = 0, motion_sum = 0, largest_motion = 0;
  for (const BreathingState& s : states) {
    const DisplacementField u = phantom.field(s, 2), phi = model.evaluate(s);
    for (std::size_t n = 0; n < u.voxels.size(); ++n) {
      error_sum += glm::length(phi.voxels[n] - u.voxels[n]);
      motion_sum += glm::length(u.voxels[n]);
      largest_motion = std::max(largest_motion, double(glm::length(u.voxels[n])));
    }
  }
  const double samples = double(states.size() * g.voxel_count());
  const double mean_error = error_sum / samples, mean_motion = motion_sum / samples;
  EXPECT_GT(largest_motion, 20.0);            // it does breathe
  EXPECT_LT(mean_error, 0.1 * mean_motion);   // measured: 0.10 mm of 2.8 mm
  EXPECT_GT(mean_error, 1e-3 * mean_motion);  // and the non-linearity is measurable
}

TEST(RegressionModel, LoadsEachPhaseOnceInOrder) {
  const std::vector<BreathingState> phases = breathing_phases();
  const TrueModel truth = random_model(small_grid().voxel_count(), 2);
  std::vector<std::size_t> loaded, progress;
  fit_regression_model(
      phases,
      [&](std::size_t j) {
        loaded.push_back(j);
        return field_at(small_grid(), truth, phases[j]);
      },
      {.threads = 1, .progress = [&](std::size_t done, std::size_t) { progress.push_back(done); }});
  ASSERT_EQ(loaded.size(), 14u);
  for (std::size_t j = 0; j < 14; ++j) {
    EXPECT_EQ(loaded[j], j);
    EXPECT_EQ(progress[j], j + 1);
  }
}

TEST(RegressionModel, KeepsTheTrainingRangeAndFlagsExtrapolation) {
  const std::vector<BreathingState> phases = {{100, -50}, {300, 0}, {500, 80}, {250, 20}};
  const RegressionModel model = fit(phases, random_model(small_grid().voxel_count(), 3));
  const SurrogateRange range = model.training_range();
  EXPECT_EQ(range.volume_min_ml, 100);
  EXPECT_EQ(range.volume_max_ml, 500);
  EXPECT_EQ(range.flow_min_ml_s, -50);
  EXPECT_EQ(range.flow_max_ml_s, 80);
  EXPECT_FALSE(model.extrapolates({300, 10}));
  EXPECT_TRUE(model.extrapolates({600, 10}));
  EXPECT_TRUE(model.extrapolates({300, -60}));
}

std::string fit_error(const std::vector<BreathingState>& phases) {
  try {
    fit(phases, random_model(small_grid().voxel_count(), 4));
  } catch (const ModelError& e) {
    return e.what();
  }
  return "(no error)";
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(RegressionModel, RefusesSurrogateWithEqualVolumes) {
  const std::string error = fit_error({{300, -10}, {300, 0}, {300, 20}, {300, 5}});
  EXPECT_TRUE(contains(error, "same volume (300 ml)")) << error;
  EXPECT_TRUE(contains(error, "condition number")) << error;
}

TEST(RegressionModel, RefusesSurrogateWithoutFlow) {
  const std::string error = fit_error({{100, 0}, {200, 0}, {300, 0}, {250, 0}});
  EXPECT_TRUE(contains(error, "0 in every phase")) << error;
  EXPECT_TRUE(contains(error, "condition number inf")) << error;
}

TEST(RegressionModel, RefusesFlowThatIsALinearFunctionOfVolume) {
  const std::string error = fit_error({{100, 5}, {200, 7}, {300, 9}, {250, 8}});
  EXPECT_TRUE(contains(error, "linear function")) << error;
}

TEST(RegressionModel, RefusesFewerThanThreePhases) {
  EXPECT_TRUE(contains(fit_error({{100, 5}, {200, -7}}), "at least 3 phases"));
}

TEST(RegressionModel, RefusesNonFiniteSurrogate) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(contains(fit_error({{100, 5}, {nan, -7}, {300, 1}}), "phase 1"));
}

TEST(RegressionModel, ConditionNumberOfAnOrthogonalDesignIsOne) {
  const std::vector<BreathingState> design = {{1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
  EXPECT_NEAR(surrogate_condition_number(design), 1.0, 1e-12);
}

TEST(RegressionModel, RefusesFieldsOnDifferentGrids) {
  const std::vector<BreathingState> phases = breathing_phases();
  try {
    fit_regression_model(phases, [&](std::size_t j) {
      Geometry g = small_grid();
      if (j == 5) g.origin_mm.x += 1;
      return DisplacementField(g);
    });
    FAIL() << "no error";
  } catch (const ModelError& e) {
    EXPECT_TRUE(contains(e.what(), "phase 5")) << e.what();
  }
}

TEST(RegressionModel, RefusesNonFiniteFields) {
  const std::vector<BreathingState> phases = breathing_phases();
  EXPECT_THROW(fit_regression_model(phases,
                                    [&](std::size_t j) {
                                      DisplacementField u(small_grid());
                                      if (j == 3) u.voxels[17].z = std::nanf("");
                                      return u;
                                    }),
               ModelError);
}

TEST(RegressionModel, EvaluationIntoABufferEqualsOfflineEvaluationBitForBit) {
  const RegressionModel model =
      fit(breathing_phases(), random_model(small_grid().voxel_count(), 5));
  const BreathingState state{2555.5, -123.25};
  const DisplacementField offline = model.evaluate(state, 1);
  for (unsigned threads : {1u, 2u, 3u, 7u}) {
    std::vector<float> slot(3 * model.voxel_count(), -1.0f);
    ThreadTeam team(threads);
    ASSERT_EQ(team.threads(), threads);
    for (int again = 0; again < 3; ++again) {  // the same team, job after job
      std::fill(slot.begin(), slot.end(), -1.0f);
      ASSERT_EQ(model.evaluate_into(state, slot, team), EvaluateStatus::ok);
      ASSERT_EQ(std::memcmp(slot.data(), offline.voxels.data(), slot.size() * sizeof(float)), 0)
          << threads << " threads, job " << again;
    }
  }
}

TEST(RegressionModel, EvaluationRefusesWrongBufferAndNonFiniteState) {
  const RegressionModel model =
      fit(breathing_phases(), random_model(small_grid().voxel_count(), 6));
  std::vector<float> short_slot(3 * model.voxel_count() - 1);
  ThreadTeam team(2);
  EXPECT_EQ(model.evaluate_into({2400, 0}, short_slot, team), EvaluateStatus::wrong_buffer_size);
  std::vector<float> slot(3 * model.voxel_count(), 7.0f);
  EXPECT_EQ(model.evaluate_into({std::nan(""), 0}, slot, team), EvaluateStatus::not_finite);
  for (float value : slot) ASSERT_EQ(value, 7.0f);  // nothing written, so no NaN
  EXPECT_THROW(model.evaluate({0, std::numeric_limits<double>::infinity()}), ModelError);
}

TEST(RegressionModel, CoefficientFieldsRoundTrip) {
  const RegressionModel model =
      fit(breathing_phases(), random_model(small_grid().voxel_count(), 8));
  const RegressionModel copy = RegressionModel::from_fields(
      model.coefficient(1), model.coefficient(2), model.coefficient(3), model.training_range());
  for (int k = 1; k <= 3; ++k) {
    const std::span<const float> a = model.coefficient_values(k), b = copy.coefficient_values(k);
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size_bytes()), 0);
  }
  EXPECT_THROW(model.coefficient_values(4), std::out_of_range);
}

TEST(RegressionModel, ResidualMeasuresTheDistanceToAField) {
  const std::vector<BreathingState> phases = breathing_phases();
  const RegressionModel model = fit(phases, random_model(small_grid().voxel_count(), 9));
  DisplacementField shifted = model.evaluate(phases[2]);
  for (glm::vec3& d : shifted.voxels) d += glm::vec3(0.0f, 0.0f, 1.0f);
  const ModelResidual residual = model_residual(model, phases[2], shifted, 2);
  EXPECT_NEAR(residual.mean_mm, 1.0, 1e-4);
  EXPECT_NEAR(residual.max_mm, 1.0, 1e-4);
  Geometry other = small_grid();
  other.size.x += 1;
  EXPECT_THROW(model_residual(model, phases[2], DisplacementField(other)), ModelError);
}

TEST(RegressionModel, RefusesCoefficientsThatDoNotFitTheGrid) {
  const Geometry g = small_grid();
  const std::size_t n = 3 * g.voxel_count();
  EXPECT_THROW(RegressionModel(g, std::vector<float>(n), std::vector<float>(n - 3),
                               std::vector<float>(n), {}),
               ModelError);
}

}  // namespace
}  // namespace tidal::motion
