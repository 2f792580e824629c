// `tidal model`, `tidal warp` and `tidal field` as a user runs them: real processes on small
// volumes written to a private folder, exit codes, messages, and the files that come out.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "support/child_process.hpp"
#include "support/limits.hpp"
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
  const volume::PatientPackage package = volume::read_patient(path("patient.vdb"));
  volume::Picture labelled = volume::coronal(package.ct);
  volume::overlay_labels(labelled, package.labels);
  const volume::Picture fit_picture = volume::read_png(path("patient.png"));
  const auto fit_panel = testing::find_panel(fit_picture, labelled);
  ASSERT_TRUE(fit_panel) << "the reference CT with its labels is not in patient.png unchanged";
  testing::expect_explained(fit_picture, *fit_panel);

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
  const volume::Picture warp_picture = volume::read_png(path("warped.png"));
  const auto warp_panel = testing::find_panel(warp_picture, volume::coronal(package.ct));
  ASSERT_TRUE(warp_panel) << "the reference CT is not in warped.png unchanged";
  testing::expect_explained(warp_picture, *warp_panel);
  EXPECT_EQ(testing::grey_bars(warp_picture, warp_panel->y + warp_panel->height).size(), 2u)
      << "the reference and the warped CT each need an HU bar";

  const Result beyond = tidal(
      {"warp", "--model", path("patient.vdb"), "--volume", "5000", "--out", path("beyond.nii.gz")});
  EXPECT_EQ(beyond.exit_code, 0) << beyond.output;
  EXPECT_TRUE(contains(beyond.output, "extrapolates")) << beyond.output;
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_file(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

// What is in a folder besides `expected` (temporaries left behind, say).
std::vector<std::string> strays(const fs::path& folder, const std::vector<std::string>& expected) {
  std::vector<std::string> found;
  for (const auto& entry : fs::directory_iterator(folder)) {
    const std::string name = entry.path().filename().string();
    if (std::find(expected.begin(), expected.end(), name) == expected.end()) found.push_back(name);
  }
  return found;
}

// A package damaged on disk, as 10 of 60 two-byte flips crashed OpenVDB (e.g. at byte 5000):
// every command that reads it says so in one line and exits 1.
TEST_F(TidalMotionTool, ADamagedPackageIsAOneLineErrorForEveryCommand) {
  ASSERT_EQ(fit(write_patient_inputs(breathing_states())).exit_code, 0);
  std::string bytes = read_file(path("patient.vdb"));
  ASSERT_GT(bytes.size(), 5001u);
  bytes[5000] ^= 0x5a;
  bytes[5001] ^= 0x01;
  write_file(path("patient.vdb"), bytes);
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"model", "info", path("patient.vdb")},
        std::vector<std::string>{"model", "info", path("patient.vdb"), "--json"},
        std::vector<std::string>{"warp", "--model", path("patient.vdb"), "--volume", "300", "--out",
                                 path("warped.nii.gz")}}) {
    const Result result = tidal(args);
    EXPECT_EQ(result.exit_code, 1) << args[0] << " " << args[1] << ": " << result.output;
    EXPECT_TRUE(result.output.starts_with("tidal: " + path("patient.vdb") +
                                          ": it fails its integrity check"))
        << result.output;
    EXPECT_EQ(std::count(result.output.begin(), result.output.end(), '\n'), 1) << result.output;
  }
  EXPECT_FALSE(fs::exists(path("warped.nii.gz")));
}

// `ulimit -f` (or a full disk): the write fails, the command says so and exits 1, and the
// package that was there stays as it was.
TEST_F(TidalMotionTool, AFailedWriteKeepsTheOldPackageAndExits1) {
  const std::vector<std::string> fields = write_patient_inputs(breathing_states());
  ASSERT_EQ(fit(fields).exit_code, 0);
  const std::string good = read_file(path("patient.vdb"));
  ASSERT_GT(good.size(), 4000u);
  std::vector<std::string> args = {TIDAL_EXE, "model", "fit", "--fields"};
  args.insert(args.end(), fields.begin(), fields.end());
  for (const char* arg : {"--surrogate", "surrogate.csv", "--reference", "ct.nii.gz", "--labels",
                          "labels.nii.gz", "--out", "patient.vdb"})
    args.push_back(contains(arg, "--") ? arg : path(arg));
  const Result limited = testing::run_limited(args, {.file_size_bytes = 4000});
  EXPECT_EQ(limited.exit_code, 1) << limited.output;
  EXPECT_TRUE(contains(limited.output, "tidal: " + path("patient.vdb") + ": cannot write it"))
      << limited.output;
  EXPECT_FALSE(contains(limited.output, "model fitted")) << limited.output;
  EXPECT_EQ(read_file(path("patient.vdb")), good);
  const std::vector<std::string> inputs_and_outputs = {
      "ct.nii.gz", "labels.nii.gz", "surrogate.csv", "patient.vdb", "patient.png"};
  std::vector<std::string> expected = inputs_and_outputs;
  for (const std::string& field : fields) expected.push_back(fs::path(field).filename().string());
  EXPECT_EQ(strays(folder_, expected), std::vector<std::string>{});
}

TEST_F(TidalMotionTool, AFailedWarpKeepsTheOldOutputAndExits1) {
  ASSERT_EQ(fit(write_patient_inputs(breathing_states())).exit_code, 0);
  for (const char* name : {"warped.nii", "warped.nii.gz", "warped.mha"}) {
    write_file(path(name), "the old file");
    const Result limited = testing::run_limited(
        {TIDAL_EXE, "warp", "--model", path("patient.vdb"), "--volume", "300", "--out", path(name)},
        {.file_size_bytes = 1000});
    EXPECT_EQ(limited.exit_code, 1) << limited.output;
    EXPECT_TRUE(contains(limited.output, "tidal: " + path(name) + ": cannot write it"))
        << limited.output;
    EXPECT_EQ(read_file(path(name)), "the old file") << name;
  }
}

// OpenVDB made a temporary copy of a package in $TMPDIR to read it, warned on stdout when that
// failed (breaking --json) and left the copy behind. Parsed from memory, nothing goes there.
TEST_F(TidalMotionTool, InfoJsonStaysJsonAndLeavesNothingInTheTemporaryFolder) {
  ASSERT_EQ(fit(write_patient_inputs(breathing_states())).exit_code, 0);
  fs::create_directory(path("tmp"));
  const Result info = testing::run_limited(
      {TIDAL_EXE, "model", "info", path("patient.vdb"), "--json"}, {.file_size_bytes = 2000},
      {"TMPDIR=" + path("tmp"), "OPENVDB_TEMP_DIR=" + path("tmp")});
  ASSERT_EQ(info.exit_code, 0) << info.output;
  nlohmann::json described;
  EXPECT_NO_THROW(described = nlohmann::json::parse(info.output)) << info.output;
  EXPECT_EQ(described["phase_count"], 10);
  EXPECT_TRUE(fs::is_empty(path("tmp")));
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
  const volume::Picture ab_picture = volume::read_png(path("ab.png"));
  const auto ab_panel = testing::find_panel(ab_picture, volume::coronal_field(ab));
  ASSERT_TRUE(ab_panel) << "the composed field is not in ab.png unchanged";
  testing::expect_explained(ab_picture, *ab_panel);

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

// Without a font (fontconfig finds none) the picture is still written, only its text is
// missing, and the command says so once and succeeds.
TEST_F(TidalMotionTool, WritesPicturesWithoutTextWhenNoFontIsFound) {
  DisplacementField stretch(small_grid());
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 10; ++j)
      for (int i = 0; i < 12; ++i) stretch.at(i, j, k) = glm::vec3(0.05f * float(i * i), 0, 0);
  volume::write_field(path("a.nii.gz"), stretch);  // a determinant that varies along i
  {
    std::ofstream no_fonts(path("fonts.conf"));
    no_fonts << "<?xml version=\"1.0\"?>\n<!DOCTYPE fontconfig SYSTEM \"fonts.dtd\">\n"
                "<fontconfig></fontconfig>\n";
  }
  const Result done =
      testing::run({"/usr/bin/env", "FONTCONFIG_FILE=" + path("fonts.conf"), TIDAL_EXE, "field",
                    "jacobian", path("a.nii.gz"), "--out", path("jacobian.nii.gz")});
  ASSERT_EQ(done.exit_code, 0) << done.output;
  std::size_t warnings = 0;
  for (std::size_t at = 0; (at = done.output.find("no font found", at)) != std::string::npos; ++at)
    ++warnings;
  EXPECT_EQ(warnings, 1u) << done.output;
  EXPECT_TRUE(contains(done.output, "fonts-dejavu-core")) << done.output;

  const volume::Picture picture = volume::read_png(path("jacobian.png"));
  const volume::Image determinant = volume::read_image(path("jacobian.nii.gz"));
  const auto panel = testing::find_panel(picture, volume::coronal(determinant, -1, 0.0f, 2.0f));
  ASSERT_TRUE(panel) << "the determinant is not in the picture unchanged";
  EXPECT_EQ(testing::ink(picture, {0, 0, picture.width, panel->y}), 0) << "text without a font?";
  EXPECT_EQ(testing::grey_bars(picture, panel->y + panel->height).size(), 1u)
      << "the colour bar needs no font";

  // With the font, the same command writes the text too.
  ASSERT_EQ(
      tidal({"field", "jacobian", path("a.nii.gz"), "--out", path("jacobian.nii.gz")}).exit_code,
      0);
  const volume::Picture with_text = volume::read_png(path("jacobian.png"));
  const auto text_panel =
      testing::find_panel(with_text, volume::coronal(determinant, -1, 0.0f, 2.0f));
  ASSERT_TRUE(text_panel);
  testing::expect_explained(with_text, *text_panel);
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

// Values that cannot be right are refused before any file is read, the flag named: a package
// named .nii (it would be a VDB file), NaN breathing states and tolerances, images named .vdb.
TEST_F(TidalMotionTool, NonsenseFlagsAreBadUsageNamingTheFlag) {
  const std::string in = path("in.nii.gz"), model = path("m.vdb");
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"model", "fit", "--fields", in, in, in, "--surrogate", path("s.csv"), "--reference", in,
        "--labels", in, "--out", path("x.nii")},
       "--out"},
      {{"model", "build", "--study", folder_.string(), "--out", path("x.nii")}, "--out"},
      {{"model", "build", "--study", folder_.string(), "--out", model, "--alpha", "nan"},
       "--alpha"},
      {{"model", "build", "--study", folder_.string(), "--out", model, "--reference", "-1"},
       "--reference"},
      {{"model", "transfer", "--model", model, "--target", in, "--out", path("x.mha")}, "--out"},
      {{"model", "transfer", "--model", model, "--target", in, "--out", model, "--levels", "0"},
       "--levels"},
      {{"model", "eval", "--model", model, "--landmark-volume", "nan"}, "--landmark-volume"},
      {{"model", "eval", "--model", model, "--picture", path("x.nii")}, "--picture"},
      {{"warp", "--model", model, "--volume", "nan", "--out", in}, "--volume"},
      {{"warp", "--model", model, "--volume", "1e39", "--out", in}, "--volume"},
      {{"warp", "--model", model, "--volume", "100", "--out", path("ct.vdb")}, "--out"},
      {{"field", "invert", in, "--out", in, "--tolerance", "nan"}, "--tolerance"},
      {{"field", "invert", in, "--out", in, "--iterations", "0"}, "--iterations"},
      {{"field", "apply", "--field", in, "--input", in, "--output", in, "--default-value", "nan"},
       "--default-value"},
      {{"field", "compose", in, in, "--out", path("c.png")}, "--out"},
      {{"register", "--fixed", in, "--moving", in, "--out", in, "--alpha", "nan"}, "--alpha"},
      {{"register", "--fixed", in, "--moving", in, "--out", in, "--mask-closing", "-inf"},
       "--mask-closing"},
  };
  for (const auto& [args, flag] : cases) {
    const Result result = tidal(args, std::chrono::seconds(20));
    EXPECT_EQ(result.exit_code, 2)
        << args[0] << " " << args[1] << " (" << flag << "): " << result.output;
    EXPECT_TRUE(contains(result.output, flag + ":")) << result.output;
  }
}

TEST_F(TidalMotionTool, FieldVerbsNameTheMissingFile) {
  const Result result = tidal({"field", "jacobian", path("missing.nii.gz")});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(contains(result.output, "missing.nii.gz")) << result.output;
}

}  // namespace
}  // namespace tidal
