// Model building and transfer against cases whose answer is known: a study folder with a file
// missing or too many, a model that is exactly linear (leave-one-out error 0), and a transfer
// by a whole-voxel shift, which carries the reference's motion over by that shift.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <fstream>

#include "motion/field_algebra.hpp"
#include "motion/model_building.hpp"
#include "motion/phantom.hpp"
#include "support/scratch_folder.hpp"
#include "volume/io.hpp"

namespace tidal::motion {
namespace {

namespace fs = std::filesystem;
using volume::DisplacementField;
using volume::Geometry;

Geometry grid(glm::ivec3 size = glm::ivec3(8)) {
  Geometry g;
  g.size = size;
  g.spacing_mm = glm::dvec3(2.0);
  return g;
}

const std::vector<BreathingState> kStates = {{800, 0}, {600, -300}, {300, -200},
                                             {100, 0}, {300, 250},  {600, 300}};

// a1·v + a2·v' + a3 with coefficients that vary over the grid; at most about 2 mm of motion,
// so that transferred points stay inside the small grids.
RegressionModel smooth_model(const Geometry& g) {
  std::vector<float> a1, a2, a3;
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        for (int c = 0; c < 3; ++c) {
          a1.push_back(0.0002f * float(i + c));
          a2.push_back(0.0005f * float(j - c));
          a3.push_back(0.1f * float(k) - 0.5f);
        }
  return RegressionModel(g, a1, a2, a3, {100, 800, -300, 300});
}

class StudyFolder : public testing::ScratchFolder {
 protected:
  void write_study(int phases) const {
    std::ofstream csv(file("surrogate.csv"));
    csv << "phase,time_s,volume_ml,flow_ml_s,reference\n";
    for (int p = 0; p < phases; ++p) {
      csv << p << "," << p * 0.3 << "," << kStates[p].volume_ml << "," << kStates[p].flow_ml_s
          << "," << (p == 0) << "\n";
      volume::write_image(file(fmt::format("phase-{:02}.nii.gz", p)), volume::Image(grid()));
    }
    volume::write_labels(file("labels-00.nii.gz"), volume::Labels(grid()));
  }
};

TEST_F(StudyFolder, FindsOneImagePerRowAndTheReferenceLabels) {
  write_study(4);
  const Study study = find_study(folder_);
  ASSERT_EQ(study.phase_images.size(), 4u);
  EXPECT_EQ(study.phase_images[2].filename(), "phase-02.nii.gz");
  EXPECT_EQ(study.reference_labels.filename(), "labels-00.nii.gz");
  EXPECT_EQ(study.surrogate.reference_phase, 0);
}

TEST_F(StudyFolder, NamesAMissingPhaseImage) {
  write_study(4);
  fs::remove(file("phase-02.nii.gz"));
  try {
    find_study(folder_);
    ADD_FAILURE() << "no StudyError";
  } catch (const StudyError& e) {
    EXPECT_NE(std::string(e.what()).find("no image of phase 2 (phase-02.nii.gz)"),
              std::string::npos)
        << e.what();
  }
}

TEST_F(StudyFolder, NamesAPhaseImageWithoutARow) {
  write_study(4);
  volume::write_image(file("phase-04.nii.gz"), volume::Image(grid()));
  try {
    find_study(folder_);
    ADD_FAILURE() << "no StudyError";
  } catch (const StudyError& e) {
    EXPECT_NE(std::string(e.what()).find("5 phase images but 4 rows"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("phase-04.nii.gz have no row"), std::string::npos)
        << e.what();
  }
}

TEST_F(StudyFolder, NamesMissingReferenceLabels) {
  write_study(4);
  fs::remove(file("labels-00.nii.gz"));
  EXPECT_THROW(find_study(folder_), StudyError);
}

TEST_F(StudyFolder, NamesAMissingSurrogateTable) {
  write_study(4);
  fs::remove(file("surrogate.csv"));
  try {
    find_study(folder_);
    ADD_FAILURE() << "no StudyError";
  } catch (const StudyError& e) {
    EXPECT_NE(std::string(e.what()).find("surrogate.csv: missing"), std::string::npos) << e.what();
  }
}

TEST(TissueRegions, OnePerPhantomTissueAndBothLungs) {
  volume::Labels labels(grid());
  labels.voxels[0] = 2;
  labels.voxels[1] = 3;
  labels.voxels[2] = 4;
  const std::vector<Region> regions = tissue_regions(labels);
  ASSERT_EQ(regions.size(), tissue_names().size() + 1);
  EXPECT_EQ(regions[4].name, "liver");
  EXPECT_EQ(regions.back().name, "lungs");
  EXPECT_EQ(regions.back().mask.voxels[0] + regions.back().mask.voxels[1], 2);
  EXPECT_EQ(regions.back().mask.voxels[2], 0);
  const std::vector<Region> summary = summary_regions(labels);
  ASSERT_EQ(summary.size(), 3u);
  EXPECT_EQ(summary[0].name, "whole_body");
  EXPECT_EQ(summary[0].mask.voxels[2], 1);
  EXPECT_EQ(summary[0].mask.voxels[3], 0);
}

TEST(LeaveOnePhaseOut, IsZeroForFieldsThatAreExactlyLinear) {
  const Geometry g = grid();
  const RegressionModel truth = smooth_model(g);
  std::vector<DisplacementField> fields;
  for (const BreathingState& state : kStates) fields.push_back(truth.evaluate(state));
  volume::Labels labels(g, 4);
  const std::vector<Region> regions = summary_regions(labels);
  const LeaveOneOut result = leave_one_phase_out(kStates, fields, regions);
  ASSERT_EQ(result.phases.size(), kStates.size());
  ASSERT_EQ(result.regions, (std::vector<std::string>{"whole_body", "lungs", "liver"}));
  for (const LeftOutPhase& phase : result.phases) {
    ASSERT_EQ(phase.error.size(), 3u);
    EXPECT_LT(phase.error[2].max_mm, 1e-3) << "phase " << phase.phase;
    EXPECT_EQ(phase.error[1].voxels, 0u);  // no lungs in these labels
  }
  EXPECT_LT(result.mean_mm[0], 1e-3);
}

TEST(LeaveOnePhaseOut, MeasuresWhatTheOthersCannotPredict) {
  const Geometry g = grid();
  const RegressionModel truth = smooth_model(g);
  std::vector<DisplacementField> fields;
  for (const BreathingState& state : kStates) fields.push_back(truth.evaluate(state));
  for (glm::vec3& u : fields[3].voxels) u.x += 6.0f;  // phase 3 off the linear law by 6 mm
  const std::vector<Region> regions = summary_regions(volume::Labels(g, 4));
  const LeaveOneOut result = leave_one_phase_out(kStates, fields, regions);
  EXPECT_GT(result.phases[3].error[2].mean_mm, 4.0);
  EXPECT_GT(result.mean_mm[2], 1.0);
}

TEST(LeaveOnePhaseOut, SkipsPhasesWhoseOthersCannotBeFitted) {
  const Geometry g = grid();
  const RegressionModel truth = smooth_model(g);
  const std::vector<BreathingState> three(kStates.begin(), kStates.begin() + 3);
  std::vector<DisplacementField> fields;
  for (const BreathingState& state : three) fields.push_back(truth.evaluate(state));
  const LeaveOneOut result = leave_one_phase_out(three, fields, summary_regions(volume::Labels(g)));
  ASSERT_EQ(result.phases.size(), 3u);  // every phase listed, none scored
  for (const LeftOutPhase& phase : result.phases) EXPECT_TRUE(phase.error.empty());
  ASSERT_FALSE(result.regions.empty());
  ASSERT_EQ(result.mean_mm.size(), result.regions.size());
  for (const double mean : result.mean_mm) EXPECT_EQ(mean, 0.0);
}

TEST(TrainingGrid, SpansTheRangeInNineStates) {
  const std::vector<BreathingState> states = training_grid({100, 700, -400, 200});
  ASSERT_EQ(states.size(), 9u);
  EXPECT_EQ(states.front(), (BreathingState{100, -400}));
  EXPECT_EQ(states[4], (BreathingState{400, -100}));
  EXPECT_EQ(states.back(), (BreathingState{700, 200}));
  EXPECT_LT(surrogate_condition_number(states), 20.0);  // a 4D CT cycle gives about 8
}

TEST(TransferModel, WithoutATransformKeepsTheModel) {
  const Geometry g = grid();
  const RegressionModel reference = smooth_model(g);
  const DisplacementField zero(g);
  const RegressionModel moved =
      transfer_model(reference, zero, zero, training_grid(reference.training_range()));
  const DisplacementField a = reference.evaluate({500, 100}), b = moved.evaluate({500, 100});
  for (std::size_t n = 0; n < a.voxels.size(); ++n)
    ASSERT_LT(glm::length(a.voxels[n] - b.voxels[n]), 1e-4) << "voxel " << n;
  EXPECT_EQ(moved.training_range().volume_max_ml, 800);
}

TEST(TransferModel, AWholeVoxelShiftCarriesTheMotionOverByThatShift) {
  // ψ = +1 voxel along k (2 mm): the target's x is the reference's x + 2 mm, so the target's
  // motion at x is the reference's at x + 2 mm, one voxel up.
  const Geometry g = grid(glm::ivec3(6, 6, 12));
  const RegressionModel reference = smooth_model(g);
  const DisplacementField psi(g, glm::vec3(0, 0, 2)), psi_inverse(g, glm::vec3(0, 0, -2));
  const RegressionModel moved =
      transfer_model(reference, psi, psi_inverse, training_grid(reference.training_range()));
  const BreathingState state{400, -150};
  const DisplacementField a = reference.evaluate(state), b = moved.evaluate(state);
  for (int k = 0; k + 1 < 6; ++k)  // far below the top, where φ's border continues
    EXPECT_LT(glm::length(b.at(3, 3, k) - a.at(3, 3, k + 1)), 1e-3) << "k " << k;
}

// A model whose x-motion at full inhalation jumps back by 6 mm over one 2 mm voxel in a small
// block: det(I + ∂u/∂x) < 0 there at the largest volumes, 1 elsewhere.
RegressionModel tearing_model(const Geometry& g) {
  const std::size_t values = 3 * g.voxel_count();
  std::vector<float> a1(values, 0.0f), a2(values, 0.0f), a3(values, 0.0f);
  for (int k = 5; k < 8; ++k)
    for (int j = 5; j < 8; ++j)
      for (int i = 6; i < 16; ++i) a1[3 * g.index(i, j, k)] = -6.0f / 800;  // x: -6 mm at 800 ml
  return RegressionModel(g, a1, a2, a3, {100, 800, -300, 300});
}

TEST(UnfoldModel, SmoothsOnlyWhereTheModelTearsUntilItFoldsNowhere) {
  const Geometry g = grid(glm::ivec3(16, 12, 12));
  const RegressionModel torn = tearing_model(g);
  Unfolding report;
  const RegressionModel unfolded = unfold_model(torn, report);
  EXPECT_GT(report.folded_before, 0u);
  EXPECT_LT(report.min_before, 0.0);
  EXPECT_TRUE(report.settled);
  EXPECT_EQ(report.folded_after, 0u);
  EXPECT_GE(report.min_after, 0.05);
  EXPECT_GT(report.rounds, 0);
  for (const BreathingState& state : training_grid(torn.training_range()))
    EXPECT_EQ(jacobian_determinant(unfolded.evaluate(state)).folded_voxels, 0u);
  // Far from the tear (i = 6 at j, k = 5 … 7) the coefficients are untouched, bit for bit.
  std::size_t changed = 0;
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 12; ++j)
      for (int i = 0; i < 16; ++i) {
        const std::size_t v = 3 * g.index(i, j, k);
        const bool moved = unfolded.coefficient_values(1)[v] != torn.coefficient_values(1)[v];
        changed += moved;
        const bool near = std::abs(i - 6) <= 4 && j >= 1 && j <= 11 && k >= 1 && k <= 11;
        if (!near) {
          EXPECT_FALSE(moved) << i << " " << j << " " << k;
        }
      }
  EXPECT_GT(changed, 0u);
  EXPECT_LE(changed, report.voxels_smoothed);
}

TEST(UnfoldModel, KeepsAModelThatFoldsNowhere) {
  const RegressionModel model = smooth_model(grid());
  Unfolding report;
  const RegressionModel same = unfold_model(model, report);
  EXPECT_EQ(report.rounds, 0);
  EXPECT_TRUE(report.settled);
  EXPECT_EQ(report.voxels_smoothed, 0u);
  for (int c = 1; c <= 3; ++c)
    EXPECT_TRUE(std::ranges::equal(same.coefficient_values(c), model.coefficient_values(c)));
}

TEST(SurrogateCalibration, MapsTheOwnVolumeRangeOntoTheTrainingRange) {
  const std::vector<BreathingState> own = {{600, 10}, {300, -200}, {50, 0}, {350, 400}};
  const SurrogateCalibration calibration = calibrate_surrogate(own, {10, 1110, -500, 800});
  EXPECT_DOUBLE_EQ(calibration.scale, 2.0);
  EXPECT_EQ(calibration(own[0]), (BreathingState{1110, 20}));
  EXPECT_EQ(calibration(own[2]), (BreathingState{10, 0}));
  EXPECT_EQ(calibration(own[3]), (BreathingState{610, 800}));
  const std::vector<BreathingState> flat = {{300, 0}, {300, 10}};
  EXPECT_THROW(calibrate_surrogate(flat, {10, 1110, -500, 800}), ModelError);
}

}  // namespace
}  // namespace tidal::motion
