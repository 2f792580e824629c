// Empty-space skipping's block grid (services/render/skip_grid.hpp): Chebyshev distances in
// blocks from visible tissue, the one-voxel margin, and the dilation a displacement needs.
#include "services/render/skip_grid.hpp"

#include <gtest/gtest.h>

namespace tidal::services::render {
namespace {

volume::Labels grid_of(int n) {
  volume::Geometry g;
  g.size = glm::ivec3(n);
  g.spacing_mm = glm::dvec3(2.0);
  return volume::Labels(g, 0);
}

TEST(SkipGrid, HoldsEachBlocksDistanceToVisibleTissueInBlocks) {
  volume::Labels labels = grid_of(40);  // 5 blocks a side
  labels.at(3, 3, 3) = 4;               // in block (0, 0, 0)
  labels.at(20, 20, 20) = 9;            // invisible below
  TransferFunction look;
  look.set(4, {.colour = {1, 1, 1}, .opacity_mm = 0.1f});
  const SkipGrid grid = build_skip_grid(labels, look);
  ASSERT_EQ(grid.size, glm::ivec3(5));
  EXPECT_EQ(grid.at(0, 0, 0), 0);
  EXPECT_EQ(grid.at(1, 0, 0), 1);
  EXPECT_EQ(grid.at(1, 1, 1), 1);
  EXPECT_EQ(grid.at(3, 1, 2), 3);
  EXPECT_EQ(grid.at(4, 4, 4), 4);
  EXPECT_EQ(grid.at(2, 2, 2), 2);  // label 9 has no opacity: it does not count
}

TEST(SkipGrid, CountsTissueWithinOneVoxelOfABlock) {
  volume::Labels labels = grid_of(24);
  labels.at(8, 3, 3) = 1;  // the first voxel of block (1, 0, 0): also in block (0, 0, 0)'s margin
  TransferFunction look;
  look.set(1, {.colour = {1, 1, 1}, .opacity_mm = 0.1f});
  const SkipGrid grid = build_skip_grid(labels, look);
  EXPECT_EQ(grid.at(0, 0, 0), 0);
  EXPECT_EQ(grid.at(1, 0, 0), 0);
  EXPECT_EQ(grid.at(2, 0, 0), 1);
}

TEST(SkipGrid, DilatesByTheBlocksALargestDisplacementReaches) {
  volume::Geometry ct;
  ct.spacing_mm = {2.0, 3.0, 2.5};  // blocks of 16 mm along the finest axis
  EXPECT_EQ(dilation_blocks(0.0, ct), 0);
  EXPECT_EQ(dilation_blocks(0.1, ct), 1);
  EXPECT_EQ(dilation_blocks(16.0, ct), 1);
  EXPECT_EQ(dilation_blocks(16.5, ct), 2);
  EXPECT_EQ(dilation_blocks(1e9, ct), 255);
}

}  // namespace
}  // namespace tidal::services::render
