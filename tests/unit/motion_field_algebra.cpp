// Field algebra against cases whose answer is known exactly: affine maps, whole-voxel shifts,
// smooth fields and their inverses.
#include <gtest/gtest.h>

#include <cmath>
#include <glm/gtc/matrix_transform.hpp>
#include <limits>
#include <random>

#include "motion/field_algebra.hpp"
#include "motion/phantom.hpp"
#include "volume/sampling.hpp"

namespace tidal::motion {
namespace {

using volume::DisplacementField;
using volume::Geometry;
using volume::Image;
using volume::Labels;

Geometry grid(glm::ivec3 size, glm::dvec3 spacing_mm, glm::dvec3 origin_mm = glm::dvec3(0.0),
              glm::dmat3 direction = glm::dmat3(1.0)) {
  Geometry g;
  g.size = size;
  g.spacing_mm = spacing_mm;
  g.origin_mm = origin_mm;
  g.direction = direction;
  return g;
}

// A rotation about an oblique axis, so that no axis of the grid is an axis of the patient.
glm::dmat3 oblique_direction() {
  return glm::dmat3(glm::rotate(glm::dmat4(1.0), 0.4, glm::normalize(glm::dvec3(1, 2, 3))));
}

// Smooth breathing-like motion: up to ~4 mm, changing by well under a voxel per voxel.
DisplacementField smooth_field(const Geometry& g) {
  DisplacementField u(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const glm::dvec3 x = g.to_xyz(glm::dvec3(i, j, k));
        u.at(i, j, k) = glm::vec3(2.0 * std::sin(x.x / 15.0) * std::cos(x.z / 20.0),
                                  1.5 * std::cos(x.y / 18.0 + 0.3),
                                  4.0 * std::exp(-glm::dot(x - 30.0, x - 30.0) / 900.0));
      }
  return u;
}

DisplacementField affine_field(const Geometry& g, const glm::dmat3& a, const glm::dvec3& b) {
  DisplacementField u(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const glm::dvec3 x = g.to_xyz(glm::dvec3(i, j, k));
        u.at(i, j, k) = glm::vec3(a * x + b - x);
      }
  return u;
}

TEST(FieldAlgebra, JacobianOfAffineMapIsItsDeterminantEverywhere) {
  const Geometry g = grid({12, 10, 9}, {1.5, 2.0, 2.5}, {-20, 5, 12}, oblique_direction());
  const glm::dmat3 a(glm::dvec3(1.10, 0.05, 0.00), glm::dvec3(-0.02, 0.90, 0.03),
                     glm::dvec3(0.04, 0.00, 1.05));
  const JacobianDeterminant jacobian = jacobian_determinant(affine_field(g, a, {3, -2, 1}));
  const double expected = glm::determinant(a);
  for (float det : jacobian.determinant.voxels) EXPECT_NEAR(det, expected, 2e-5);
  EXPECT_NEAR(jacobian.min, expected, 2e-5);
  EXPECT_NEAR(jacobian.max, expected, 2e-5);
  EXPECT_EQ(jacobian.folded_voxels, 0u);
  EXPECT_EQ(jacobian.folded_fraction, 0.0);
}

TEST(FieldAlgebra, JacobianCountsFoldedVoxels) {
  const Geometry g = grid({8, 8, 8}, {1, 1, 1});
  const glm::dmat3 mirror(glm::dvec3(-1, 0, 0), glm::dvec3(0, 1, 0), glm::dvec3(0, 0, 1));
  const JacobianDeterminant jacobian = jacobian_determinant(affine_field(g, mirror, {}));
  EXPECT_NEAR(jacobian.min, -1.0, 1e-6);
  EXPECT_NEAR(jacobian.max, -1.0, 1e-6);
  EXPECT_EQ(jacobian.folded_voxels, g.voxel_count());
  EXPECT_EQ(jacobian.folded_fraction, 1.0);
}

TEST(FieldAlgebra, JacobianOfZeroFieldIsExactlyOne) {
  const JacobianDeterminant jacobian =
      jacobian_determinant(DisplacementField(grid({5, 4, 1}, {0.7, 0.7, 3.0})));
  for (float det : jacobian.determinant.voxels) EXPECT_EQ(det, 1.0f);
}

TEST(FieldAlgebra, InverseOfSmoothFieldIsConsistentWithinFiftyMicrometres) {
  const Geometry g = grid({32, 30, 28}, {2.0, 2.0, 2.5}, {0, 0, 0}, oblique_direction());
  const DisplacementField u = smooth_field(g);
  const Inverse inverse = invert(u, {.max_iterations = 100, .tolerance_mm = 1e-3, .threads = 2});
  EXPECT_TRUE(inverse.converged) << inverse.iterations << " iterations";
  EXPECT_LE(inverse.error.mean_mm, 0.05);
  EXPECT_LE(inverse.error.max_mm, 0.05);
  EXPECT_EQ(inverse.error.inconsistent_voxels, 0u);
  // The report is what inverse_consistency measures.
  const InverseConsistency measured = inverse_consistency(u, inverse.field);
  EXPECT_NEAR(measured.mean_mm, inverse.error.mean_mm, 1e-9);
}

TEST(FieldAlgebra, InversionStopsWhenOnlyTornVoxelsAreLeft) {
  // The two halves move 4 mm apart: across the one voxel between them the map stretches
  // ninefold, the iteration cannot settle where it maps to, and everywhere else it settles.
  const Geometry g = grid({24, 4, 4}, {1.0, 1.0, 1.0});
  DisplacementField u(g);
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 24; ++i) u.at(i, j, k) = glm::vec3(i < 12 ? -4.0f : 4.0f, 0, 0);
  const Inverse inverse = invert(u, {.max_iterations = 1000, .tolerance_mm = 1e-3, .threads = 1});
  EXPECT_FALSE(inverse.converged);
  EXPECT_TRUE(inverse.stalled);
  EXPECT_LT(inverse.iterations, 100);
  EXPECT_GT(inverse.error.inconsistent_voxels, 0u);
  EXPECT_LT(inverse.error.inconsistent_voxels, g.voxel_count() / 2);
}

TEST(FieldAlgebra, ComposingWithTheInverseIsNearlyTheIdentity) {
  const Geometry g = grid({32, 30, 28}, {2.0, 2.0, 2.5});
  const DisplacementField u = smooth_field(g);
  const DisplacementField v = invert(u).field;
  // u∘v cancels by construction of v; v∘u because the inverse of a smooth map is two-sided.
  // Compared three voxels in from the border: beyond it a composition reaches out of the grid.
  for (const DisplacementField& identity : {compose(u, v), compose(v, u)}) {
    double sum = 0;
    std::size_t count = 0;
    for (int k = 3; k < g.size.z - 3; ++k)
      for (int j = 3; j < g.size.y - 3; ++j)
        for (int i = 3; i < g.size.x - 3; ++i, ++count) sum += glm::length(identity.at(i, j, k));
    EXPECT_LE(sum / double(count), 0.05);
  }
}

TEST(FieldAlgebra, ComposesConstantFieldsToTheirSum) {
  const Geometry g = grid({6, 5, 4}, {1.0, 1.0, 1.0});
  const DisplacementField u(g, glm::vec3(1.0f, 0.5f, 0.0f));
  const DisplacementField w(g, glm::vec3(0.0f, 0.25f, -0.5f));  // stays within the grid
  for (const glm::vec3& d : compose(u, w).voxels) EXPECT_EQ(d, glm::vec3(1.0f, 0.75f, -0.5f));
}

TEST(FieldAlgebra, ComposeAppliesTheSecondFieldWhereTheFirstLeads) {
  // w moves by +2 mm along x; u varies along x, so (u∘w)(x) = w + u(x + 2).
  const Geometry g = grid({10, 3, 3}, {1.0, 1.0, 1.0});
  DisplacementField u(g);
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 10; ++i) u.at(i, j, k) = glm::vec3(0, 0, float(i));
  const DisplacementField w(g, glm::vec3(2.0f, 0.0f, 0.0f));
  const DisplacementField composed = compose(u, w);
  EXPECT_EQ(composed.at(3, 1, 1), glm::vec3(2.0f, 0.0f, 5.0f));
  EXPECT_EQ(composed.at(7, 1, 1), glm::vec3(2.0f, 0.0f, 9.0f));
  // Half a voxel past the last voxel centre u's border value continues; beyond, u is 0.
  const DisplacementField half_voxel(g, glm::vec3(0.5f, 0.0f, 0.0f));
  EXPECT_EQ(compose(u, half_voxel).at(9, 1, 1), glm::vec3(0.5f, 0.0f, 9.0f));
  EXPECT_EQ(composed.at(8, 1, 1), glm::vec3(2.0f, 0.0f, 0.0f));
}

TEST(FieldAlgebra, WarpByWholeVoxelShiftIsExact) {
  const Geometry g = grid({16, 12, 10}, {1.5, 2.0, 2.5}, {-7.25, 3.0, 100.0});
  Image image(g);
  Labels labels(g);
  std::mt19937 random(7);
  std::uniform_real_distribution<float> hu(-1000.0f, 1500.0f);
  for (std::size_t n = 0; n < image.voxels.size(); ++n) {
    image.voxels[n] = hu(random);
    labels.voxels[n] = std::int32_t(n % 11);
  }
  const glm::ivec3 shift(2, -1, 3);
  const DisplacementField u(g, glm::vec3(glm::dvec3(shift) * g.spacing_mm));
  const float outside = -1024.0f;
  const Image warped = warp_image(image, u, outside, 2);
  const Labels warped_labels = warp_labels(labels, u, 2);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const glm::ivec3 from = glm::ivec3(i, j, k) + shift;
        const bool inside = g.contains(from.x, from.y, from.z);
        ASSERT_EQ(warped.at(i, j, k), inside ? image.at(from.x, from.y, from.z) : outside)
            << i << " " << j << " " << k;
        ASSERT_EQ(warped_labels.at(i, j, k), inside ? labels.at(from.x, from.y, from.z) : 0);
      }
}

TEST(FieldAlgebra, ExtendingWarpRepeatsTheBorderBeyondTheInput) {
  const Geometry g = grid({6, 5, 4}, {1.0, 1.0, 2.0});
  Image image(g);
  Labels labels(g);
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 6; ++i)
        image.at(i, j, k) = float(100 * k + i), labels.at(i, j, k) = k + 1;
  // Two slices down: the lowest two rows look beyond the input.
  const DisplacementField u(g, glm::vec3(0.0f, 0.0f, -4.0f));
  const Image warped = warp_image_extending(image, u);
  const Labels warped_labels = warp_labels_extending(labels, u);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(warped.at(i, 2, 0), float(i));  // slice 0 repeated
    EXPECT_EQ(warped.at(i, 2, 1), float(i));
    EXPECT_EQ(warped.at(i, 2, 3), float(100 + i));
    EXPECT_EQ(warped_labels.at(i, 2, 0), 1);
    EXPECT_EQ(warped_labels.at(i, 2, 3), 2);
  }
  EXPECT_EQ(warp_image(image, u, -1000.0f).at(0, 0, 0), -1000.0f);
  EXPECT_EQ(warp_labels(labels, u).at(0, 0, 0), 0);
}

TEST(FieldAlgebra, WarpAgreesWithPhysicalSamplingAcrossGrids) {
  // The image on one oblique grid, the field on another: the result is image(x + u(x)).
  const Geometry image_grid =
      grid({20, 18, 16}, {1.0, 1.2, 1.5}, {-5, -4, -3}, oblique_direction());
  const Geometry field_grid = grid({9, 8, 7}, {2.0, 2.0, 2.0}, {0, 0, 0});
  Image image(image_grid);
  for (int k = 0; k < 16; ++k)
    for (int j = 0; j < 18; ++j)
      for (int i = 0; i < 20; ++i) image.at(i, j, k) = float(i + 3 * j - 2 * k);
  const DisplacementField u = smooth_field(field_grid);
  const Image warped = warp_image(image, u, -1000.0f);
  for (int k = 0; k < 7; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 9; ++i) {
        const glm::dvec3 x = field_grid.to_xyz(glm::dvec3(i, j, k)) + glm::dvec3(u.at(i, j, k));
        EXPECT_NEAR(warped.at(i, j, k), volume::sample_linear(image, x, -1000.0f), 1e-3);
      }
}

// The phantom's fields are smooth except where the lungs slide along the chest wall (a true
// discontinuity of the tangential motion): the inverse is consistent on average.
TEST(FieldAlgebra, InverseOfPhantomFieldsIsConsistentWithinFiftyMicrometresOnAverage) {
  const Patient patient = Patient::from_seed(3);
  const Acquisition acquisition = acquire_cycle(SpirometrySignal(patient), 14);
  Geometry g = grid({40, 40, 40}, {9.0, 9.0, 9.0});
  g.origin_mm = glm::dvec3(-0.5 * 39 * 9.0);
  const Phantom phantom(patient, g, acquisition.phases[acquisition.reference].state);
  for (int phase : {4, 8, 11}) {
    const DisplacementField u = phantom.field(acquisition.phases[phase].state, 2);
    const Inverse inverse = invert(u, {.max_iterations = 100, .tolerance_mm = 1e-3, .threads = 2});
    EXPECT_LE(inverse.error.mean_mm, 0.05) << "phase " << phase;
  }
}

TEST(FieldAlgebra, RefusesNonFiniteFields) {
  const Geometry g = grid({4, 4, 4}, {1, 1, 1});
  DisplacementField u(g);
  u.at(1, 2, 3).y = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(find_non_finite(u), glm::ivec3(1, 2, 3));
  EXPECT_THROW(invert(u), FieldError);
  EXPECT_THROW(jacobian_determinant(u), FieldError);
  EXPECT_THROW(compose(u, DisplacementField(g)), FieldError);
  EXPECT_THROW(warp_image(Image(g), u), FieldError);
  try {
    warp_labels(Labels(g), u);
    FAIL() << "no error";
  } catch (const FieldError& e) {
    EXPECT_NE(std::string(e.what()).find("(1, 2, 3)"), std::string::npos) << e.what();
  }
}

TEST(FieldAlgebra, RefusesFieldWhoseVoxelsDoNotFitItsGrid) {
  DisplacementField u(grid({4, 4, 4}, {1, 1, 1}));
  u.voxels.pop_back();
  EXPECT_THROW(jacobian_determinant(u), FieldError);
}

}  // namespace
}  // namespace tidal::motion
