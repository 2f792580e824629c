// Evaluation scores against cases whose answer is known by hand: a ball's distance map, a
// band around it, error statistics of a known field, and DICE of shifted boxes.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "motion/evaluation.hpp"

namespace tidal::motion {
namespace {

using volume::DisplacementField;
using volume::Geometry;
using volume::Labels;

Geometry grid(glm::ivec3 size, glm::dvec3 spacing_mm) {
  Geometry g;
  g.size = size;
  g.spacing_mm = spacing_mm;
  return g;
}

// A ball of radius 10 mm on an anisotropic grid: the transform must agree with brute force.
TEST(SignedDistance, MatchesBruteForceOnAnisotropicGrid) {
  const Geometry g = grid({24, 20, 16}, {1.0, 1.5, 2.0});
  Mask ball(g);
  const glm::dvec3 centre = g.to_xyz(glm::dvec3(11.3, 9.6, 7.2));
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        ball.at(i, j, k) = glm::length(g.to_xyz(glm::dvec3(i, j, k)) - centre) <= 10.0;
  const volume::Image distance = signed_distance_mm(ball);
  for (int k = 0; k < g.size.z; k += 3)
    for (int j = 0; j < g.size.y; j += 2)
      for (int i = 0; i < g.size.x; ++i) {
        const bool inside = ball.at(i, j, k) != 0;
        double nearest = INFINITY;
        for (int c = 0; c < g.size.z; ++c)
          for (int b = 0; b < g.size.y; ++b)
            for (int a = 0; a < g.size.x; ++a)
              if ((ball.at(a, b, c) != 0) != inside)
                nearest = std::min(nearest, glm::length(g.to_xyz(glm::dvec3(i, j, k)) -
                                                        g.to_xyz(glm::dvec3(a, b, c))));
        ASSERT_NEAR(distance.at(i, j, k), inside ? -nearest : nearest, 1e-4)
            << "at " << i << ", " << j << ", " << k;
      }
}

TEST(SignedDistance, EmptyRegionIsInfinitelyFarEverywhere) {
  const Mask empty(grid({5, 5, 5}, glm::dvec3(1.0)));
  const volume::Image distance = signed_distance_mm(empty);
  for (float d : distance.voxels) EXPECT_TRUE(std::isinf(d) && d > 0);
}

TEST(BoundaryBand, HoldsTheShellAroundASlab) {
  // A slab k < 10 on 1 mm voxels: the band of 2 mm is k = 8, 9 inside and 10, 11 outside.
  const Geometry g = grid({4, 4, 20}, glm::dvec3(1.0));
  Mask slab(g);
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) slab.at(i, j, k) = 1;
  const Mask band = boundary_band(slab, 2.0);
  for (int k = 0; k < 20; ++k)
    EXPECT_EQ(band.at(1, 2, k), k >= 8 && k <= 11 ? 1 : 0) << "k = " << k;
}

TEST(FieldError, MeanPercentileAndMaximumOverTheRegion) {
  // Errors 1, 2, …, 100 mm in the region, and a huge one outside it that must not count.
  const Geometry g = grid({101, 1, 1}, glm::dvec3(1.0));
  DisplacementField estimate(g), truth(g);
  Mask region(g, 1);
  for (int i = 0; i < 100; ++i) estimate.at(i, 0, 0) = glm::vec3(0, float(i + 1), 0);
  estimate.at(100, 0, 0) = glm::vec3(1000, 0, 0);
  region.at(100, 0, 0) = 0;
  const ErrorStats stats = field_error(estimate, truth, region);
  EXPECT_EQ(stats.voxels, 100u);
  EXPECT_NEAR(stats.mean_mm, 50.5, 1e-9);
  EXPECT_NEAR(stats.p95_mm, 95.0, 1e-9);
  EXPECT_NEAR(stats.max_mm, 100.0, 1e-9);
  EXPECT_NEAR(field_magnitude(estimate, region).mean_mm, 50.5, 1e-9);
}

TEST(FieldError, EmptyRegionGivesZeroVoxels) {
  const Geometry g = grid({3, 3, 3}, glm::dvec3(1.0));
  const ErrorStats stats =
      field_error(DisplacementField(g, glm::vec3(1)), DisplacementField(g), Mask(g));
  EXPECT_EQ(stats.voxels, 0u);
  EXPECT_EQ(stats.mean_mm, 0.0);
}

TEST(FieldError, DifferentGridsAreRefused) {
  EXPECT_THROW(field_error(DisplacementField(grid({3, 3, 3}, glm::dvec3(1.0))),
                           DisplacementField(grid({3, 3, 4}, glm::dvec3(1.0))),
                           Mask(grid({3, 3, 3}, glm::dvec3(1.0)))),
               std::invalid_argument);
}

TEST(Dice, OfTwoShiftedBoxesAndOfLabelSets) {
  // Boxes of 10 voxels along i, shifted by 2: overlap 8, so DICE = 16 / 20.
  const Geometry g = grid({20, 2, 2}, glm::dvec3(1.0));
  Labels a(g), b(g);
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 10; ++i) {
        a.at(i, j, k) = 2;
        b.at(i + 2, j, k) = i < 5 ? 2 : 3;  // the lungs split differently in b
      }
  const std::int32_t left[] = {2}, lungs[] = {2, 3}, absent[] = {9};
  EXPECT_NEAR(dice(a, b, lungs), 0.8, 1e-12);
  EXPECT_NEAR(dice(a, b, left), 2.0 * 5 / (10 + 5), 1e-12);  // b: 2 at i 2..6
  EXPECT_EQ(dice(a, b, absent), 1.0);
  const Mask mask = label_mask(b, lungs);
  EXPECT_EQ(std::count(mask.voxels.begin(), mask.voxels.end(), 1), 40);
}

}  // namespace
}  // namespace tidal::motion
