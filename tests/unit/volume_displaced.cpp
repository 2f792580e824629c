// x ↦ x + u(x) (libs/volume/displaced.hpp) against displacements computed here by hand: an
// affine field (which trilinear interpolation reproduces exactly) on a rotated, anisotropic,
// shifted grid, one voxel cell's corners weighted by hand, the border, and a MotionField's
// row-major direction.
#include "volume/displaced.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "msg/buffer.hpp"
#include "msg/motion_field.hpp"

namespace tidal::volume {
namespace {

// A rotation about an oblique axis, written out (not through Geometry).
glm::dmat3 oblique_rotation() {
  const double a = 0.4, b = -0.7;
  const glm::dmat3 about_z(glm::dvec3(std::cos(a), std::sin(a), 0),
                           glm::dvec3(-std::sin(a), std::cos(a), 0), glm::dvec3(0, 0, 1));
  const glm::dmat3 about_x(glm::dvec3(1, 0, 0), glm::dvec3(0, std::cos(b), std::sin(b)),
                           glm::dvec3(0, -std::sin(b), std::cos(b)));
  return about_x * about_z;
}

struct HandField {
  Geometry geometry;
  std::vector<float> values;  // 3 per voxel, i fastest
  DisplacementView view() const { return {geometry, values.data()}; }
};

// u(x) = A·x + b at every voxel centre, the centre computed from origin, direction, spacing.
HandField affine_field(const glm::dmat3& a, const glm::dvec3& b) {
  HandField field;
  field.geometry.size = {5, 4, 6};
  field.geometry.spacing_mm = {1.5, 2.0, 2.5};
  field.geometry.origin_mm = {-10, 20, 5};
  field.geometry.direction = oblique_rotation();
  const glm::dmat3 r = field.geometry.direction;
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 5; ++i) {
        const glm::dvec3 centre =
            glm::dvec3(-10, 20, 5) + r[0] * (1.5 * i) + r[1] * (2.0 * j) + r[2] * (2.5 * k);
        const glm::dvec3 u = a * centre + b;
        field.values.insert(field.values.end(), {float(u.x), float(u.y), float(u.z)});
      }
  return field;
}

TEST(Displaced, ReproducesAnAffineFieldInsideARotatedGrid) {
  const glm::dmat3 a(glm::dvec3(0.01, -0.02, 0.005), glm::dvec3(0.0, 0.03, -0.01),
                     glm::dvec3(0.02, 0.0, 0.015));
  const glm::dvec3 b(1.5, -2.0, 3.0);
  const HandField field = affine_field(a, b);
  std::mt19937 random(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const glm::dmat3 r = field.geometry.direction;
  for (int n = 0; n < 200; ++n) {
    // A point inside the grid's box of voxel centres, built from the axes by hand.
    const glm::dvec3 x = glm::dvec3(-10, 20, 5) + r[0] * (1.5 * 4 * unit(random)) +
                         r[1] * (2.0 * 3 * unit(random)) + r[2] * (2.5 * 5 * unit(random));
    const glm::dvec3 expected = x + a * x + b;
    const glm::dvec3 got = displaced(field.view(), x);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], expected[c], 1e-4) << "point " << n;
  }
}

TEST(Displaced, WeighsTheEightCornersOfItsCell) {
  HandField field;
  field.geometry.size = {2, 2, 2};
  field.geometry.spacing_mm = {2, 4, 8};
  field.values.assign(24, 0.0f);
  const float corner_x[8] = {1, 2, 3, 4, 5, 6, 7, 8};  // i + 2j + 4k order
  for (int c = 0; c < 8; ++c) field.values[3 * c] = corner_x[c];
  // At (0.5, 1, 6) mm: weights 0.25 along i, 0.25 along j, 0.75 along k.
  double expected = 0;
  for (int c = 0; c < 8; ++c) {
    const double wi = (c & 1) ? 0.25 : 0.75, wj = (c & 2) ? 0.25 : 0.75, wk = (c & 4) ? 0.75 : 0.25;
    expected += wi * wj * wk * corner_x[c];
  }
  const glm::dvec3 got = displacement_at(field.view(), {0.5, 1.0, 6.0});
  EXPECT_NEAR(got.x, expected, 1e-6);
  EXPECT_EQ(got.y, 0.0);
  EXPECT_EQ(displaced(field.view(), {0.5, 1.0, 6.0}).x, 0.5 + got.x);
}

TEST(Displaced, RepeatsTheBorderOutsideTheGrid) {
  const HandField field = affine_field(glm::dmat3(0.0), {1, 2, 3});
  HandField ramp = field;
  ramp.values[0] = 42;  // voxel (0, 0, 0)'s x
  const glm::dvec3 beyond_corner = glm::dvec3(-10, 20, 5) - field.geometry.direction[0] * 30.0 -
                                   field.geometry.direction[1] * 30.0 -
                                   field.geometry.direction[2] * 30.0;
  EXPECT_NEAR(displacement_at(ramp.view(), beyond_corner).x, 42.0, 1e-9);
  EXPECT_EQ(displacement_at(DisplacementView{}, beyond_corner), glm::dvec3(0.0));
}

TEST(Displaced, ViewsAMotionFieldWithItsRowMajorDirection) {
  const HandField hand = affine_field(glm::dmat3(0.01), {0.5, -0.5, 1});
  msg::Buffer buffer(msg::MotionField::descriptor(), hand.values.size());
  auto& field = buffer.as<msg::MotionField>();
  const Geometry& g = hand.geometry;
  for (int axis = 0; axis < 3; ++axis) {
    field.size[axis] = std::uint32_t(g.size[axis]);
    field.spacing_mm[axis] = g.spacing_mm[axis];
    field.origin_mm[axis] = g.origin_mm[axis];
    for (int column = 0; column < 3; ++column)
      field.direction[axis * 3 + column] = g.direction[column][axis];  // row `axis`
  }
  ASSERT_TRUE(field.displacement_mm.resize(hand.values.size()));
  std::copy(hand.values.begin(), hand.values.end(), field.displacement_mm.data());
  const DisplacementView view = view_of(field);
  EXPECT_TRUE(view.geometry.same_grid(g, 1e-12));
  const glm::dvec3 x = g.origin_mm + g.direction * glm::dvec3(3.0, 2.5, 4.0);
  EXPECT_EQ(displaced(view, x), displaced(hand.view(), x));

  ASSERT_TRUE(field.displacement_mm.resize(hand.values.size() - 1));  // shorter than its size
  EXPECT_EQ(view_of(field).displacement_mm, nullptr);
}

}  // namespace
}  // namespace tidal::volume
