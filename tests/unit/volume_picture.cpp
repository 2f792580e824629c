#include "volume/picture.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>

namespace tidal::volume {
namespace {

Geometry cube(int n) {
  Geometry g;
  g.size = glm::ivec3(n);
  return g;
}

TEST(Picture, PngRoundTripKeepsEveryPixel) {
  Picture picture(7, 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 7; ++x) picture.at(x, y) = {std::uint8_t(x * 30), std::uint8_t(y * 80), 5};
  const auto path =
      std::filesystem::temp_directory_path() / ("picture-" + std::to_string(::getpid()) + ".png");
  write_png(path, picture);
  Picture back = read_png(path);
  std::filesystem::remove(path);
  EXPECT_EQ(back.width, 7);
  EXPECT_EQ(back.height, 3);
  EXPECT_EQ(back.pixels, picture.pixels);
}

TEST(Picture, CoronalPutsSuperiorAtTheTopAndWindowsHu) {
  Image ct(cube(4), -1000.0f);
  ct.at(0, 2, 3) = 400.0f;  // top slice (k = 3), first column
  Picture picture = coronal(ct, 2, -1000, 400, 1);
  ASSERT_EQ(picture.width, 4);
  ASSERT_EQ(picture.height, 4);
  EXPECT_EQ(picture.at(0, 0), (Rgb{255, 255, 255}));
  EXPECT_EQ(picture.at(0, 3), (Rgb{0, 0, 0}));
}

TEST(Picture, FieldColoursShowWhereTissueMoves) {
  DisplacementField field(cube(8), glm::vec3(0));
  for (int k = 0; k < 8; ++k)
    for (int i = 4; i < 8; ++i) field.at(i, 4, k) = glm::vec3(0, 0, 10);
  Picture picture = coronal_field(field, 4, 10, nullptr, 0);
  const int s = picture.width / 8;
  EXPECT_EQ(picture.at(0, 0), (Rgb{255, 255, 255}));      // still: white
  EXPECT_NE(picture.at(6 * s, 0), (Rgb{255, 255, 255}));  // moving: saturated colour
}

TEST(Picture, LabelsAreOutlinedOverTheSlice) {
  Image ct(cube(8), 0.0f);
  Labels labels(cube(8), 0);
  for (int k = 2; k < 6; ++k)
    for (int i = 2; i < 6; ++i) labels.at(i, 4, k) = 3;
  Picture picture = coronal(ct, 4, -1000, 1000, 1);
  const Rgb before = picture.at(2, 2);
  overlay_labels(picture, labels, 4);
  EXPECT_NE(picture.at(2, 2), before);
  EXPECT_EQ(picture.at(0, 0), before);
}

}  // namespace
}  // namespace tidal::volume
