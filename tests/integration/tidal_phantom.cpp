// `tidal phantom` as a user runs it: the folder layout the docs, the tests and the other
// commands agree on (docs/phantom.md), readable by Tidal's own readers.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "motion/phantom.hpp"
#include "motion/surrogate_table.hpp"
#include "support/child_process.hpp"
#include "support/pictures.hpp"
#include "support/scratch_folder.hpp"
#include "volume/io.hpp"
#include "volume/picture.hpp"

namespace tidal {
namespace {

namespace fs = std::filesystem;
using testing::contains;
using testing::Result;
using testing::tidal;

using TidalPhantom = testing::ScratchFolder;

std::string phase_file(const char* stem, int phase) {
  char name[64];
  std::snprintf(name, sizeof name, "%s-%02d.nii.gz", stem, phase);
  return name;
}

TEST_F(TidalPhantom, WritesBothPatientsInTheDocumentedLayout) {
  const Result run = tidal({"phantom", "--out", folder_.string(), "--size", "48", "--seed", "3"});
  ASSERT_EQ(run.exit_code, 0) << run.output;

  std::ifstream labels_json(folder_ / "labels.json");
  const auto names = nlohmann::json::parse(labels_json);
  for (const char* name : {"body", "lung_left", "lung_right", "liver", "tumour", "ribs", "spine",
                           "heart", "kidney_left", "kidney_right"}) {
    bool found = false;
    for (const auto& [id, value] : names.items()) found |= value == name;
    EXPECT_TRUE(found) << name;
  }

  const fs::path a = folder_ / "patient-a";
  const motion::SurrogateTable surrogate = motion::read_surrogate_table(a / "surrogate.csv");
  ASSERT_EQ(surrogate.phases.size(), 14u);
  for (const auto& p : surrogate.phases)
    EXPECT_LE(p.state.volume_ml, surrogate.phases[surrogate.reference_phase].state.volume_ml);
  for (int phase = 0; phase < 14; ++phase) {
    EXPECT_TRUE(fs::exists(a / phase_file("phase", phase))) << phase;
    EXPECT_TRUE(fs::exists(a / phase_file("labels", phase))) << phase;
    EXPECT_TRUE(fs::exists(a / phase_file("true-field", phase))) << phase;
  }
  const volume::Image ct = volume::read_image(a / phase_file("phase", 0));
  EXPECT_EQ(ct.geometry.size, glm::ivec3(48));
  EXPECT_NEAR(ct.geometry.spacing_mm.x, 8.0, 1e-6);
  const volume::DisplacementField zero =
      volume::read_field(a / phase_file("true-field", surrogate.reference_phase));
  for (const glm::vec3& u : zero.voxels) ASSERT_EQ(u, glm::vec3(0.0f));
  EXPECT_TRUE(fs::exists(a / "phases.png"));
  EXPECT_TRUE(fs::exists(a / "breathing.png"));
  EXPECT_TRUE(fs::exists(a / "spirometry.csv"));

  const fs::path b = folder_ / "patient-b";
  const volume::Image breath_hold = volume::read_image(b / "ct.nii.gz");
  const volume::Labels labels = volume::read_labels(b / "labels.nii.gz");
  EXPECT_TRUE(labels.geometry.same_grid(breath_hold.geometry));
  EXPECT_NE(breath_hold.voxels, ct.voxels);  // another patient
  const motion::SurrogateTable own = motion::read_surrogate_table(b / "surrogate.csv");
  ASSERT_EQ(own.phases.size(), 14u);
  for (int phase = 0; phase < 14; ++phase)
    EXPECT_TRUE(fs::exists(b / phase_file("true-field", phase))) << phase;
  EXPECT_FALSE(fs::exists(b / phase_file("phase", 0)));  // its 4D CT is what Tidal predicts
  EXPECT_TRUE(fs::exists(b / "ct.png"));
}

// The coronal plane of `ct` that `figure` shows unchanged (its first panel), and where.
std::optional<std::pair<int, volume::Box>> shown_plane(const volume::Picture& figure,
                                                       const volume::Image& ct) {
  for (int j = 0; j < ct.geometry.size.y; ++j)
    if (auto at = testing::find_panel(figure, volume::coronal(ct, j))) return std::pair{j, *at};
  return std::nullopt;
}

// A block of `size` × `size` pixels of `colour`: a legend's swatch, not a curve's dot.
bool has_swatch(const volume::Picture& picture, volume::Rgb colour, int size = 10) {
  for (int y = 0; y + size <= picture.height; ++y)
    for (int x = 0; x + size <= picture.width; ++x) {
      bool all = true;
      for (int dy = 0; all && dy < size; ++dy)
        for (int dx = 0; all && dx < size; ++dx) all = picture.at(x + dx, y + dy) == colour;
      if (all) return true;
    }
  return false;
}

TEST_F(TidalPhantom, PicturesSayWhatTheyShow) {
  const Result run = tidal({"phantom", "--out", folder_.string(), "--size", "32", "--phases", "5"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const fs::path a = folder_ / "patient-a";
  const motion::SurrogateTable surrogate = motion::read_surrogate_table(a / "surrogate.csv");
  int exhale = 0;
  for (const auto& p : surrogate.phases)
    if (p.state.volume_ml < surrogate.phases[exhale].state.volume_ml) exhale = p.phase;

  // phases.png: the reference CT through the tumour, unchanged, with title, labels, HU bars.
  const volume::Picture phases = volume::read_png(a / "phases.png");
  const volume::Image reference = volume::read_image(a / phase_file("phase", 0));
  const auto shown = shown_plane(phases, reference);
  ASSERT_TRUE(shown) << "the reference phase's slice is not in phases.png unchanged";
  const auto [plane, panel] = *shown;
  testing::expect_explained(phases, panel);
  EXPECT_EQ(testing::grey_bars(phases, panel.y + panel.height).size(), 4u) << "one HU bar a panel";
  EXPECT_TRUE(has_swatch(phases, volume::label_colour(std::int32_t(motion::Tissue::liver))))
      << "no legend entry for the liver";

  // true-field-NN.png: the field over the reference CT, with its colour wheel.
  std::string field_name = phase_file("true-field", exhale);
  field_name.replace(field_name.find(".nii.gz"), 7, ".png");
  const volume::Picture field_png = volume::read_png(a / field_name);
  const volume::DisplacementField field = volume::read_field(a / phase_file("true-field", exhale));
  const auto field_at =
      testing::find_panel(field_png, volume::coronal_field(field, plane, 0, &reference));
  ASSERT_TRUE(field_at) << "the field's slice is not in its picture unchanged";
  testing::expect_explained(field_png, *field_at);
  int wheel = 0;  // the wheel's edge pointing right (patient left) is fully saturated cyan
  for (int y = field_at->y + field_at->height; y < field_png.height; ++y)
    for (int x = 0; x < field_png.width; ++x)
      wheel += field_png.at(x, y) == volume::field_colour(1, 0, 1);
  EXPECT_GE(wheel, 1);

  // breathing.png: plots with a title, tick values and axis titles, and a legend.
  const volume::Picture breathing = volume::read_png(a / "breathing.png");
  EXPECT_GT(testing::ink(breathing, {0, 0, breathing.width, 30}), 150) << "no title";
  EXPECT_GT(testing::ink(breathing, {14, 100, 22, 250}), 60) << "no vertical axis title";
  EXPECT_TRUE(has_swatch(breathing, {214, 39, 40})) << "no legend for the inhaling phases";
  EXPECT_GT(testing::ink(breathing, {0, breathing.height - 26, breathing.width, 26}), 30);

  // patient-b's ct.png: its breath-hold CT, the same way.
  const volume::Picture ct_png = volume::read_png(folder_ / "patient-b" / "ct.png");
  const auto b_shown = shown_plane(ct_png, volume::read_image(folder_ / "patient-b" / "ct.nii.gz"));
  ASSERT_TRUE(b_shown);
  testing::expect_explained(ct_png, b_shown->second);
}

TEST_F(TidalPhantom, ClinicalRealismWritesAnisotropicPhasesWithNoiseOfTheirOwn) {
  const Result run = tidal({"phantom", "--out", folder_.string(), "--size", "24,24,20", "--realism",
                            "clinical", "--phases", "4"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const fs::path a = folder_ / "patient-a";
  const volume::Image first = volume::read_image(a / phase_file("phase", 0));
  const volume::Image second = volume::read_image(a / phase_file("phase", 2));
  EXPECT_EQ(first.geometry.size, glm::ivec3(24, 24, 20));
  EXPECT_NEAR(first.geometry.spacing_mm.x, 16.0, 1e-6);  // 384 mm across the body
  EXPECT_NEAR(first.geometry.spacing_mm.z, 16.0 * 5 / 3, 1e-6);
  // Behind the spine nothing moves; there the two phases differ by their noise alone.
  const volume::DisplacementField field = volume::read_field(a / phase_file("true-field", 2));
  std::size_t still = 0, differ = 0;
  for (std::size_t n = 0; n < field.voxels.size(); ++n)
    if (field.voxels[n] == glm::vec3(0.0f) && first.voxels[n] > -500) {
      ++still;
      differ += first.voxels[n] != second.voxels[n];
    }
  EXPECT_GT(still, 100u);
  EXPECT_EQ(differ, still);
  std::ifstream about_file(folder_ / "phantom.json");
  const auto about = nlohmann::json::parse(about_file);
  EXPECT_EQ(about["realism"], "clinical");
  EXPECT_EQ(about["noise"], "per phase");

  const Result spaced = tidal({"phantom", "--out", (folder_ / "spaced").string(), "--size", "16",
                               "--spacing", "20,20,30", "--phases", "3"});
  ASSERT_EQ(spaced.exit_code, 0) << spaced.output;
  const volume::Image ct = volume::read_image(folder_ / "spaced" / "patient-b" / "ct.nii.gz");
  EXPECT_EQ(ct.geometry.spacing_mm, glm::dvec3(20, 20, 30));
  EXPECT_NEAR(ct.geometry.origin_mm.z, -7.5 * 30, 1e-6);  // centred on the body's axis
}

TEST_F(TidalPhantom, RefusesSizesAndPhasesThatCannotWork) {
  EXPECT_EQ(tidal({"phantom", "--out", folder_.string(), "--size", "4"}).exit_code, 2);
  EXPECT_EQ(tidal({"phantom", "--out", folder_.string(), "--phases", "2"}).exit_code, 2);
  EXPECT_EQ(tidal({"phantom"}).exit_code, 2);  // --out is required
  const Result two = tidal({"phantom", "--out", folder_.string(), "--size", "16,16"});
  EXPECT_EQ(two.exit_code, 2);
  EXPECT_TRUE(contains(two.output, "--size: give one value or three")) << two.output;
}

// Values that were ignored (--spacing 0 or nan: the default spacing) or wrapped (--seed -1:
// 18446744073709551615) are refused, the flag named.
TEST_F(TidalPhantom, RefusesNonsenseFlagsNamingThem) {
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"--spacing", "0"}, "--spacing"},      {{"--spacing", "nan"}, "--spacing"},
      {{"--spacing", "-2"}, "--spacing"},     {{"--seed", "-1"}, "--seed"},
      {{"--seed", "1.5"}, "--seed"},          {{"--phases", "nan"}, "--phases"},
      {{"--threads", "100000"}, "--threads"}, {{"--spacing", "1,2"}, "--spacing"},
      {{"--spacing", "1,0,2"}, "--spacing"},  {{"--realism", "real"}, "--realism"},
  };
  for (const auto& [flags, flag] : cases) {
    std::vector<std::string> args = {"phantom", "--out", folder_.string(), "--size", "16"};
    args.insert(args.end(), flags.begin(), flags.end());
    const Result result = tidal(args, std::chrono::seconds(60));
    EXPECT_EQ(result.exit_code, 2) << flags[0] << " " << flags[1] << ": " << result.output;
    EXPECT_TRUE(contains(result.output, flag + ":")) << result.output;
  }
}

TEST_F(TidalPhantom, SaysWhatToDoWhenTheFolderCannotBeWritten) {
  const Result run = tidal({"phantom", "--out", "/proc/tidal-phantom", "--size", "16"});
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_NE(run.output.find("/proc/tidal-phantom"), std::string::npos) << run.output;
}

}  // namespace
}  // namespace tidal
