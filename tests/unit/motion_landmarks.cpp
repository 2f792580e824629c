// Landmark files as DIR-Lab and elastix write them, and the TRE of a field at their points,
// against values computed by hand.
#include "motion/landmarks.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "support/scratch_folder.hpp"

namespace tidal::motion {
namespace {

using glm::dvec3;
using Landmarks = testing::ScratchFolder;

// 10 × 10 × 10 voxels of 2 × 2 × 4 mm from (−10, 0, 5) mm: x −10…8, y 0…18, z 5…41.
volume::Geometry small_grid() {
  volume::Geometry grid;
  grid.size = glm::ivec3(10);
  grid.spacing_mm = dvec3(2, 2, 4);
  grid.origin_mm = dvec3(-10, 0, 5);
  return grid;
}

void expect_near(const dvec3& actual, const dvec3& expected, double tolerance = 1e-9) {
  EXPECT_NEAR(actual.x, expected.x, tolerance);
  EXPECT_NEAR(actual.y, expected.y, tolerance);
  EXPECT_NEAR(actual.z, expected.z, tolerance);
}

std::filesystem::path write(const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path) << text;
  return path;
}

// The message of the PointFileError that `read` throws, or "" if none.
template <typename Read>
std::string error_of(Read&& read) {
  try {
    read();
  } catch (const PointFileError& error) {
    return error.what();
  }
  return "";
}

TEST_F(Landmarks, DirLabIndicesCountFromOneOnTheImageGrid) {
  const auto path = write(file("T00.txt"), "1\t1\t1\n  3   2\t5 \n\n7.5 3 3.5\r\n");
  const PointFile points = read_points(path, PointFormat::automatic, small_grid());
  EXPECT_EQ(points.format, "dirlab");
  ASSERT_EQ(points.xyz_mm.size(), 3u);
  expect_near(points.xyz_mm[0], dvec3(-10, 0, 5));           // voxel (0, 0, 0)
  expect_near(points.xyz_mm[1], dvec3(-10 + 4, 2, 5 + 16));  // voxel (2, 1, 4)
  expect_near(points.xyz_mm[2], dvec3(3, 4, 15));            // voxel (6.5, 2, 2.5)
  EXPECT_EQ(points.lines, (std::vector<int>{1, 2, 4}));
}

TEST_F(Landmarks, ElastixPointsAreMillimetresAndIndicesCountFromZero) {
  const PointFile mm = read_points(write(file("a.pts"), "POINT\n2\n1.5 2 3\n-4 5e1 6\n"),
                                   PointFormat::automatic, small_grid());
  EXPECT_EQ(mm.format, "elastix point");
  expect_near(mm.xyz_mm[1], dvec3(-4, 50, 6));
  const PointFile index = read_points(write(file("b.pts"), "index\n1\n6.5 2 2.5\n"),
                                      PointFormat::elastix, small_grid());
  EXPECT_EQ(index.format, "elastix index");
  expect_near(index.xyz_mm[0], dvec3(3, 4, 15));
  EXPECT_EQ(index.lines, std::vector<int>{3});
}

TEST_F(Landmarks, WrittenFilesReadBackToTheSamePoints) {
  const std::vector<dvec3> points{{3, 4, 15}, {-9.87654, 17.5, 40.25}};
  const auto dirlab = write(file("p.txt"), dirlab_points(points, small_grid()));
  const auto elastix = write(file("p.pts"), elastix_points(points));
  for (const auto& path : {dirlab, elastix}) {
    const PointFile back = read_points(path, PointFormat::automatic, small_grid());
    ASSERT_EQ(back.xyz_mm.size(), 2u);
    for (int n = 0; n < 2; ++n) expect_near(back.xyz_mm[n], points[n], 2e-4);
  }
  EXPECT_EQ(read_points(dirlab, PointFormat::dirlab, small_grid()).format, "dirlab");
}

volume::DisplacementField linear_field(const volume::Geometry& grid) {
  // u(x) = (0.1·x, 0, −0.2·(z − 5)): trilinear interpolation holds it exactly.
  volume::DisplacementField u(grid, glm::vec3(0.0f));
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i) {
        const dvec3 x = grid.to_xyz(dvec3(i, j, k));
        u.at(i, j, k) = glm::vec3(0.1 * x.x, 0.0, -0.2 * (x.z - 5.0));
      }
  return u;
}

TEST_F(Landmarks, ErrorOfALinearFieldInBothFormats) {
  // At p = (3, 4, 15): u = (0.3, 0, −2), so p + u = (3.3, 4, 13); the moving points are
  // (3.3, 4, 16): 3 mm away, and (3.3, 4, 13): exact. Before registration: |(0.3, 0, 1)| and
  // |(0.3, 0, −2)|.
  const volume::Geometry grid = small_grid();
  const volume::DisplacementField u = linear_field(grid);
  // DIR-Lab: p is voxel (6.5, 2, 2.5) from 0; (3.3, 4, 16) is (6.65, 2, 2.75); (3.3, 4, 13) is
  // (6.65, 2, 2).
  const PointFile fixed_dirlab =
      read_points(write(file("f.txt"), "7.5 3 3.5\n7.5 3 3.5\n"), PointFormat::automatic, grid);
  const PointFile moving_dirlab =
      read_points(write(file("m.txt"), "7.65 3 3.75\n7.65 3 3\n"), PointFormat::automatic, grid);
  const PointFile fixed_elastix =
      read_points(write(file("f.pts"), "point\n2\n3 4 15\n3 4 15\n"), PointFormat::automatic, grid);
  const PointFile moving_elastix = read_points(
      write(file("m.pts"), "point\n2\n3.3 4 16\n3.3 4 13\n"), PointFormat::automatic, grid);
  for (const auto& [fixed, moving] :
       {std::pair{&fixed_dirlab, &moving_dirlab}, std::pair{&fixed_elastix, &moving_elastix}}) {
    SCOPED_TRACE(fixed->format);
    const TargetRegistrationError tre = target_registration_error(*fixed, *moving, &u);
    ASSERT_EQ(tre.per_point_mm.size(), 2u);
    EXPECT_NEAR(tre.per_point_mm[0], 3.0, 1e-5);
    EXPECT_NEAR(tre.per_point_mm[1], 0.0, 1e-5);
    EXPECT_NEAR(tre.mean_mm, 1.5, 1e-5);
    EXPECT_NEAR(tre.sd_mm, std::sqrt(4.5), 1e-5);  // ((1.5² + 1.5²) / (2 − 1))^½
    EXPECT_NEAR(tre.p95_mm, 3.0, 1e-5);
    EXPECT_NEAR(tre.max_mm, 3.0, 1e-5);
    const TargetRegistrationError before = target_registration_error(*fixed, *moving, nullptr);
    EXPECT_NEAR(before.per_point_mm[0], std::sqrt(0.09 + 1.0), 1e-9);
    EXPECT_NEAR(before.per_point_mm[1], std::sqrt(0.09 + 4.0), 1e-9);
  }
}

TEST_F(Landmarks, ErrorOfAConstantShift) {
  // u = (1, 2, −2) everywhere; the moving points miss p + u by 0, 3, 5 and 12 mm.
  const volume::Geometry grid = small_grid();
  const volume::DisplacementField u(grid, glm::vec3(1, 2, -2));
  const PointFile fixed =
      read_points(write(file("f.pts"), "point\n4\n0 0 10\n-9 17 6\n7.9 1 40\n0 9 20\n"),
                  PointFormat::automatic, grid);
  const PointFile moving =
      read_points(write(file("m.pts"), "point\n4\n1 2 8\n-8 22 4\n11.9 7 38\n13 11 18\n"),
                  PointFormat::automatic, grid);
  const TargetRegistrationError tre = target_registration_error(fixed, moving, &u);
  const std::vector<double> expected{0, 3, 5, 12};
  for (int n = 0; n < 4; ++n) EXPECT_NEAR(tre.per_point_mm[n], expected[n], 1e-6) << n;
  EXPECT_NEAR(tre.mean_mm, 5.0, 1e-6);
  EXPECT_NEAR(tre.sd_mm, std::sqrt((25.0 + 4.0 + 0.0 + 49.0) / 3.0), 1e-6);
  EXPECT_NEAR(tre.p95_mm, 12.0, 1e-6);  // nearest rank of 4: the largest
  EXPECT_NEAR(tre.max_mm, 12.0, 1e-6);
}

TEST_F(Landmarks, BadFilesAreRefusedNamingFileAndLine) {
  const volume::Geometry grid = small_grid();
  auto read = [&](const std::string& name, const std::string& text) {
    return error_of([&] { read_points(write(file(name), text), PointFormat::automatic, grid); });
  };
  const std::string bad_line = read("bad.txt", "1 2 3\n4 five 6\n");
  EXPECT_NE(bad_line.find(path("bad.txt") + ":2: '4 five 6' is not a point"), std::string::npos)
      << bad_line;
  EXPECT_NE(read("two.txt", "1 2\n").find(":1:"), std::string::npos);
  EXPECT_NE(read("nan.txt", "1 2 nan\n").find(":1:"), std::string::npos);
  const std::string count = read("count.pts", "point\n3\n1 2 3\n4 5 6\n");
  EXPECT_NE(count.find(path("count.pts") + ":2: the header promises 3 points and 2 follow"),
            std::string::npos)
      << count;
  EXPECT_NE(read("nocount.pts", "index\nmany\n1 2 3\n").find(":2: the second line"),
            std::string::npos);
  EXPECT_NE(read("empty.txt", "\n\n").find("holds no points"), std::string::npos);
  EXPECT_NE(error_of([&] {
              read_points(file("missing.txt"), PointFormat::automatic, grid);
            }).find("cannot open it"),
            std::string::npos);
  EXPECT_NE(error_of([&] {
              read_points(write(file("x.txt"), "1 2 3\n"), PointFormat::elastix, grid);
            }).find(":1: '1' where an elastix point file says"),
            std::string::npos);

  const PointFile three = read_points(write(file("3.pts"), "point\n3\n0 0 10\n0 0 10\n0 0 10\n"),
                                      PointFormat::automatic, grid);
  const PointFile two =
      read_points(write(file("2.pts"), "point\n2\n0 0 10\n0 0 10\n"), PointFormat::automatic, grid);
  const std::string mismatch = error_of([&] { target_registration_error(three, two, nullptr); });
  EXPECT_NE(mismatch.find(path("3.pts") + " holds 3 points and " + path("2.pts") + " holds 2"),
            std::string::npos)
      << mismatch;
  const PointFile outside = read_points(write(file("out.pts"), "point\n2\n0 0 10\n0 0 60\n"),
                                        PointFormat::automatic, grid);
  const volume::DisplacementField u(grid, glm::vec3(0.0f));
  EXPECT_NE(error_of([&] {
              target_registration_error(outside, two, &u);
            }).find(path("out.pts") + ":4: the point lies outside the field's grid"),
            std::string::npos);
}

}  // namespace
}  // namespace tidal::motion
