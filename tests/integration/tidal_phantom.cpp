// `tidal phantom` as a user runs it: the folder layout the docs, the tests and the other
// commands agree on (docs/phantom.md), readable by Tidal's own readers.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "motion/surrogate_table.hpp"
#include "support/child_process.hpp"
#include "support/scratch_folder.hpp"
#include "volume/io.hpp"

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

TEST_F(TidalPhantom, RefusesSizesAndPhasesThatCannotWork) {
  EXPECT_EQ(tidal({"phantom", "--out", folder_.string(), "--size", "4"}).exit_code, 2);
  EXPECT_EQ(tidal({"phantom", "--out", folder_.string(), "--phases", "2"}).exit_code, 2);
  EXPECT_EQ(tidal({"phantom"}).exit_code, 2);  // --out is required
}

// Values that were ignored (--spacing 0 or nan: the default spacing) or wrapped (--seed -1:
// 18446744073709551615) are refused, the flag named.
TEST_F(TidalPhantom, RefusesNonsenseFlagsNamingThem) {
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"--spacing", "0"}, "--spacing"},      {{"--spacing", "nan"}, "--spacing"},
      {{"--spacing", "-2"}, "--spacing"},     {{"--seed", "-1"}, "--seed"},
      {{"--seed", "1.5"}, "--seed"},          {{"--phases", "nan"}, "--phases"},
      {{"--threads", "100000"}, "--threads"},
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
