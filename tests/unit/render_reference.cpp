// The CPU reference ray caster (services/render/reference.hpp): opacity gathered through a
// uniform slab as the transfer function says, rays bent by a field on a coarser grid than the
// CT (the tissue is seen at x where x + u(x) is), straight rays ignoring it, the cut-away plane.
#include "services/render/reference.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace tidal::services::render {
namespace {

volume::Geometry cube_grid() {
  volume::Geometry g;
  g.size = {20, 20, 20};
  g.spacing_mm = glm::dvec3(2.0);
  g.origin_mm = glm::dvec3(-19.0);  // centred on 0: voxel centres -19 … 19 mm
  return g;
}

// A uniform displacement on a 2×2×2 grid that spans the CT (trilinear: the same everywhere).
struct UniformField {
  volume::Geometry geometry;
  std::vector<float> values;
  explicit UniformField(const glm::vec3& u) {
    geometry.size = {2, 2, 2};
    geometry.spacing_mm = glm::dvec3(40.0);
    geometry.origin_mm = glm::dvec3(-20.0);
    for (int voxel = 0; voxel < 8; ++voxel) values.insert(values.end(), {u.x, u.y, u.z});
  }
  volume::DisplacementView view() const { return {geometry, values.data()}; }
};

class ReferenceCaster : public ::testing::Test {
 protected:
  ReferenceCaster() : ct_(cube_grid(), 0.0f), labels_(cube_grid(), 0) {
    look_.set(1, {.colour = {1.0f, 1.0f, 1.0f}, .opacity_mm = 0.02f});
    look_.set(2, {.colour = {1.0f, 0.0f, 0.0f}, .opacity_mm = 0.9f});
  }
  Patient patient() const { return {ct_, labels_, look_}; }
  // From anterior, far away: rays nearly parallel to +y.
  EyeView eye() const {
    return eye_view({.distance_mm = 2000, .fov_y_deg = 2}, {}, Eye::centre, 64, 64);
  }
  // Label 2, opaque, in the 4×4×4 voxels around the reference point (0, 0, 6) mm.
  void opaque_cube() {
    for (int k = 11; k < 15; ++k)
      for (int j = 8; j < 12; ++j)
        for (int i = 8; i < 12; ++i) labels_.at(i, j, k) = 2;
  }
  float opacity_at(const volume::DisplacementView& field, const glm::dvec3& point,
                   const RaySettings& settings = {}) const {
    const glm::dvec3 pixel = eye().project(point);
    return cast_ray(patient(), field, eye(), int(std::lround(pixel.x)), int(std::lround(pixel.y)),
                    settings)
        .a;
  }

  volume::Image ct_;
  volume::Labels labels_;
  TransferFunction look_;
};

TEST_F(ReferenceCaster, GathersTheTransferFunctionsOpacityThroughAUniformSlab) {
  for (auto& label : labels_.voxels) label = 1;
  RaySettings settings{.termination_opacity = 1.0f};
  // 40 mm of label 1 at 0.02 per mm, sampled every 2 mm (20 samples): 1 - 0.98^40.
  const float opacity = opacity_at({}, {0, 0, 0}, settings);
  EXPECT_NEAR(opacity, 1.0 - std::pow(0.98, 40.0), 2e-4);
  settings.step_mm = 0.5;  // four times the samples, the same tissue
  EXPECT_NEAR(opacity_at({}, {0, 0, 0}, settings), opacity, 2e-3);
}

TEST_F(ReferenceCaster, StopsAtTheTerminationOpacity) {
  for (auto& label : labels_.voxels) label = 2;
  const float opacity = opacity_at({}, {0, 0, 0}, {.termination_opacity = 0.9f});
  EXPECT_GE(opacity, 0.9f);
  EXPECT_LT(opacity, 0.999f);  // one more 2 mm step of 0.9 per mm would pass 0.999
}

TEST_F(ReferenceCaster, BendsRaysSoThatTissueIsSeenWhereItsDisplacementPointsFrom) {
  opaque_cube();
  // u = +12 mm superior: the cube at z = 6 in the reference is seen at z = 6 - 12 = -6.
  const UniformField field({0.0f, 0.0f, 12.0f});
  EXPECT_GT(opacity_at(field.view(), {0, 0, -6}), 0.98f);
  EXPECT_LT(opacity_at(field.view(), {0, 0, 6}), 0.01f);
  // Straight rays show the reference anatomy.
  EXPECT_GT(opacity_at(field.view(), {0, 0, 6}, {.bent = false}), 0.98f);
  EXPECT_LT(opacity_at(field.view(), {0, 0, -6}, {.bent = false}), 0.01f);
  // No field: u = 0.
  EXPECT_GT(opacity_at({}, {0, 0, 6}), 0.98f);
}

TEST_F(ReferenceCaster, TheCutAwayPlaneRemovesWhatLiesOnItsNormalsSide) {
  opaque_cube();
  RaySettings settings;
  settings.cut = {.enabled = true, .point_mm = {0, 0, 0}, .normal = {0, 0, 1}};
  EXPECT_LT(opacity_at({}, {0, 0, 6}, settings), 0.01f);  // the cube lies at z > 0
  settings.cut.normal = {0, 0, -1};
  EXPECT_GT(opacity_at({}, {0, 0, 6}, settings), 0.98f);
  // The plane cuts where the tissue is seen (z = -6), not where it lies in the reference.
  settings.cut.normal = {0, 0, 1};
  const UniformField field({0.0f, 0.0f, 12.0f});
  EXPECT_GT(opacity_at(field.view(), {0, 0, -6}, settings), 0.98f);
}

TEST_F(ReferenceCaster, DrawsThePictureOverItsBackground) {
  opaque_cube();
  const volume::Picture picture =
      render_reference(patient(), {}, eye(), {.background = {0.0f, 0.0f, 1.0f}});
  ASSERT_EQ(picture.width, 64);
  const glm::dvec3 cube = eye().project({0, 0, 6});
  const volume::Rgb inside = picture.at(int(std::lround(cube.x)), int(std::lround(cube.y)));
  EXPECT_GE(inside.r, 80);  // red, shaded by the window at 0 HU: 0.35 + 0.65 · 0.4
  EXPECT_EQ(inside.g, 0);
  EXPECT_EQ(picture.at(0, 0), (volume::Rgb{0, 0, 255}));
}

}  // namespace
}  // namespace tidal::services::render
