// Label colours and opacities, CT windows (services/render/transfer.hpp), and the ray sampling
// rules of services/render/rays.hpp.
#include "services/render/transfer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "services/render/rays.hpp"

namespace tidal::services::render {
namespace {

TEST(TransferFunction, OpacityPerStepComposesAcrossStepLengths) {
  TransferFunction look;
  look.set(4, {.colour = {1, 0, 0}, .opacity_mm = 0.1f});
  const float one = look.step_opacity(4, 2.0f);
  const float half = look.step_opacity(4, 1.0f);
  EXPECT_NEAR(1 - (1 - half) * (1 - half), one, 1e-6);  // two 1 mm steps are one 2 mm step
  EXPECT_NEAR(one, 1 - 0.9 * 0.9, 1e-6);
  EXPECT_EQ(look.step_opacity(0, 2.0f), 0.0f);
  EXPECT_EQ(look.step_opacity(-3, 2.0f), 0.0f);  // outside 0 … 255 reads as background
}

TEST(TransferFunction, ShadesTheLabelColourByTheCtWindow) {
  TransferFunction look;
  look.set(1, {.colour = {1.0f, 0.5f, 0.0f}, .opacity_mm = 0.5f});
  look.window = {.level_hu = 0, .width_hu = 200};
  EXPECT_FLOAT_EQ(look.sample(1, -500, 1).r, 0.35f);  // below the window
  EXPECT_FLOAT_EQ(look.sample(1, 500, 1).r, 1.0f);    // above it
  EXPECT_FLOAT_EQ(look.sample(1, 0, 1).g, 0.5f * (0.35f + 0.65f * 0.5f));
  EXPECT_FLOAT_EQ(look.sample(1, 0, 1).a, 0.5f);
}

TEST(TransferFunction, DefaultsKeepAirClearAndNameEveryPhantomLabel) {
  const TransferFunction look = default_transfer();
  EXPECT_EQ(look.at(0).opacity_mm, 0.0f);
  EXPECT_GT(look.at(*label_named("liver")).opacity_mm, look.at(*label_named("body")).opacity_mm);
  EXPECT_GT(look.at(*label_named("spine")).opacity_mm, look.at(*label_named("liver")).opacity_mm);
  EXPECT_EQ(look.at(200).opacity_mm, look.at(*label_named("body")).opacity_mm);
  EXPECT_EQ(label_name(4), "liver");
  EXPECT_EQ(label_name(99), "label 99");
  TransferFunction changed = look;
  EXPECT_TRUE(changed.set("liver", {.colour = {0, 1, 0}, .opacity_mm = 0.2f}));
  EXPECT_FALSE(changed.set("kidney", {}));
  EXPECT_EQ(changed.at(4).opacity_mm, 0.2f);
}

TEST(TransferFunction, HasTheDocumentedWindowPresets) {
  ASSERT_TRUE(window_preset("abdomen"));
  EXPECT_EQ(window_preset("abdomen")->level_hu, 40);
  EXPECT_EQ(window_preset("lung")->width_hu, 1500);
  EXPECT_FALSE(window_preset("brain"));
  EXPECT_EQ(window_presets().size(), 4u);
}

TEST(Rays, FirstSampleOffsetIsHalfAStepWithoutJitterAndSeededWithIt) {
  RaySettings settings;
  EXPECT_EQ(first_sample_offset(3, 4, settings), 0.5f);
  settings.jitter = true;
  settings.jitter_seed = 7;
  std::set<float> offsets;
  for (std::uint32_t y = 0; y < 16; ++y)
    for (std::uint32_t x = 0; x < 16; ++x) {
      const float offset = first_sample_offset(x, y, settings);
      EXPECT_GE(offset, 0.0f);
      EXPECT_LT(offset, 1.0f);
      offsets.insert(offset);
    }
  EXPECT_GT(offsets.size(), 250u);  // 256 pixels, nearly all different
  const float seven = first_sample_offset(5, 9, settings);
  EXPECT_EQ(first_sample_offset(5, 9, settings), seven);
  settings.jitter_seed = 8;
  EXPECT_NE(first_sample_offset(5, 9, settings), seven);
  EXPECT_EQ(hash32(0), 0u);
  EXPECT_EQ(hash32(1), 0x688990c0u);  // lowbias32(1), computed apart in Python
}

TEST(Rays, CrossTheBoxOfVoxelCentresAndHalfAVoxel) {
  volume::Geometry ct;
  ct.size = {10, 20, 30};
  ct.spacing_mm = {2, 2, 2};
  ct.origin_mm = {0, 0, 0};
  // Along +y through the middle: from j = -0.5 to 19.5, i.e. y = -1 … 39 mm.
  const auto span = ray_through_box({{9, -101, 29}, {0, 1, 0}}, ct);
  ASSERT_TRUE(span);
  EXPECT_NEAR(span->enter_mm, 100, 1e-9);
  EXPECT_NEAR(span->exit_mm, 140, 1e-9);
  EXPECT_FALSE(ray_through_box({{9, -101, 29}, {0, -1, 0}}, ct));  // pointing away
  EXPECT_FALSE(ray_through_box({{50, -101, 29}, {0, 1, 0}}, ct));  // beside it
  const auto inside = ray_through_box({{9, 10, 29}, {0, 1, 0}}, ct);
  ASSERT_TRUE(inside);
  EXPECT_EQ(inside->enter_mm, 0.0);  // starts at the eye
  EXPECT_NEAR(inside->exit_mm, 29, 1e-9);
}

}  // namespace
}  // namespace tidal::services::render
