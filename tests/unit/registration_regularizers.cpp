// The sliding-motion regulariser on a planar boundary, where the answer is known: the
// tangential part of a field that jumps there keeps its jump, the normal part diffuses as
// plain diffusion would.
#include <gtest/gtest.h>

#include "motion/evaluation.hpp"
#include "registration/regularizers.hpp"

namespace tidal::registration {
namespace {

using volume::DisplacementField;
using volume::Geometry;

constexpr int kSize = 20;
constexpr int kFirstOutside = 10;  // the boundary is the plane between i = 9 and i = 10

Geometry grid() {
  Geometry g;
  g.size = glm::ivec3(kSize);
  g.spacing_mm = glm::dvec3(1.5);
  return g;
}

motion::Mask half_space() {
  motion::Mask mask(grid());
  for (int k = 0; k < kSize; ++k)
    for (int j = 0; j < kSize; ++j)
      for (int i = 0; i < kFirstOutside; ++i) mask.at(i, j, k) = 1;
  return mask;
}

// Inside slides +2 mm along y, outside −2 mm; the normal part (x) steps from 1 to 0 mm.
DisplacementField sliding_field() {
  DisplacementField u(grid());
  for (int k = 0; k < kSize; ++k)
    for (int j = 0; j < kSize; ++j)
      for (int i = 0; i < kSize; ++i)
        u.at(i, j, k) = i < kFirstOutside ? glm::vec3(1, 2, 0) : glm::vec3(0, -2, 0);
  return u;
}

TEST(SlidingBoundary, HasNormalsAcrossAPlaneAndFullWeightBesideIt) {
  const SlidingBoundary boundary = sliding_boundary(motion::signed_distance_mm(half_space()), 2);
  for (int i = 0; i < kSize; ++i) {
    const glm::vec3 normal = boundary.normal.at(i, 7, 11);
    EXPECT_NEAR(normal.x, 1.0, 1e-5) << i;  // outwards: towards +i
    EXPECT_NEAR(glm::length(normal), 1.0, 1e-5) << i;
  }
  // Voxels beside the boundary are one spacing from it: full weight up to 4, none from 8.
  EXPECT_EQ(boundary.weight.at(kFirstOutside - 4, 5, 5), 1.0f);
  EXPECT_EQ(boundary.weight.at(kFirstOutside + 3, 5, 5), 1.0f);
  EXPECT_NEAR(boundary.weight.at(kFirstOutside + 5, 5, 5), 0.5f, 1e-5);
  EXPECT_EQ(boundary.weight.at(kFirstOutside + 7, 5, 5), 0.0f);
  EXPECT_EQ(boundary.inside.at(kFirstOutside - 1, 5, 5), 1);
  EXPECT_EQ(boundary.inside.at(kFirstOutside, 5, 5), 0);
}

TEST(DiffuseSliding, KeepsATangentialJumpThatDiffusionSmears) {
  const SlidingBoundary boundary = sliding_boundary(motion::signed_distance_mm(half_space()), 2);
  DisplacementField sliding = sliding_field(), diffusive = sliding_field();
  for (int step = 0; step < 10; ++step) {
    diffuse_sliding(sliding, 1.0, boundary, 2);
    diffuse_semi_implicit(diffusive, 1.0, 2);
  }
  for (int i = 0; i < kSize; ++i) {
    // Tangential: constant on each side, so the lines cut at the boundary keep it where the
    // weight is 1, but for what plain diffusion beyond carries in.
    if (i >= kFirstOutside - 4 && i < kFirstOutside + 4) {
      EXPECT_NEAR(sliding.at(i, 8, 9).y, i < kFirstOutside ? 2.0 : -2.0, 0.05) << i;
    }
    // Normal: the same as plain diffusion, continuous across the boundary.
    EXPECT_NEAR(sliding.at(i, 8, 9).x, diffusive.at(i, 8, 9).x, 1e-5) << i;
    EXPECT_NEAR(sliding.at(i, 8, 9).z, 0.0, 1e-6) << i;
  }
  const float sliding_jump_mm = sliding.at(9, 8, 9).y - sliding.at(10, 8, 9).y;
  const float diffusive_jump_mm = diffusive.at(9, 8, 9).y - diffusive.at(10, 8, 9).y;
  EXPECT_GT(sliding_jump_mm, 3.9);
  EXPECT_LT(diffusive_jump_mm, 1.0);  // smeared over several voxels
  const float normal_step_mm = sliding.at(9, 8, 9).x - sliding.at(10, 8, 9).x;
  EXPECT_LT(normal_step_mm, 0.25);
}

TEST(DiffuseSliding, IsPlainDiffusionFarFromTheBoundary) {
  // A boundary far off in one corner: the rest of the grid diffuses as diffuse_semi_implicit.
  motion::Mask corner(grid());
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) corner.at(i, j, k) = 1;
  const SlidingBoundary boundary = sliding_boundary(motion::signed_distance_mm(corner), 2);
  DisplacementField sliding(grid()), diffusive(grid());
  for (int k = 0; k < kSize; ++k)
    for (int j = 0; j < kSize; ++j)
      for (int i = 0; i < kSize; ++i)
        sliding.at(i, j, k) = diffusive.at(i, j, k) = glm::vec3(std::sin(0.4 * i), j % 3, k * 0.1);
  diffuse_sliding(sliding, 1.0, boundary, 2);
  diffuse_semi_implicit(diffusive, 1.0, 2);
  for (int k = 12; k < kSize; ++k)
    for (int j = 12; j < kSize; ++j)
      for (int i = 12; i < kSize; ++i)
        EXPECT_NEAR(glm::length(sliding.at(i, j, k) - diffusive.at(i, j, k)), 0.0, 1e-5);
}

}  // namespace
}  // namespace tidal::registration
