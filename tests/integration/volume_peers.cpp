// Volume files against real peers: fields and DICOM series that plastimatch writes are read
// with the right geometry and vectors, plastimatch warps by the fields Tidal writes, and
// `tidal import dicom` refuses broken series (made with DCMTK's dcmodify) with a clear error.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <glm/gtc/matrix_transform.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "support/child_process.hpp"
#include "support/pictures.hpp"
#include "support/volumes.hpp"
#include "volume/dicom.hpp"
#include "volume/io.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;
using testing::ChildProcess;
using testing::contains;
using testing::Result;
using testing::run;

const std::string kTidal = TIDAL_EXE;

// The program's path on PATH; empty if it is not installed.
std::string find_program(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::istringstream folders(path ? path : "");
  for (std::string folder; std::getline(folders, folder, ':');) {
    const fs::path candidate = fs::path(folder) / name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return {};
}

class Peers : public testing::ScratchFolder {
 protected:
  void SetUp() override {
    testing::ScratchFolder::SetUp();
    plastimatch_ = find_program("plastimatch");
    dcmodify_ = find_program("dcmodify");
  }
  // Skips the test, with the reason, when a peer is missing (CI installs both).
  bool peers_missing() const { return plastimatch_.empty() || dcmodify_.empty(); }
  void plastimatch(std::vector<std::string> args) const {
    args.insert(args.begin(), plastimatch_);
    const Result result = run(args);
    ASSERT_EQ(result.exit_code, 0) << result.output;
  }
  // A CT of whole HU values (DICOM stores integers) with an oblique in-plane rotation.
  Image integer_ct(glm::ivec3 size = {32, 24, 16}) const {
    Geometry g = testing::turned_grid(size);
    g.direction = glm::dmat3(glm::rotate(glm::dmat4(1.0), 0.3, glm::dvec3(0, 0, 1)));
    Image ct(g);
    for (std::size_t n = 0; n < ct.voxels.size(); ++n)
      ct.voxels[n] = static_cast<float>(static_cast<int>(n * 37 % 3000) - 1000);
    return ct;
  }
  fs::path export_dicom(const Image& ct, const std::string& name) {
    const fs::path input = file(name + ".mha");
    const fs::path output = file(name);
    write_image(input, ct);
    plastimatch({"convert", "--input", input.string(), "--output-dicom", output.string()});
    return output;
  }
  std::vector<fs::path> slices_of(const fs::path& folder) const {
    std::vector<fs::path> slices;
    for (const auto& entry : fs::directory_iterator(folder)) slices.push_back(entry.path());
    std::sort(slices.begin(), slices.end());
    return slices;
  }
  void dcmodify(const std::string& change, const fs::path& slice) const {
    const Result result = run({dcmodify_, "-nb", "-m", change, slice.string()});
    ASSERT_EQ(result.exit_code, 0) << result.output;
  }

  std::string plastimatch_, dcmodify_;
};

#define SKIP_WITHOUT_PEERS()                                                                 \
  if (peers_missing())                                                                       \
  GTEST_SKIP() << "needs plastimatch and DCMTK's dcmodify on PATH (apt install plastimatch " \
                  "dcmtk)"

TEST_F(Peers, ReadsPlastimatchFieldsWithTheirGeometryAndVectors) {
  SKIP_WITHOUT_PEERS();
  for (const char* name : {"position.nii", "position.mha"}) {
    // Each vector is its voxel's own position: geometry and vector convention in one check.
    plastimatch({"synth-vf", "--xf-phys-pos", "--dim", "12 10 8", "--spacing", "1.5 2 3",
                 "--origin", "-40 25 110", "--direction-cosines", "0.8 -0.6 0 0.6 0.8 0 0 0 1",
                 "--output", file(name).string()});
    const DisplacementField field = read_field(file(name));
    const Geometry& g = field.geometry;
    EXPECT_EQ(g.size, glm::ivec3(12, 10, 8)) << name;
    EXPECT_NEAR(g.spacing_mm.y, 2.0, 1e-6) << name;
    EXPECT_NEAR(glm::distance(g.origin_mm, glm::dvec3(-40, 25, 110)), 0.0, 1e-4) << name;
    EXPECT_NEAR(glm::distance(g.direction[0], glm::dvec3(0.8, 0.6, 0)), 0.0, 1e-6) << name;
    double worst_mm = 0;
    for (int k = 0; k < g.size.z; ++k)
      for (int j = 0; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i) {
          const glm::dvec3 xyz = g.to_xyz(glm::dvec3(i, j, k));
          worst_mm = std::max(worst_mm, glm::distance(glm::dvec3(field.at(i, j, k)), xyz));
        }
    EXPECT_LT(worst_mm, 1e-3) << name;
  }
  plastimatch({"synth-vf", "--xf-trans", "1.5 -2 3", "--dim", "6 5 4", "--output",
               file("shift.nii.gz").string()});
  for (const glm::vec3& u : read_field(file("shift.nii.gz")).voxels)
    ASSERT_EQ(u, glm::vec3(1.5f, -2.0f, 3.0f));
}

TEST_F(Peers, PlastimatchWarpsByTheFieldsTidalWrites) {
  SKIP_WITHOUT_PEERS();
  const Geometry g = testing::turned_grid({20, 16, 12});
  Image ct(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) ct.at(i, j, k) = float(i + 100 * j + 10000 * k);
  write_image(file("ct.mha"), ct);
  // +1.25 mm along x is one voxel back along j (j runs along -x); +2.5 mm along z one k.
  const DisplacementField u(g, glm::vec3(1.25f, 0.0f, 2.5f));
  for (const char* name : {"u.nii.gz", "u.mha"}) {
    write_field(file(name), u);
    const fs::path warped = file(std::string("warped-") + name + ".mha");
    plastimatch({"convert", "--xf", file(name).string(), "--input", file("ct.mha").string(),
                 "--output-img", warped.string()});
    // plastimatch pulls back like Tidal: out(x) = in(x + u(x)).
    const Image out = read_image(warped);
    ASSERT_TRUE(out.geometry.same_grid(g)) << out.geometry.describe();
    for (int k = 0; k + 1 < g.size.z; ++k)
      for (int j = 1; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i)
          ASSERT_NEAR(out.at(i, j, k), ct.at(i, j - 1, k + 1), 0.01) << name << " " << i << j << k;
  }
}

TEST_F(Peers, ImportsAPlastimatchDicomSeriesWithItsGeometryAndValues) {
  SKIP_WITHOUT_PEERS();
  const Image ct = integer_ct();
  const fs::path series = export_dicom(ct, "dicom");
  // Reverse the file names, so that only ImagePositionPatient can give the order.
  const std::vector<fs::path> slices = slices_of(series);
  for (std::size_t n = 0; n < slices.size(); ++n)
    fs::rename(slices[n], series / fmt::format("slice-{:03}.dcm", slices.size() - n));

  const Result imported =
      run({kTidal, "import", "dicom", series.string(), "--out", file("imported.nii.gz").string()});
  ASSERT_EQ(imported.exit_code, 0) << imported.output;
  EXPECT_TRUE(contains(imported.output, "16 slices of series")) << imported.output;
  const volume::Picture picture = volume::read_png(file("imported.png"));
  const auto panel =
      testing::find_panel(picture, volume::coronal(read_image(file("imported.nii.gz"))));
  ASSERT_TRUE(panel) << "no coronal picture of the CT, unchanged, beside the output";
  testing::expect_explained(picture, *panel);
  EXPECT_EQ(testing::grey_bars(picture, panel->y + panel->height).size(), 1u) << "no HU bar";
  for (const Image& back : {read_dicom_series(series).ct, read_image(file("imported.nii.gz"))}) {
    const Geometry& g = back.geometry;
    EXPECT_EQ(g.size, ct.geometry.size);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(g.spacing_mm[a], ct.geometry.spacing_mm[a], 1e-5);
      EXPECT_NEAR(g.origin_mm[a], ct.geometry.origin_mm[a], 1e-4);
      for (int r = 0; r < 3; ++r) EXPECT_NEAR(g.direction[a][r], ct.geometry.direction[a][r], 1e-6);
    }
    EXPECT_TRUE(testing::same_bits(back, ct));
  }
}

TEST_F(Peers, ImportAppliesRescaleSlopeAndIntercept) {
  SKIP_WITHOUT_PEERS();
  const Image ct = integer_ct();
  const fs::path series = export_dicom(ct, "rescaled");
  // plastimatch stores HU + 1000 with intercept -1000; a slope of 2 doubles the stored part.
  for (const fs::path& slice : slices_of(series)) dcmodify("(0028,1053)=2", slice);
  const Image back = read_dicom_series(series).ct;
  for (std::size_t n = 0; n < ct.voxels.size(); ++n)
    ASSERT_EQ(back.voxels[n], 2 * (ct.voxels[n] + 1000) - 1000) << "voxel " << n;
}

TEST_F(Peers, ImportRefusesASeriesWithAMissingSlice) {
  SKIP_WITHOUT_PEERS();
  const fs::path series = export_dicom(integer_ct(), "gap");
  const std::vector<fs::path> slices = slices_of(series);
  fs::remove(slices[7]);
  const Result result =
      run({kTidal, "import", "dicom", series.string(), "--out", file("ct.nii.gz").string()});
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_TRUE(contains(result.output, "unevenly spaced")) << result.output;
  EXPECT_TRUE(contains(result.output,
                       "5.000 mm apart where the others are 2.500 mm (1 slice(s) "
                       "missing)"))
      << result.output;
  EXPECT_TRUE(contains(result.output, slices[6].filename().string())) << result.output;
  EXPECT_FALSE(fs::exists(file("ct.nii.gz")));
}

TEST_F(Peers, ImportNamesEverySeriesOfAMixedFolder) {
  SKIP_WITHOUT_PEERS();
  const fs::path first = export_dicom(integer_ct(), "first");
  const fs::path second = export_dicom(integer_ct(), "second");
  const std::string first_uid = read_dicom_series(first).series_instance_uid;
  const std::string second_uid = read_dicom_series(second).series_instance_uid;
  for (const fs::path& slice : slices_of(second))
    fs::rename(slice, first / ("second-" + slice.filename().string()));
  const Result result =
      run({kTidal, "import", "dicom", first.string(), "--out", file("ct.nii.gz").string()});
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_TRUE(contains(result.output, "it holds 2 series")) << result.output;
  EXPECT_TRUE(contains(result.output, first_uid + " (16 slices, CT")) << result.output;
  EXPECT_TRUE(contains(result.output, second_uid + " (16 slices, CT")) << result.output;
}

TEST_F(Peers, ImportRefusesOtherModalitiesAndOddSlices) {
  SKIP_WITHOUT_PEERS();
  const fs::path mr = export_dicom(integer_ct(), "mr");
  for (const fs::path& slice : slices_of(mr)) dcmodify("(0008,0060)=MR", slice);
  EXPECT_IO_ERROR(read_dicom_series(mr), mr, "has modality MR, not CT");

  const fs::path ct = export_dicom(integer_ct(), "ct");
  const fs::path small = export_dicom(integer_ct({16, 12, 16}), "small");
  const std::string uid = read_dicom_series(ct).series_instance_uid;
  const fs::path odd = ct / "odd.dcm";
  fs::copy_file(slices_of(small)[3], odd);
  dcmodify("(0020,000e)=" + uid, odd);
  EXPECT_IO_ERROR(read_dicom_series(ct), ct, "slice odd.dcm is 16×12 pixels but");
}

TEST_F(Peers, ImportRefusesDuplicateTurnedAndTiltedSlices) {
  SKIP_WITHOUT_PEERS();
  Image ct = integer_ct();
  ct.geometry.direction = glm::dmat3(1.0);  // so that slice n lies at z = 7 + 2.5 n
  const fs::path duplicate = export_dicom(ct, "duplicate");
  fs::copy_file(slices_of(duplicate)[4], duplicate / "copy-of-slice-4.dcm");
  EXPECT_IO_ERROR(read_dicom_series(duplicate), duplicate, "lie at the same position");

  const fs::path turned = export_dicom(ct, "turned");
  dcmodify("(0020,0037)=0\\1\\0\\-1\\0\\0", slices_of(turned)[9]);
  EXPECT_IO_ERROR(read_dicom_series(turned), turned, "is oriented differently");

  const fs::path tilted = export_dicom(ct, "tilted");
  const std::vector<fs::path> slices = slices_of(tilted);
  for (std::size_t n = 0; n < slices.size(); ++n)
    dcmodify(fmt::format("(0020,0032)={}\\33.25\\{}", -120.5 + 0.5 * n, 7 + 2.5 * n), slices[n]);
  EXPECT_IO_ERROR(read_dicom_series(tilted), tilted, "shift sideways by 7.50 mm");
}

TEST_F(Peers, ImportTellsBadUsageFromFailure) {
  const Result empty =
      run({kTidal, "import", "dicom", folder_.string(), "--out", file("ct.nii.gz").string()});
  EXPECT_EQ(empty.exit_code, 1) << empty.output;
  EXPECT_TRUE(contains(empty.output, "no DICOM images")) << empty.output;
  const Result extension =
      run({kTidal, "import", "dicom", folder_.string(), "--out", file("ct.png").string()});
  EXPECT_EQ(extension.exit_code, 2) << extension.output;
  EXPECT_TRUE(contains(extension.output, ".nii.gz, .nii, .mha or .mhd")) << extension.output;
  const Result absent = run(
      {kTidal, "import", "dicom", file("absent").string(), "--out", file("ct.nii.gz").string()});
  EXPECT_EQ(absent.exit_code, 2) << absent.output;
}

}  // namespace
}  // namespace tidal::volume
