// `tidal eval landmarks` as a lab runs it: DIR-Lab and elastix point files against a field,
// values computed by hand, the phantom's own landmarks through its true fields, bad input.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "support/child_process.hpp"
#include "support/scratch_folder.hpp"
#include "volume/io.hpp"

namespace tidal {
namespace {

namespace fs = std::filesystem;
using testing::contains;
using testing::Result;
using testing::tidal;

using TidalEval = testing::ScratchFolder;

nlohmann::json json_of(const Result& result) {
  return nlohmann::json::parse(result.output.substr(result.output.find('{')));
}

// 10³ voxels of 2 × 2 × 4 mm from (−10, 0, 5) mm, and on them u = (1, 2, −2) everywhere.
std::string constant_field(const fs::path& path) {
  volume::Geometry grid;
  grid.size = glm::ivec3(10);
  grid.spacing_mm = glm::dvec3(2, 2, 4);
  grid.origin_mm = glm::dvec3(-10, 0, 5);
  volume::write_field(path, volume::DisplacementField(grid, glm::vec3(1, 2, -2)));
  return path.string();
}

std::string write(const fs::path& path, const std::string& text) {
  std::ofstream(path) << text;
  return path.string();
}

TEST_F(TidalEval, LandmarkErrorOfAConstantShiftInBothFormats) {
  const std::string field = constant_field(file("u.nii.gz"));
  // Fixed (0, 0, 10) and (−9, 17, 6) mm, moved by u to (1, 2, 8) and (−8, 19, 4); the moving
  // points miss those by 0 and 5 mm. DIR-Lab indices from 1: (0, 0, 10) mm is voxel (5, 0,
  // 1.25) from 0; the moving ones (1, 2, 8) and (−5, 23, 4) are (5.5, 1, 0.75) and (2.5, 11.5,
  // −0.25).
  const std::pair<std::string, std::string> pairs[] = {
      {write(file("f.pts"), "point\n2\n0 0 10\n-9 17 6\n"),
       write(file("m.pts"), "point\n2\n1 2 8\n-5 23 4\n")},
      {write(file("f.txt"), "6\t1\t2.25\n1.5\t9.5\t1.25\n"),
       write(file("m.txt"), "6.5\t2\t1.75\n3.5\t12.5\t0.75\n")},
  };
  for (const auto& [fixed, moving] : pairs) {
    SCOPED_TRACE(fixed);
    const Result run = tidal({"eval", "landmarks", "--fixed-points", fixed, "--moving-points",
                              moving, "--field", field, "--json"});
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const nlohmann::json out = json_of(run);
    EXPECT_EQ(out["points"], 2);
    EXPECT_NEAR(out["per_point_mm"][0].get<double>(), 0.0, 1e-5);
    EXPECT_NEAR(out["per_point_mm"][1].get<double>(), 5.0, 1e-5);
    EXPECT_NEAR(out["tre_mm"]["mean"].get<double>(), 2.5, 1e-5);
    EXPECT_NEAR(out["tre_mm"]["sd"].get<double>(), std::sqrt(12.5), 1e-5);
    EXPECT_NEAR(out["tre_mm"]["p95"].get<double>(), 5.0, 1e-5);
    EXPECT_NEAR(out["tre_mm"]["max"].get<double>(), 5.0, 1e-5);
    EXPECT_NEAR(out["before_mm"]["mean"].get<double>(), 0.5 * (3.0 + std::sqrt(56.0)), 1e-5);
  }
  const Result text = tidal({"eval", "landmarks", "--fixed-points", pairs[1].first,
                             "--moving-points", pairs[1].second, "--field", field});
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_TRUE(contains(text.output, "TRE over 2 landmark pairs (dirlab, dirlab): mean 2.500 mm"))
      << text.output;
}

// The phantom's landmarks carried by its own true fields: what is left is the trilinear
// interpolation of the true field between voxel centres.
TEST_F(TidalEval, PhantomLandmarksThroughTheTrueFieldScoreAboutZero) {
  const Result phantom = tidal({"phantom", "--out", folder_.string(), "--size", "64,64,48",
                                "--realism", "clinical", "--phases", "4"});
  ASSERT_EQ(phantom.exit_code, 0) << phantom.output;
  const fs::path a = folder_ / "patient-a";
  for (const char* phase : {"01", "02", "03"}) {
    for (const char* ending : {".txt", ".pts"}) {
      SCOPED_TRACE(std::string(phase) + ending);
      const Result run =
          tidal({"eval", "landmarks", "--fixed-points",
                 (a / ("landmarks-" + std::string(phase) + ending)).string(), "--moving-points",
                 (a / ("landmarks-00" + std::string(ending))).string(), "--field",
                 (a / ("true-field-" + std::string(phase) + ".nii.gz")).string(), "--json"});
      ASSERT_EQ(run.exit_code, 0) << run.output;
      const nlohmann::json out = json_of(run);
      EXPECT_GT(out["points"].get<int>(), 150);
      EXPECT_GT(out["before_mm"]["max"].get<double>(), 5.0);  // they did move
      EXPECT_LT(out["tre_mm"]["mean"].get<double>(), 0.1);
      EXPECT_LT(out["tre_mm"]["p95"].get<double>(), 0.5);
    }
  }
}

TEST_F(TidalEval, BadLandmarkFilesNameFileAndLine) {
  const std::string field = constant_field(file("u.nii.gz"));
  const std::string good = write(file("good.pts"), "point\n2\n0 0 10\n0 0 10\n");
  const std::string broken = write(file("broken.txt"), "1 1 1\n1 1 x\n");
  const std::string short_count = write(file("short.pts"), "point\n3\n0 0 10\n0 0 10\n");
  const std::string three = write(file("three.pts"), "point\n3\n0 0 10\n0 0 10\n0 0 10\n");
  const std::pair<std::string, std::string> failures[] = {
      {broken, file("broken.txt").string() + ":2: '1 1 x' is not a point"},
      {short_count, file("short.pts").string() + ":2: the header promises 3 points and 2 follow"},
      {three, "three.pts holds 3 points and " + good + " holds 2"},
      {file("none.txt").string(), "none.txt: cannot open it"},
  };
  for (const auto& [fixed, message] : failures) {
    const Result run = tidal(
        {"eval", "landmarks", "--fixed-points", fixed, "--moving-points", good, "--field", field});
    EXPECT_EQ(run.exit_code, 1) << run.output;
    EXPECT_TRUE(contains(run.output, message)) << run.output;
  }
  const Result no_field = tidal({"eval", "landmarks", "--fixed-points", good, "--moving-points",
                                 good, "--field", file("missing.nii.gz").string()});
  EXPECT_EQ(no_field.exit_code, 1) << no_field.output;
  EXPECT_TRUE(contains(no_field.output, "missing.nii.gz")) << no_field.output;
  const Result usage = tidal({"eval", "landmarks", "--fixed-points", good, "--field", field});
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_TRUE(contains(usage.output, "--moving-points")) << usage.output;
  const Result format = tidal({"eval", "landmarks", "--fixed-points", good, "--moving-points", good,
                               "--field", field, "--format", "csv"});
  EXPECT_EQ(format.exit_code, 2);
  EXPECT_TRUE(contains(format.output, "--format")) << format.output;
}

}  // namespace
}  // namespace tidal
