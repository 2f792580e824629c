// `tidal model build | transfer | eval` as a user runs them, on small phantoms (32³, 5 phases)
// in a private folder: the package and report that come out, their accuracy against the
// phantom's truth, a patient transferred to itself and to patient-b, the evaluation's JSON, and
// each kind of bad input with its message.
//
// The accuracy bounds are what the method achieved on this phantom (seed 1, 32³ of 12 mm,
// 5 phases; measured at commit 9b334eb), with a margin of about 1.5×: a bound a wrong
// implementation passes tests nothing.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <utility>

#include "support/child_process.hpp"
#include "support/pictures.hpp"
#include "support/scratch_folder.hpp"
#include "volume/io.hpp"
#include "volume/patient.hpp"
#include "volume/picture.hpp"

namespace tidal {
namespace {

namespace fs = std::filesystem;
using testing::contains;
using testing::Result;
using testing::tidal;

nlohmann::json read_json(const fs::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

// The JSON object a command printed after its progress lines.
nlohmann::json json_of(const Result& result) {
  return nlohmann::json::parse(result.output.substr(result.output.find('{')));
}

double mean_error_mm(const nlohmann::json& eval, const char* region) {
  return eval["field_error_mm"][region]["mean"].get<double>();
}

class TidalModelTool : public testing::ScratchFolder {
 protected:
  void SetUp() override {
    ScratchFolder::SetUp();
    const Result made = tidal({"phantom", "--out", path("ph"), "--size", "32", "--phases", "5"});
    ASSERT_EQ(made.exit_code, 0) << made.output;
  }
  std::string study() const { return path("ph/patient-a"); }
  std::string a(const std::string& name) const { return path("ph/patient-a/" + name); }

  Result build(std::vector<std::string> extra = {}) const {
    std::vector<std::string> args = {"model", "build", "--study",
                                     study(), "--out", path("ref.vdb")};
    args.insert(args.end(), extra.begin(), extra.end());
    return tidal(args, std::chrono::seconds(300));
  }
  // The build fails with exit code 1 and a message holding every one of `parts`.
  void expect_build_fails(const std::vector<std::string>& parts,
                          std::vector<std::string> extra = {}) const {
    const Result failed = build(extra);
    EXPECT_EQ(failed.exit_code, 1) << failed.output;
    for (const std::string& part : parts)
      EXPECT_TRUE(contains(failed.output, part)) << failed.output;
    EXPECT_FALSE(fs::exists(path("ref.vdb")));
  }
};

TEST_F(TidalModelTool, BuildWritesThePackageAndTheLeaveOneOutError) {
  const Result built = build();
  ASSERT_EQ(built.exit_code, 0) << built.output;
  EXPECT_TRUE(contains(built.output, "phase 2 of 5 (phase-01.nii.gz)")) << built.output;
  EXPECT_TRUE(contains(built.output, "leave-one-phase-out error")) << built.output;
  const volume::PatientPackage package = volume::read_patient(path("ref.vdb"));
  ASSERT_TRUE(package.a1 && package.a2 && package.a3);
  EXPECT_EQ(package.meta.phase_count, 5);
  EXPECT_EQ(package.meta.reference_phase, 0);
  EXPECT_TRUE(package.ct.geometry.same_grid(volume::read_image(a("phase-00.nii.gz")).geometry));
  const volume::Picture picture = volume::read_png(path("ref.png"));
  volume::Picture labelled = volume::coronal(package.ct);
  volume::overlay_labels(labelled, package.labels);
  const auto panel = testing::find_panel(picture, labelled);
  ASSERT_TRUE(panel) << "the reference CT with its labels is not in ref.png unchanged";
  testing::expect_explained(picture, *panel);

  const nlohmann::json report = read_json(path("ref.json"));
  ASSERT_EQ(report["phases"].size(), 5u);
  EXPECT_EQ(report["phases"][0]["reference"], true);
  EXPECT_LT(report["phases"][2]["metric_after"].get<double>(),
            report["phases"][2]["metric_before"].get<double>());
  const nlohmann::json& loo = report["leave_one_phase_out"];
  ASSERT_EQ(loo["phases"].size(), 5u);
  // Measured: whole body 2.06 mm, lungs 2.73 mm, liver 1.66 mm. The phantom's motion is not
  // linear in (v, v'), so a phase the fit did not see is missed by some: a "leave-one-out" that
  // keeps the phase in its fit scores far less, hence the lower bounds at half.
  for (const auto& [region, measured_mm] :
       {std::pair{"whole_body", 2.06}, std::pair{"lungs", 2.73}, std::pair{"liver", 1.66}}) {
    const double mean = loo["mean_mm"][region].get<double>();
    EXPECT_GT(mean, 0.5 * measured_mm) << region;
    EXPECT_LT(mean, 1.5 * measured_mm) << region;
  }
}

TEST_F(TidalModelTool, BuildsWithTheSlidingRegularizerMoreAccuratelyInTheBody) {
  const Result built = build({"--regularizer", "sliding", "--warp-lung-mask"});
  ASSERT_EQ(built.exit_code, 0) << built.output;
  const nlohmann::json report = read_json(path("ref.json"));
  EXPECT_EQ(report["registration"]["regularizer"], "sliding");
  EXPECT_EQ(report["registration"]["lung_mask"], "reference mask warped to each phase");
  const Result evaluated =
      tidal({"model", "eval", "--model", path("ref.vdb"), "--truth", study(), "--json"});
  ASSERT_EQ(evaluated.exit_code, 0) << evaluated.output;
  const nlohmann::json out = json_of(evaluated);
  // Measured: liver 1.72 mm, lungs 2.26 mm, body 2.30 mm against the true fields; leave one
  // out 1.43 mm over the body. The body bounds are tighter (1.2×) on purpose: the diffusive
  // build gives 3.23 and 2.06 mm there, so a sliding build that does not slide fails them.
  EXPECT_LT(mean_error_mm(out, "liver"), 2.6);
  EXPECT_LT(mean_error_mm(out, "lungs"), 3.4);
  EXPECT_LT(mean_error_mm(out, "body"), 2.8);
  EXPECT_LT(report["leave_one_phase_out"]["mean_mm"]["whole_body"].get<double>(), 1.75);
}

TEST_F(TidalModelTool, EvalAgainstTheTrueFieldsGivesTheMethodsAccuracy) {
  ASSERT_EQ(build().exit_code, 0);
  const Result evaluated = tidal({"model", "eval", "--model", path("ref.vdb"), "--truth", study(),
                                  "--truth-labels", a("labels-00.nii.gz"), "--json"});
  ASSERT_EQ(evaluated.exit_code, 0) << evaluated.output;
  const nlohmann::json out = json_of(evaluated);
  for (const char* label :
       {"background", "body", "lung_left", "lung_right", "liver", "tumour", "ribs", "spine",
        "heart", "kidney_left", "kidney_right", "spleen", "stomach", "aorta", "sternum", "lungs"}) {
    ASSERT_TRUE(out["dice"].contains(label)) << label;
    // The package's labels are these very labels, so DICE is 1: a check of the comparison,
    // not of the model (TransferToPatientB scores labels against another patient's).
    EXPECT_DOUBLE_EQ(out["dice"][label].get<double>(), 1.0) << label;
    ASSERT_TRUE(out["field_error_mm"].contains(label)) << label;
    for (const char* key : {"mean", "p95", "max"})
      EXPECT_TRUE(out["field_error_mm"][label].contains(key)) << label << " " << key;
  }
  // The registered model against the law at 12 mm voxels. Measured: liver 1.95 mm of 11.1 mm
  // of motion, lungs 2.71 mm of 8.65 mm.
  EXPECT_NEAR(out["field_error_mm"]["liver"]["true_motion_mean"].get<double>(), 11.1, 0.1);
  EXPECT_NEAR(out["field_error_mm"]["lungs"]["true_motion_mean"].get<double>(), 8.65, 0.1);
  EXPECT_LT(mean_error_mm(out, "liver"), 2.9);
  EXPECT_LT(mean_error_mm(out, "lungs"), 4.1);
  EXPECT_EQ(out["phases"].size(), 5u);
  EXPECT_TRUE(out.contains("leave_one_phase_out_mm"));

  // Its own surrogate spans its training range: calibrating it changes nothing.
  const Result calibrated = tidal({"model", "eval", "--model", path("ref.vdb"), "--truth", study(),
                                   "--calibrate-surrogate", "--json"});
  ASSERT_EQ(calibrated.exit_code, 0) << calibrated.output;
  const nlohmann::json same = json_of(calibrated);
  EXPECT_NEAR(same["surrogate_calibration"]["scale"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(mean_error_mm(same, "liver"), mean_error_mm(out, "liver"), 1e-9);
  EXPECT_TRUE(out["jacobian"].contains("min"));

  // The picture: the package's CT and labels unchanged, then |φ|, |u_true| and the error, each
  // with its grey bar; a title, panel labels and the files it came from.
  const volume::Picture picture = volume::read_png(path("ref-eval.png"));
  const volume::PatientPackage package = volume::read_patient(path("ref.vdb"));
  volume::Picture labelled = volume::coronal(package.ct);
  volume::overlay_labels(labelled, package.labels);
  const auto panel = testing::find_panel(picture, labelled);
  ASSERT_TRUE(panel) << "the CT with its labels is not in the picture unchanged";
  testing::expect_explained(picture, *panel);
  EXPECT_EQ(testing::grey_bars(picture, panel->y + panel->height).size(), 4u)
      << "HU, |φ|, |u_true| and the error each need a colour bar";
}

TEST_F(TidalModelTool, TransferToItsOwnReferenceKeepsLabelsAndFindsNoMotion) {
  ASSERT_EQ(build().exit_code, 0);
  const Result moved =
      tidal({"model", "transfer", "--model", path("ref.vdb"), "--target", a("phase-00.nii.gz"),
             "--target-labels", a("labels-00.nii.gz"), "--out", path("self.vdb")});
  ASSERT_EQ(moved.exit_code, 0) << moved.output;
  const nlohmann::json report = read_json(path("self.json"));
  EXPECT_GT(report["dice"]["liver"].get<double>(), 0.99);
  EXPECT_GT(report["dice"]["lungs"].get<double>(), 0.99);
  EXPECT_LT(report["psi_magnitude_mm"]["max"].get<double>(), 0.5);
  EXPECT_LT(report["inverse_consistency_mm"]["mean"].get<double>(), 0.05);

  // The transferred model moves like the reference.
  const volume::PatientPackage reference = volume::read_patient(path("ref.vdb"));
  const volume::PatientPackage self = volume::read_patient(path("self.vdb"));
  ASSERT_TRUE(self.a1);
  EXPECT_EQ(self.meta.volume_max_ml, reference.meta.volume_max_ml);
  const double range_ml = reference.meta.volume_max_ml - reference.meta.volume_min_ml;
  double largest_difference_mm = 0, largest_motion_mm = 0;
  for (std::size_t n = 0; n < self.a1->voxels.size(); ++n) {
    largest_difference_mm =
        std::max(largest_difference_mm,
                 double(glm::length(self.a1->voxels[n] - reference.a1->voxels[n])) * range_ml);
    largest_motion_mm =
        std::max(largest_motion_mm, double(glm::length(reference.a1->voxels[n])) * range_ml);
  }
  EXPECT_LT(largest_difference_mm, 0.1 * largest_motion_mm);
}

// The paper's transfer: patient-a's model onto patient-b's breath-hold CT, its carried labels
// scored by DICE against patient-b's own true labels and its motion against patient-b's own
// true fields.
TEST_F(TidalModelTool, TransferToPatientBCarriesLabelsAndMotion) {
  ASSERT_EQ(build().exit_code, 0);
  const std::string b_labels = path("ph/patient-b/labels.nii.gz");
  const Result moved =
      tidal({"model", "transfer", "--model", path("ref.vdb"), "--target",
             path("ph/patient-b/ct.nii.gz"), "--target-labels", b_labels, "--out", path("b.vdb")});
  ASSERT_EQ(moved.exit_code, 0) << moved.output;
  const nlohmann::json report = read_json(path("b.json"));
  // Measured: liver 0.930, lungs 0.901, body 0.893. Patient-a's labels as they are, not
  // carried, give 0.779, 0.760 and 0.837 against patient-b's: the bounds tell them apart.
  EXPECT_GT(report["dice"]["liver"].get<double>(), 0.895);
  EXPECT_GT(report["dice"]["lungs"].get<double>(), 0.85);
  EXPECT_GT(report["dice"]["body"].get<double>(), 0.86);

  const Result evaluated =
      tidal({"model", "eval", "--model", path("b.vdb"), "--truth", path("ph/patient-b"),
             "--truth-labels", b_labels, "--calibrate-surrogate", "--json"});
  ASSERT_EQ(evaluated.exit_code, 0) << evaluated.output;
  const nlohmann::json out = json_of(evaluated);
  for (const char* label : {"liver", "lungs", "body"})
    EXPECT_NEAR(out["dice"][label].get<double>(), report["dice"][label].get<double>(), 1e-12)
        << label;
  // Measured with patient-b's surrogate mapped onto the model's range (× 1.30): liver 2.06 mm
  // of 11.3 mm of motion (3.08 mm uncalibrated), lungs 4.62 mm of 9.96 mm.
  EXPECT_NEAR(out["surrogate_calibration"]["scale"].get<double>(), 1.30, 0.01);
  EXPECT_LT(mean_error_mm(out, "liver"), 2.9);
  EXPECT_LT(mean_error_mm(out, "lungs"), 6.9);
  // Folding nowhere over the training range: the transfer smoothed where it tore.
  EXPECT_TRUE(report["unfolding"]["settled"].get<bool>());
  EXPECT_EQ(out["jacobian"]["folded_voxels"].get<int>(), 0);
  EXPECT_GT(out["jacobian"]["min"].get<double>(), 0.0);
}

TEST_F(TidalModelTool, RefusesAStudyWithoutAPhaseImage) {
  fs::remove(a("phase-02.nii.gz"));
  expect_build_fails({"no image of phase 2 (phase-02.nii.gz)", "surrogate.csv"});
}

TEST_F(TidalModelTool, RefusesAStudyWithoutReferenceLabels) {
  fs::remove(a("labels-00.nii.gz"));
  expect_build_fails({"no labels of the reference phase 0 (labels-00.nii.gz)"});
}

TEST_F(TidalModelTool, RefusesASurrogateWithMoreRowsThanImages) {
  std::ofstream(a("surrogate.csv"), std::ios::app) << "5,20.0,400.0,10.0,0\n";
  expect_build_fails({"no image of phase 5", "surrogate.csv"});
}

TEST_F(TidalModelTool, RefusesASurrogateWithFewerRowsThanImages) {
  std::ifstream in(a("surrogate.csv"));
  std::string text, line;
  for (int n = 0; n < 5 && std::getline(in, line); ++n) text += line + "\n";  // header + 4 rows
  in.close();
  std::ofstream(a("surrogate.csv"), std::ios::trunc) << text;
  expect_build_fails({"5 phase images but 4 rows", "phase-04.nii.gz have no row"});
}

TEST_F(TidalModelTool, RefusesASurrogateWithAPhaseNumberMissing) {
  std::ifstream in(a("surrogate.csv"));
  std::string text, line;
  for (int n = 0; std::getline(in, line); ++n)
    text += (n == 4 ? fmt::format("9{}", line.substr(line.find(','))) : line) + "\n";  // 3 → 9
  in.close();
  std::ofstream(a("surrogate.csv"), std::ios::trunc) << text;
  expect_build_fails({"surrogate.csv:6: phase 4 where phase 3 was expected", "none missing"});
}

TEST_F(TidalModelTool, RefusesPhasesOnDifferentGrids) {
  volume::Image image = volume::read_image(a("phase-03.nii.gz"));
  image.geometry.spacing_mm *= 1.5;
  volume::write_image(a("phase-03.nii.gz"), image);
  expect_build_fails({"phase-03.nii.gz lies on", "must lie on one grid"});
}

TEST_F(TidalModelTool, RefusesReferenceLabelsWithoutLungs) {
  volume::Labels labels = volume::read_labels(a("labels-00.nii.gz"));
  for (auto& id : labels.voxels)
    if (id == 2 || id == 3) id = 1;
  volume::write_labels(a("labels-00.nii.gz"), labels);
  expect_build_fails(
      {"lung mask from", "labels-00.nii.gz (labels 2 and 3) is empty", "--lung-mask"},
      {"--regularizer", "sliding"});
}

TEST_F(TidalModelTool, TransferNamesTheFilesWhenTheImagesCannotBeRegistered) {
  ASSERT_EQ(build().exit_code, 0);
  volume::Image far = volume::read_image(path("ph/patient-b/ct.nii.gz"));
  far.geometry.origin_mm.z += 1000;
  volume::write_image(path("far.nii.gz"), far);
  const Result apart = tidal({"model", "transfer", "--model", path("ref.vdb"), "--target",
                              path("far.nii.gz"), "--out", path("new.vdb")});
  EXPECT_EQ(apart.exit_code, 1) << apart.output;
  EXPECT_TRUE(contains(apart.output, "far.nii.gz")) << apart.output;
  EXPECT_TRUE(contains(apart.output, "ref.vdb")) << apart.output;
  EXPECT_TRUE(contains(apart.output, "hardly overlap")) << apart.output;

  volume::Image scaled = volume::read_image(path("ph/patient-b/ct.nii.gz"));
  for (float& value : scaled.voxels) value = (value + 1000) / 1000;  // not HU
  volume::write_image(path("scaled.nii.gz"), scaled);
  const Result scales = tidal({"model", "transfer", "--model", path("ref.vdb"), "--target",
                               path("scaled.nii.gz"), "--out", path("new.vdb")});
  EXPECT_EQ(scales.exit_code, 1) << scales.output;
  EXPECT_TRUE(contains(scales.output, "scaled.nii.gz")) << scales.output;
  EXPECT_TRUE(contains(scales.output, "different scales")) << scales.output;
  EXPECT_FALSE(fs::exists(path("new.vdb")));
}

TEST_F(TidalModelTool, EvalNamesAMissingTrueFieldAndBadLandmarks) {
  ASSERT_EQ(build().exit_code, 0);
  fs::remove(a("true-field-03.nii.gz"));
  const Result missing = tidal({"model", "eval", "--model", path("ref.vdb"), "--truth", study()});
  EXPECT_EQ(missing.exit_code, 1) << missing.output;
  EXPECT_TRUE(contains(missing.output, "true-field-03.nii.gz: missing")) << missing.output;

  std::ofstream(path("seen.txt")) << "0 0 0\n10 0 -20\n";
  std::ofstream(path("reference.txt")) << "0 0 1\n";
  const Result uneven =
      tidal({"model", "eval", "--model", path("ref.vdb"), "--landmarks", path("seen.txt"),
             path("reference.txt"), "--landmark-volume", "300"});
  EXPECT_EQ(uneven.exit_code, 1) << uneven.output;
  EXPECT_TRUE(contains(uneven.output, "holds 2 points and")) << uneven.output;

  std::ofstream(path("reference.txt"), std::ios::trunc) << "0 0 1\n10 0 -19\n";
  const Result tre =
      tidal({"model", "eval", "--model", path("ref.vdb"), "--landmarks", path("seen.txt"),
             path("reference.txt"), "--landmark-volume", "300", "--json"});
  ASSERT_EQ(tre.exit_code, 0) << tre.output;
  const nlohmann::json out = json_of(tre);
  EXPECT_EQ(out["landmarks"]["points"], 2);
  EXPECT_NEAR(out["landmarks"]["before_mm"]["mean"].get<double>(), 1.0, 1e-6);
}

}  // namespace
}  // namespace tidal
