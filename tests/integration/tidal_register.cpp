// `tidal register` as a user runs it: two small images in a private folder, the field, the
// JSON report and the picture that come out, and the exit codes of bad input.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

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

class TidalRegisterTool : public testing::ScratchFolder {
 protected:
  // A blob of 20 × 20 × 20 voxels of 2 mm, its centre moved by `shift_mm`.
  void write_blob(const std::string& name, const glm::dvec3& shift_mm) const {
    volume::Geometry g;
    g.size = glm::ivec3(20);
    g.spacing_mm = glm::dvec3(2.0);
    g.origin_mm = glm::dvec3(-19.0);
    volume::Image image(g);
    for (int k = 0; k < 20; ++k)
      for (int j = 0; j < 20; ++j)
        for (int i = 0; i < 20; ++i) {
          const glm::dvec3 p = g.to_xyz(glm::dvec3(i, j, k)) - shift_mm;
          image.at(i, j, k) = float(1000 * std::exp(-glm::dot(p, p) / (2 * 8.0 * 8.0)));
        }
    volume::write_image(path(name), image);
  }
  // Labels on the blobs' grid: `inside` where x < 0, 0 elsewhere.
  void write_half(const std::string& name, std::int32_t inside) const {
    volume::Geometry g;
    g.size = glm::ivec3(20);
    g.spacing_mm = glm::dvec3(2.0);
    g.origin_mm = glm::dvec3(-19.0);
    volume::Labels labels(g);
    for (int k = 0; k < 20; ++k)
      for (int j = 0; j < 20; ++j)
        for (int i = 0; i < 10; ++i) labels.at(i, j, k) = inside;
    volume::write_labels(path(name), labels);
  }
};

TEST_F(TidalRegisterTool, WritesTheFieldAReportAndAPicture) {
  write_blob("fixed.nii.gz", glm::dvec3(0.0));
  write_blob("moving.nii.gz", glm::dvec3(2.0, 0.0, -1.0));
  const Result done =
      tidal({"register", "--fixed", path("fixed.nii.gz"), "--moving", path("moving.nii.gz"),
             "--out", path("field.nii.gz"), "--metric", "nssd", "--levels", "2", "--threads", "1"});
  ASSERT_EQ(done.exit_code, 0) << done.output;
  EXPECT_TRUE(contains(done.output, "tidal register: level 1/2")) << done.output;
  const volume::DisplacementField field = volume::read_field(path("field.nii.gz"));
  // The blob's centre: moving(x + u) = fixed(x) with the moving blob 2 mm to +x, 1 mm to -z.
  const glm::vec3 centre = field.at(10, 10, 10);
  EXPECT_NEAR(centre.x, 2.0, 0.3);
  EXPECT_NEAR(centre.z, -1.0, 0.3);
  // The picture: |F − M| before on half its largest value, unchanged, with a title, labels,
  // a grey bar for each of before, after and the Jacobian, and the inputs named.
  const volume::Image fixed = volume::read_image(path("fixed.nii.gz"));
  const volume::Image moving = volume::read_image(path("moving.nii.gz"));
  volume::Image before(fixed.geometry);
  for (std::size_t n = 0; n < before.voxels.size(); ++n)
    before.voxels[n] = std::abs(fixed.voxels[n] - moving.voxels[n]);
  const float range =
      std::max(1.0f, *std::max_element(before.voxels.begin(), before.voxels.end()) / 2);
  const volume::Picture picture = volume::read_png(path("field.png"));
  const auto panel = testing::find_panel(picture, volume::coronal(before, -1, 0.0f, range));
  ASSERT_TRUE(panel) << "|F − M| is not in field.png unchanged";
  testing::expect_explained(picture, *panel);
  EXPECT_EQ(testing::grey_bars(picture, panel->y + panel->height).size(), 3u);
  std::ifstream report_file(path("field.json"));
  ASSERT_TRUE(report_file.good());
  const nlohmann::json report = nlohmann::json::parse(report_file);
  EXPECT_LT(report["metric_after"].get<double>(), 0.1 * report["metric_before"].get<double>());
  EXPECT_EQ(report["jacobian"]["folded_voxels"], 0);
  EXPECT_GT(report["jacobian"]["min"].get<double>(), 0.0);
  EXPECT_EQ(report["metric"], "nssd");
  EXPECT_EQ(report["threads"], 1);
}

// `tidal register … 2>&1 | head -1`: its progress lines go to a reader that left; the work is
// done all the same, and the command says so by its exit code.
TEST_F(TidalRegisterTool, FinishesWhenTheReaderOfItsOutputGoesAway) {
  write_blob("fixed.nii.gz", glm::dvec3(0.0));
  write_blob("moving.nii.gz", glm::dvec3(2.0, 0.0, -1.0));
  testing::ChildProcess registering(
      {TIDAL_EXE, "register", "--fixed", path("fixed.nii.gz"), "--moving", path("moving.nii.gz"),
       "--out", path("field.nii.gz"), "--levels", "2"},
      testing::ChildProcess::Stderr::IntoStdout);
  registering.close_output();
  const std::optional<int> code = registering.wait_for(std::chrono::seconds(120));
  ASSERT_TRUE(code);
  EXPECT_EQ(*code, 0) << "killed by signal " << -*code;
  EXPECT_TRUE(fs::exists(path("field.nii.gz")));
  EXPECT_TRUE(fs::exists(path("field.json")));
}

TEST_F(TidalRegisterTool, SlidesAlongTheBoundaryOfTheLabelsGiven) {
  write_blob("fixed.nii.gz", glm::dvec3(0.0));
  write_blob("moving.nii.gz", glm::dvec3(0.0, 1.5, 0.0));
  write_half("labels.nii.gz", 3);
  const Result done =
      tidal({"register", "--fixed", path("fixed.nii.gz"), "--moving", path("moving.nii.gz"),
             "--out", path("field.nii.gz"), "--levels", "2", "--regularizer", "sliding", "--mask",
             path("labels.nii.gz"), "--mask-labels", "2,3", "--mask-closing", "4", "--metric-mask",
             path("labels.nii.gz")});
  ASSERT_EQ(done.exit_code, 0) << done.output;
  std::ifstream report_file(path("field.json"));
  ASSERT_TRUE(report_file.good());
  const nlohmann::json report = nlohmann::json::parse(report_file);
  EXPECT_EQ(report["regularizer"], "sliding");
  EXPECT_EQ(report["mask"], path("labels.nii.gz"));
  EXPECT_EQ(report["mask_labels"], nlohmann::json::array({2, 3}));
  EXPECT_EQ(report["mask_closing_mm"], 4.0);
  EXPECT_EQ(report["metric_mask"], path("labels.nii.gz"));
  EXPECT_LT(report["metric_after"].get<double>(), 0.2 * report["metric_before"].get<double>());
  EXPECT_EQ(report["jacobian"]["folded_voxels"], 0);
  // Inside the mask (x < 0), where the metric counts, the blob moved 1.5 mm along y.
  const volume::DisplacementField field = volume::read_field(path("field.nii.gz"));
  EXPECT_NEAR(field.at(7, 10, 10).y, 1.5, 0.4);
}

TEST_F(TidalRegisterTool, RefusesSlidingWithoutAMaskAndAMaskWithoutTheLabels) {
  write_blob("fixed.nii.gz", glm::dvec3(0.0));
  write_half("labels.nii.gz", 3);
  const std::vector<std::string> base{
      "register",           "--fixed", path("fixed.nii.gz"), "--moving",
      path("fixed.nii.gz"), "--out",   path("field.nii.gz")};
  auto with = [&](std::vector<std::string> more) {
    std::vector<std::string> args = base;
    args.insert(args.end(), more.begin(), more.end());
    return tidal(args);
  };
  const Result no_mask = with({"--regularizer", "sliding"});
  EXPECT_EQ(no_mask.exit_code, 2) << no_mask.output;
  EXPECT_TRUE(contains(no_mask.output, "needs --mask")) << no_mask.output;
  const Result absent_label =
      with({"--regularizer", "sliding", "--mask", path("labels.nii.gz"), "--mask-labels", "2"});
  EXPECT_EQ(absent_label.exit_code, 1) << absent_label.output;
  EXPECT_TRUE(contains(absent_label.output, "no voxel carries label 2")) << absent_label.output;
  EXPECT_TRUE(contains(absent_label.output, "labels.nii.gz")) << absent_label.output;
  volume::Geometry other;
  other.size = glm::ivec3(10);
  other.spacing_mm = glm::dvec3(4.0);
  volume::Labels coarse(other, 3);
  coarse.at(0, 0, 0) = 0;
  volume::write_labels(path("coarse.nii.gz"), coarse);
  const Result misplaced = with({"--regularizer", "sliding", "--mask", path("coarse.nii.gz")});
  EXPECT_EQ(misplaced.exit_code, 1) << misplaced.output;
  EXPECT_TRUE(contains(misplaced.output, "sliding mask " + path("coarse.nii.gz")))
      << misplaced.output;
  EXPECT_TRUE(contains(misplaced.output, "fixed image's grid")) << misplaced.output;
}

TEST_F(TidalRegisterTool, RefusesImagesOnDifferentScales) {
  write_blob("fixed.nii.gz", glm::dvec3(0.0));
  volume::Image unit = volume::read_image(path("fixed.nii.gz"));
  for (float& v : unit.voxels) v /= 1000.0f;
  volume::write_image(path("unit.nii.gz"), unit);
  const Result done = tidal({"register", "--fixed", path("fixed.nii.gz"), "--moving",
                             path("unit.nii.gz"), "--out", path("field.nii.gz")});
  EXPECT_EQ(done.exit_code, 1) << done.output;
  EXPECT_TRUE(contains(done.output, "different scales")) << done.output;
  EXPECT_TRUE(contains(done.output, "unit.nii.gz")) << done.output;
  EXPECT_FALSE(fs::exists(path("field.nii.gz")));
}

TEST_F(TidalRegisterTool, NamesAMissingFileAndRefusesAnUnknownMetric) {
  write_blob("fixed.nii.gz", glm::dvec3(0.0));
  const Result missing = tidal({"register", "--fixed", path("fixed.nii.gz"), "--moving",
                                path("absent.nii.gz"), "--out", path("field.nii.gz")});
  EXPECT_EQ(missing.exit_code, 1) << missing.output;
  EXPECT_TRUE(contains(missing.output, "absent.nii.gz")) << missing.output;
  const Result unknown =
      tidal({"register", "--fixed", path("fixed.nii.gz"), "--moving", path("fixed.nii.gz"), "--out",
             path("field.nii.gz"), "--metric", "mutual-information"});
  EXPECT_EQ(unknown.exit_code, 2) << unknown.output;
  EXPECT_TRUE(contains(unknown.output, "ssd or nssd")) << unknown.output;
  for (const char* threads : {"0", "65", "two"}) {
    const Result bad =
        tidal({"register", "--fixed", path("fixed.nii.gz"), "--moving", path("fixed.nii.gz"),
               "--out", path("field.nii.gz"), "--threads", threads});
    EXPECT_EQ(bad.exit_code, 2) << bad.output;
    EXPECT_TRUE(contains(bad.output, "--threads")) << bad.output;
  }
}

}  // namespace
}  // namespace tidal
