// Empty-space skipping's blocks (services/render/skip_grid.hpp): which blocks hold visible
// tissue (with the one-voxel margin), box queries over them, a field's displacement range per
// brick, and the blocks bent rays may skip: only those whose samples the field cannot carry
// onto tissue, judged block by block rather than by the field's largest displacement.
#include "services/render/skip_grid.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace tidal::services::render {
namespace {

volume::Labels grid_of(int n) {
  volume::Geometry g;
  g.size = glm::ivec3(n);
  g.spacing_mm = glm::dvec3(2.0);
  return volume::Labels(g, 0);
}

TransferFunction label_one_visible() {
  TransferFunction look;
  look.set(1, {.colour = {1, 1, 1}, .opacity_mm = 0.1f});
  return look;
}

TEST(SkipGrid, MarksTheBlocksThatHoldVisibleTissue) {
  volume::Labels labels = grid_of(40);  // 5 blocks a side
  labels.at(3, 3, 3) = 1;               // in block (0, 0, 0)
  labels.at(20, 20, 20) = 9;            // invisible below
  const SkipGrid grid = build_skip_grid(labels, label_one_visible());
  ASSERT_EQ(grid.size, glm::ivec3(5));
  EXPECT_EQ(grid.tissue[grid.index(0, 0, 0)], 1);
  EXPECT_EQ(grid.tissue[grid.index(1, 0, 0)], 0);
  EXPECT_EQ(grid.tissue[grid.index(2, 2, 2)], 0);  // label 9 has no opacity: it does not count
  EXPECT_EQ(std::count(grid.tissue.begin(), grid.tissue.end(), 1), 1);
}

TEST(SkipGrid, CountsTissueWithinOneVoxelOfABlock) {
  volume::Labels labels = grid_of(24);
  labels.at(8, 3, 3) = 1;  // the first voxel of block (1, 0, 0): also in block (0, 0, 0)'s margin
  const SkipGrid grid = build_skip_grid(labels, label_one_visible());
  EXPECT_EQ(grid.tissue[grid.index(0, 0, 0)], 1);
  EXPECT_EQ(grid.tissue[grid.index(1, 0, 0)], 1);
  EXPECT_EQ(grid.tissue[grid.index(2, 0, 0)], 0);
}

TEST(SkipGrid, AnswersWhetherABoxOfBlocksHoldsTissueAsCountingThemDoes) {
  volume::Labels labels = grid_of(56);  // 7 blocks a side
  std::mt19937 random(5);
  for (int n = 0; n < 12; ++n)
    labels.at(int(random() % 56), int(random() % 56), int(random() % 56)) = 1;
  const SkipGrid grid = build_skip_grid(labels, label_one_visible());
  std::uniform_int_distribution<int> corner(-2, 8);
  int with = 0;
  for (int query = 0; query < 2000; ++query) {
    glm::ivec3 low(corner(random), corner(random), corner(random));
    glm::ivec3 high = low + glm::ivec3(random() % 4, random() % 4, random() % 4);
    bool expected = false;
    for (int k = std::max(low.z, 0); k <= std::min(high.z, 6); ++k)
      for (int j = std::max(low.y, 0); j <= std::min(high.y, 6); ++j)
        for (int i = std::max(low.x, 0); i <= std::min(high.x, 6); ++i)
          expected |= grid.tissue[grid.index(i, j, k)] != 0;
    ASSERT_EQ(grid.any_tissue(low, high), expected) << low.x << " " << low.y << " " << low.z;
    with += expected;
  }
  EXPECT_GT(with, 100);
  EXPECT_LT(with, 1900);
}

TEST(DisplacementBricks, HoldEachBricksRangeOfTheFieldPerAxis) {
  volume::Geometry g;
  g.size = {6, 5, 9};  // partial bricks on every axis
  std::vector<float> u(3 * g.voxel_count());
  std::mt19937 random(2);
  for (float& value : u) value = std::uniform_real_distribution<float>(-30, 30)(random);
  const DisplacementBricks bricks = displacement_bricks({g, u.data()});
  ASSERT_EQ(bricks.size, glm::ivec3(2, 2, 3));
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) {
        glm::vec3 low(1e9f), high(-1e9f);
        for (int z = 4 * k; z < std::min(4 * k + 4, 9); ++z)
          for (int y = 4 * j; y < std::min(4 * j + 4, 5); ++y)
            for (int x = 4 * i; x < std::min(4 * i + 4, 6); ++x) {
              const float* v = &u[3 * g.index(x, y, z)];
              low = glm::min(low, glm::vec3(v[0], v[1], v[2]));
              high = glm::max(high, glm::vec3(v[0], v[1], v[2]));
            }
        const std::size_t b = (std::size_t(k) * 2 + j) * 2 + i;
        EXPECT_EQ(bricks.low[b], low);
        EXPECT_EQ(bricks.high[b], high);
      }
}

TEST(EmptyBlocks, WithoutAFieldAreTheBlocksWithoutTissue) {
  volume::Labels labels = grid_of(40);
  labels.at(20, 20, 20) = 1;  // block (2, 2, 2) and its margin only
  const SkipGrid grid = build_skip_grid(labels, label_one_visible());
  const std::vector<std::uint8_t> empty =
      empty_blocks(grid, labels.geometry, displacement_bricks({}));
  for (std::size_t b = 0; b < empty.size(); ++b) EXPECT_EQ(empty[b], !grid.tissue[b]) << b;
}

// A CT of 48³ voxels of 2 mm with a ball of tissue in the middle, and a field on its own coarser
// grid that is still (u = 0) except in a corner far from the ball, where it moves by 40 mm.
struct StillExceptACorner {
  volume::Labels labels = grid_of(48);
  SkipGrid grid;
  volume::Geometry field;
  std::vector<float> u;
  StillExceptACorner() {
    for (int k = 0; k < 48; ++k)
      for (int j = 0; j < 48; ++j)
        for (int i = 0; i < 48; ++i)
          if (glm::length(glm::dvec3(i, j, k) - 23.5) < 6) labels.at(i, j, k) = 1;
    grid = build_skip_grid(labels, label_one_visible());
    field.size = glm::ivec3(12);
    field.spacing_mm = glm::dvec3(8.0);
    field.origin_mm = glm::dvec3(2.0);
    u.assign(3 * field.voxel_count(), 0.0f);
    u[3 * field.index(11, 11, 11)] = -40.0f;  // the far corner reads 40 mm towards the ball
  }
};

TEST(EmptyBlocks, KeepOnlyBlocksWhoseSamplesTheFieldCanCarryOntoTissue) {
  const StillExceptACorner ct;
  const std::vector<std::uint8_t> empty =
      empty_blocks(ct.grid, ct.labels.geometry, displacement_bricks({ct.field, ct.u.data()}));
  // Blocks beside the ball, where the field is still, are skipped although the field's largest
  // displacement (40 mm, 2.5 blocks) would reach the ball from them.
  EXPECT_EQ(ct.grid.tissue[ct.grid.index(1, 3, 3)], 0);
  EXPECT_EQ(empty[ct.grid.index(1, 3, 3)], 1);
  EXPECT_EQ(empty[ct.grid.index(3, 3, 1)], 1);
  // The tissue's own blocks are not.
  EXPECT_EQ(empty[ct.grid.index(2, 2, 2)], 0);
  // A corner block moved onto tissue is not skipped; with the field gone it is.
  volume::Labels moved = ct.labels;
  moved.at(47 - 20, 47, 47) = 1;  // 20 voxels (40 mm) along -x of the corner voxel
  const SkipGrid grid = build_skip_grid(moved, label_one_visible());
  ASSERT_EQ(grid.tissue[grid.index(5, 5, 5)], 0);
  EXPECT_EQ(empty_blocks(grid, moved.geometry,
                         displacement_bricks({ct.field, ct.u.data()}))[grid.index(5, 5, 5)],
            0);
  EXPECT_EQ(empty_blocks(grid, moved.geometry, displacement_bricks({}))[grid.index(5, 5, 5)], 1);
}

// The rule the shader follows: a sample at CT ijk (in block floor((ijk + 0.5) / 8)) reads the
// label of the voxel nearest ijk + u, with u as volume/displaced.hpp interpolates it.
bool sample_reads_tissue(const volume::Labels& labels, const TransferFunction& look,
                         const volume::DisplacementView& field, const glm::dvec3& ijk) {
  const volume::Geometry& g = labels.geometry;
  const glm::ivec3 voxel(glm::floor(g.to_ijk(volume::displaced(field, g.to_xyz(ijk))) + 0.5));
  return g.contains(voxel.x, voxel.y, voxel.z) &&
         look.at(labels.at(voxel.x, voxel.y, voxel.z)).opacity_mm > 0;
}

TEST(EmptyBlocks, NoSampleInASkippedBlockReadsTissueOnTurnedAndOffsetGrids) {
  // A CT turned 90° about z and a coarser field on its own offset grid: noise of -5 … 25 mm on
  // one side of the patient (lopsided, so that a sign slip shows), still (u = 0, as the
  // phantom's air) on the other.
  volume::Labels labels = grid_of(48);
  labels.geometry.direction = glm::dmat3({0, 1, 0}, {-1, 0, 0}, {0, 0, 1});
  labels.geometry.origin_mm = {40, -50, -45};
  for (int k = 0; k < 48; ++k)
    for (int j = 0; j < 48; ++j)
      for (int i = 0; i < 48; ++i)
        if (glm::length(glm::dvec3(i, j, k) - glm::dvec3(20, 26, 24)) < 9) labels.at(i, j, k) = 1;
  const TransferFunction look = label_one_visible();
  const SkipGrid grid = build_skip_grid(labels, look);
  volume::Geometry field;
  field.size = {13, 11, 12};
  field.spacing_mm = {9, 10, 8.5};
  field.origin_mm = {-70, -57, -50};
  std::vector<float> u(3 * field.voxel_count());
  std::mt19937 random(9);
  for (int k = 0; k < field.size.z; ++k)
    for (int j = 0; j < field.size.y; ++j)
      for (int i = 0; i < field.size.x; ++i) {
        const double amplitude = field.to_xyz({i, j, k}).x < 0 ? 25.0 : 0.0;
        for (int a = 0; a < 3; ++a)
          u[3 * field.index(i, j, k) + a] =
              float(std::uniform_real_distribution<double>(-0.2 * amplitude, amplitude)(random));
      }
  const volume::DisplacementView view{field, u.data()};
  const std::vector<std::uint8_t> empty =
      empty_blocks(grid, labels.geometry, displacement_bricks(view));
  int skipped = 0, beside_tissue = 0;
  std::uniform_real_distribution<double> within(-0.5, 7.5);
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i) {
        if (!empty[grid.index(i, j, k)]) continue;
        ++skipped;
        beside_tissue += grid.any_tissue({i - 1, j - 1, k - 1}, {i + 1, j + 1, k + 1});
        for (int n = 0; n < 400; ++n) {
          const glm::dvec3 ijk = glm::dvec3(i, j, k) * 8.0 +
                                 glm::dvec3(within(random), within(random), within(random));
          ASSERT_FALSE(sample_reads_tissue(labels, look, view, ijk))
              << "block " << i << " " << j << " " << k;
        }
      }
  std::printf("%d of %zu blocks skipped, %d of them beside tissue\n", skipped, empty.size(),
              beside_tissue);
  EXPECT_GT(skipped, 50);        // not vacuous: much of the air is skipped,
  EXPECT_GT(beside_tissue, 10);  // also next to the ball where the field is still
}

}  // namespace
}  // namespace tidal::services::render
