// `tidal model`, `tidal warp` and `tidal field` as a user runs them: real processes on small
// volumes written to a private folder, exit codes, messages, and the files that come out.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <tuple>

#include "support/child_process.hpp"
#include "support/scratch_folder.hpp"
#include "volume/io.hpp"

namespace tidal {
namespace {

namespace fs = std::filesystem;
using testing::contains;
using testing::Result;
using testing::tidal;
using volume::DisplacementField;
using volume::Geometry;

Geometry small_grid() {
  Geometry g;
  g.size = {12, 10, 8};
  g.spacing_mm = {2.0, 2.0, 2.5};
  g.origin_mm = {-11, -9, 4};
  return g;
}

struct State {
  double volume_ml, flow_ml_s;
};

// The true model: a1 lifts the diaphragm-like lower half, a2 adds a lateral hysteresis term.
glm::vec3 true_motion(int i, int j, int k, const State& s) {
  const glm::vec3 a1(0.0f, 0.001f * float(j), k < 4 ? -0.02f : -0.005f);
  const glm::vec3 a2(0.002f * float(i - 6), 0.0f, 0.001f);
  const glm::vec3 a3(0.5f, -0.25f, 4.0f);
  return a1 * float(s.volume_ml) + a2 * float(s.flow_ml_s) + a3;
}

class TidalMotionTool : public testing::ScratchFolder {
 protected:
  // A reference CT, labels, one field per phase from true_motion, and surrogate.csv.
  std::vector<std::string> write_patient_inputs(const std::vector<State>& states) {
    const Geometry g = small_grid();
    volume::Image ct(g);
    volume::Labels labels(g);
    for (int k = 0; k < g.size.z; ++k)
      for (int j = 0; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i) {
          ct.at(i, j, k) = float(10 * i - 5 * j + 40 * k - 300);
          labels.at(i, j, k) = i > 3 && i < 9 ? 4 : 1;
        }
    volume::write_image(path("ct.nii.gz"), ct);
    volume::write_labels(path("labels.nii.gz"), labels);
    std::ofstream csv(path("surrogate.csv"));
    csv << "phase,time_s,volume_ml,flow_ml_s,reference\n";
    std::vector<std::string> fields;
    for (std::size_t n = 0; n < states.size(); ++n) {
      DisplacementField u(g);
      for (int k = 0; k < g.size.z; ++k)
        for (int j = 0; j < g.size.y; ++j)
          for (int i = 0; i < g.size.x; ++i) u.at(i, j, k) = true_motion(i, j, k, states[n]);
      fields.push_back(path(fmt::format("field-{:02}.nii.gz", n)));
      volume::write_field(fields.back(), u);
      csv << fmt::format("{},{},{},{},{}\n", n, 0.3 * double(n), states[n].volume_ml,
                         states[n].flow_ml_s, n == 0 ? 1 : 0);
    }
    return fields;
  }

  Result fit(const std::vector<std::string>& fields, const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"model", "fit", "--fields"};
    args.insert(args.end(), fields.begin(), fields.end());
    for (const char* arg : {"--surrogate", "surrogate.csv", "--reference", "ct.nii.gz", "--labels",
                            "labels.nii.gz", "--out", "patient.vdb"})
      args.push_back(contains(arg, "--") ? arg : path(arg));
    args.insert(args.end(), extra.begin(), extra.end());
    return tidal(args);
  }
};

std::vector<State> breathing_states() {
  std::vector<State> states;
  for (int n = 0; n < 10; ++n) {
    const double phase = 2 * 3.14159265358979 * n / 10;
    states.push_back(
        {400 + 300 * std::cos(phase), -500 * std::sin(phase) + 40 * std::cos(2 * phase)});
  }
  return states;
}

TEST_F(TidalMotionTool, FitThenWarpReproducesATrainingPhase) {
  const std::vector<State> states = breathing_states();
  const Result fitted = fit(write_patient_inputs(states));
  ASSERT_EQ(fitted.exit_code, 0) << fitted.output;
  EXPECT_TRUE(contains(fitted.output, "fitted on 10 phases")) << fitted.output;
  EXPECT_TRUE(fs::exists(path("patient.png")));

  const Result info = tidal({"model", "info", path("patient.vdb"), "--json"});
  ASSERT_EQ(info.exit_code, 0) << info.output;
  const nlohmann::json described = nlohmann::json::parse(info.output);
  EXPECT_EQ(described["phase_count"], 10);
  EXPECT_EQ(described["reference_phase"], 0);
  EXPECT_EQ(described["has_model"], true);
  EXPECT_DOUBLE_EQ(described["volume_max_ml"].get<double>(), 700.0);
  EXPECT_EQ(described["size"], nlohmann::json({12, 10, 8}));

  const State s = states[3];
  const Result warped =
      tidal({"warp", "--model", path("patient.vdb"), "--volume", fmt::format("{}", s.volume_ml),
             "--flow", fmt::format("{}", s.flow_ml_s), "--out", path("warped.nii.gz"),
             "--field-out", path("phi.nii.gz"), "--labels-out", path("warped-labels.nii.gz")});
  ASSERT_EQ(warped.exit_code, 0) << warped.output;
  EXPECT_FALSE(contains(warped.output, "extrapolates")) << warped.output;
  const DisplacementField phi = volume::read_field(path("phi.nii.gz"));
  ASSERT_TRUE(phi.geometry.same_grid(small_grid()));
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 10; ++j)
      for (int i = 0; i < 12; ++i)
        ASSERT_LT(glm::length(phi.at(i, j, k) - true_motion(i, j, k, s)), 1e-4f);
  EXPECT_TRUE(fs::exists(path("warped.nii.gz")));
  EXPECT_TRUE(fs::exists(path("warped-labels.nii.gz")));
  EXPECT_TRUE(fs::exists(path("warped.png")));

  const Result beyond = tidal(
      {"warp", "--model", path("patient.vdb"), "--volume", "5000", "--out", path("beyond.nii.gz")});
  EXPECT_EQ(beyond.exit_code, 0) << beyond.output;
  EXPECT_TRUE(contains(beyond.output, "extrapolates")) << beyond.output;
}

TEST_F(TidalMotionTool, FitReportsNoResidualForLinearMotion) {
  const Result fitted = fit(write_patient_inputs(breathing_states()), {"--residual"});
  ASSERT_EQ(fitted.exit_code, 0) << fitted.output;
  EXPECT_TRUE(contains(fitted.output, "|φ − u| in mm")) << fitted.output;
  EXPECT_TRUE(contains(fitted.output, "mean residual over all phases: 0.0000 mm")) << fitted.output;
}

TEST_F(TidalMotionTool, FitRefusesADegenerateSurrogate) {
  std::vector<State> states;
  for (int n = 0; n < 5; ++n) states.push_back({100.0 * n, 0.0});
  const Result fitted = fit(write_patient_inputs(states));
  EXPECT_EQ(fitted.exit_code, 1) << fitted.output;
  EXPECT_TRUE(contains(fitted.output, "condition number")) << fitted.output;
  EXPECT_FALSE(fs::exists(path("patient.vdb")));
}

TEST_F(TidalMotionTool, FitRefusesFewerFieldsThanPhases) {
  std::vector<std::string> fields = write_patient_inputs(breathing_states());
  fields.pop_back();
  const Result fitted = fit(fields);
  EXPECT_EQ(fitted.exit_code, 2) << fitted.output;
  EXPECT_TRUE(contains(fitted.output, "10 phases, but --fields names 9 files")) << fitted.output;
}

TEST_F(TidalMotionTool, FitRefusesAFieldOnAnotherGrid) {
  const std::vector<std::string> fields = write_patient_inputs(breathing_states());
  Geometry other = small_grid();
  other.spacing_mm.x = 3.0;
  volume::write_field(fields[4], DisplacementField(other));
  const Result fitted = fit(fields);
  EXPECT_EQ(fitted.exit_code, 1) << fitted.output;
  EXPECT_TRUE(contains(fitted.output, "field-04.nii.gz")) << fitted.output;
}

TEST_F(TidalMotionTool, FieldVerbsOnConstantFields) {
  const Geometry g = small_grid();
  volume::write_field(path("a.nii.gz"), DisplacementField(g, glm::vec3(2.0f, 0.0f, -2.5f)));
  volume::write_field(path("b.nii.gz"), DisplacementField(g, glm::vec3(0.0f, 4.0f, 0.0f)));

  ASSERT_EQ(
      tidal({"field", "compose", path("a.nii.gz"), path("b.nii.gz"), "--out", path("ab.nii.gz")})
          .exit_code,
      0);
  // a moves one voxel along i and back one along k; beyond the grid b is 0.
  const DisplacementField ab = volume::read_field(path("ab.nii.gz"));
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const bool inside = i + 1 < g.size.x && k - 1 >= 0;
        ASSERT_EQ(ab.at(i, j, k),
                  inside ? glm::vec3(2.0f, 4.0f, -2.5f) : glm::vec3(2.0f, 0.0f, -2.5f));
      }
  EXPECT_TRUE(fs::exists(path("ab.png")));

  const Result inverted = tidal({"field", "invert", path("a.nii.gz"), "--out", path("inv.nii.gz")});
  ASSERT_EQ(inverted.exit_code, 0) << inverted.output;
  EXPECT_TRUE(contains(inverted.output, "mean 0.0000 mm")) << inverted.output;
  for (const glm::vec3& d : volume::read_field(path("inv.nii.gz")).voxels)
    ASSERT_EQ(d, glm::vec3(-2.0f, 0.0f, 2.5f));

  const Result jacobian = tidal({"field", "jacobian", path("a.nii.gz"), "--json"});
  ASSERT_EQ(jacobian.exit_code, 0) << jacobian.output;
  const nlohmann::json stats = nlohmann::json::parse(jacobian.output);
  EXPECT_EQ(stats["min"], 1.0);
  EXPECT_EQ(stats["max"], 1.0);
  EXPECT_EQ(stats["folded_voxels"], 0);

  // A whole-voxel shift (one voxel along i, -1 along k) moves the image exactly.
  volume::Image image(g);
  for (std::size_t n = 0; n < image.voxels.size(); ++n) image.voxels[n] = float(n % 37) * 10.0f;
  volume::write_image(path("image.nii.gz"), image);
  const Result applied =
      tidal({"field", "apply", "--field", path("a.nii.gz"), "--input", path("image.nii.gz"),
             "--output", path("moved.nii.gz"), "--default-value", "-1000"});
  ASSERT_EQ(applied.exit_code, 0) << applied.output;
  const volume::Image moved = volume::read_image(path("moved.nii.gz"));
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const bool inside = i + 1 < g.size.x && k - 1 >= 0;
        ASSERT_EQ(moved.at(i, j, k), inside ? image.at(i + 1, j, k - 1) : -1000.0f);
      }
}

// plastimatch when configured (TIDAL_PEERS found it), else the tests that compare with it skip.
#ifdef TIDAL_HAVE_PLASTIMATCH
constexpr bool kPlastimatchBuilt = true;
#else
constexpr bool kPlastimatchBuilt = false;
#endif

// plastimatch, the peer whose verbs these are, warps the same image by the same field to the
// same values: the field's direction (x maps to x + u(x)) and its units agree.
TEST_F(TidalMotionTool, ApplyAgreesWithPlastimatchConvertXf) {
  if (!kPlastimatchBuilt) GTEST_SKIP() << "built without plastimatch (TIDAL_PEERS)";
  const Geometry g = small_grid();
  volume::Image image(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        image.at(i, j, k) = float(200 * std::sin(0.7 * i) + 150 * std::cos(0.5 * j) + 90 * k);
  volume::write_image(path("image.nii.gz"), image);
  const std::string synth = fmt::format(
      "plastimatch synth-vf --fixed {} --xf-gauss --gauss-center \"-1 0 12\" --gauss-mag "
      "\"3 -2 4\" --gauss-std \"8 8 8\" --output {} > /dev/null 2>&1",
      path("image.nii.gz"), path("vf.nii.gz"));
  ASSERT_EQ(std::system(synth.c_str()), 0) << synth;
  const std::string convert = fmt::format(
      "plastimatch convert --xf {} --input {} --output-img {} --default-value -1000 > /dev/null "
      "2>&1",
      path("vf.nii.gz"), path("image.nii.gz"), path("plastimatch.nii.gz"));
  ASSERT_EQ(std::system(convert.c_str()), 0) << convert;
  const Result applied =
      tidal({"field", "apply", "--field", path("vf.nii.gz"), "--input", path("image.nii.gz"),
             "--output", path("tidal.nii.gz"), "--default-value", "-1000"});
  ASSERT_EQ(applied.exit_code, 0) << applied.output;

  const volume::Image theirs = volume::read_image(path("plastimatch.nii.gz"));
  const volume::Image ours = volume::read_image(path("tidal.nii.gz"));
  ASSERT_TRUE(theirs.geometry.same_grid(ours.geometry));
  double largest_difference = 0, largest_change = 0;
  for (std::size_t n = 0; n < ours.voxels.size(); ++n) {
    largest_difference =
        std::max(largest_difference, double(std::abs(ours.voxels[n] - theirs.voxels[n])));
    largest_change = std::max(largest_change, double(std::abs(ours.voxels[n] - image.voxels[n])));
  }
  EXPECT_GT(largest_change, 50.0);      // the field does move the image
  EXPECT_LT(largest_difference, 0.01);  // and both tools move it alike (HU)
}

// plastimatch's `compose A B C` applies A first, then B, as `tidal field compose A B` does.
// Where x + A(x) leaves B's grid, plastimatch writes 0; Tidal keeps A(x) (B is 0 there, as in
// ITK's displacement-field transform).
TEST_F(TidalMotionTool, ComposeAgreesWithPlastimatchCompose) {
  if (!kPlastimatchBuilt) GTEST_SKIP() << "built without plastimatch (TIDAL_PEERS)";
  volume::write_image(path("image.nii.gz"), volume::Image(small_grid()));
  for (const auto& [name, centre, magnitude] :
       {std::tuple{"a", "-1 0 12", "3 -2 4"}, std::tuple{"b", "4 -3 10", "0 0 5"}}) {
    const std::string synth = fmt::format(
        "plastimatch synth-vf --fixed {} --xf-gauss --gauss-center \"{}\" --gauss-mag \"{}\" "
        "--gauss-std \"8 8 8\" --output {} > /dev/null 2>&1",
        path("image.nii.gz"), centre, magnitude, path(std::string(name) + ".nii.gz"));
    ASSERT_EQ(std::system(synth.c_str()), 0) << synth;
  }
  const std::string compose =
      fmt::format("plastimatch compose {} {} {} > /dev/null 2>&1", path("a.nii.gz"),
                  path("b.nii.gz"), path("theirs.nii.gz"));
  ASSERT_EQ(std::system(compose.c_str()), 0) << compose;
  const Result ours =
      tidal({"field", "compose", path("a.nii.gz"), path("b.nii.gz"), "--out", path("ours.nii.gz")});
  ASSERT_EQ(ours.exit_code, 0) << ours.output;
  const DisplacementField theirs_field = volume::read_field(path("theirs.nii.gz"));
  const DisplacementField ours_field = volume::read_field(path("ours.nii.gz"));
  const DisplacementField a = volume::read_field(path("a.nii.gz"));
  ASSERT_EQ(theirs_field.voxels.size(), ours_field.voxels.size());
  const Geometry& g = a.geometry;
  std::size_t compared = 0;
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const glm::dvec3 lands =
            g.to_ijk(g.to_xyz(glm::dvec3(i, j, k)) + glm::dvec3(a.at(i, j, k)));
        const bool inside_b = glm::all(glm::greaterThanEqual(lands, glm::dvec3(-0.5))) &&
                              glm::all(glm::lessThanEqual(lands, glm::dvec3(g.size) - 0.5));
        const glm::vec3 expected = inside_b ? theirs_field.at(i, j, k) : a.at(i, j, k);
        ASSERT_LT(glm::length(ours_field.at(i, j, k) - expected), 1e-3f)
            << i << " " << j << " " << k;
        compared += inside_b;
      }
  EXPECT_GT(compared, g.voxel_count() * 9 / 10);
}

TEST_F(TidalMotionTool, FieldVerbsNameTheMissingFile) {
  const Result result = tidal({"field", "jacobian", path("missing.nii.gz")});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(contains(result.output, "missing.nii.gz")) << result.output;
}

}  // namespace
}  // namespace tidal
