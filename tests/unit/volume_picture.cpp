#include "volume/picture.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>

#include "support/limits.hpp"
#include "support/pictures.hpp"
#include "volume/io_error.hpp"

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

// A PNG that cannot be written whole (here: past the file size limit) is an error, and the
// picture already there stays as it was.
TEST(Picture, AFailedPngWriteKeepsTheOldPicture) {
  const auto path =
      std::filesystem::temp_directory_path() / ("picture-" + std::to_string(::getpid()) + ".png");
  Picture small(4, 4);
  write_png(path, small);
  Picture large(512, 512);
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 512; ++x)
      large.at(x, y) = {std::uint8_t(x * 7 + y), std::uint8_t(x ^ y), std::uint8_t(y * 13)};
  const int exit_code = testing::in_limited_child({.file_size_bytes = 4096}, [&] {
    try {
      write_png(path, large);
      return 2;
    } catch (const IoError& e) {
      return std::string(e.what()).find("File too large") != std::string::npos ? 0 : 3;
    }
  });
  EXPECT_EQ(exit_code, 0);
  const Picture back = read_png(path);
  std::filesystem::remove(path);
  EXPECT_EQ(back.width, 4);
  EXPECT_EQ(back.pixels, small.pixels);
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

// --- Figures: what a person needs to read a picture

using testing::ink;

bool white(const Picture& picture, const Box& box) {
  for (int y = box.y; y < box.y + box.height; ++y)
    for (int x = box.x; x < box.x + box.width; ++x)
      if (picture.at(x, y) != Rgb{255, 255, 255}) return false;
  return true;
}

// A CT of 32³ voxels: air, a body of soft tissue, a bright square of bone.
Image small_ct() {
  Image ct(cube(32), -1000.0f);
  for (int k = 4; k < 28; ++k)
    for (int j = 4; j < 28; ++j)
      for (int i = 4; i < 28; ++i) ct.at(i, j, k) = (i > 12 && i < 20 && k > 12) ? 700.0f : 40.0f;
  return ct;
}

Figure two_panel_figure() {
  const Image ct = small_ct();
  Image bright = ct;
  for (float& v : bright.voxels) v += 300.0f;
  return {.title = "A title that says what the picture shows",
          .panels = {grey_panel(ct, "first", "HU"), grey_panel(bright, "second", "HU")},
          .source = "/some/folder/phase-00.nii.gz"};
}

// The figure drawn, of the size its layout says (so that every box of the layout lies in it).
Picture drawn_as_laid_out(const Figure& figure) {
  Picture drawn = draw(figure);
  const FigureLayout placed = layout(figure);
  EXPECT_EQ(drawn.width, placed.width);
  EXPECT_EQ(drawn.height, placed.height);
  if (drawn.width != placed.width || drawn.height != placed.height)
    drawn = Picture(placed.width, placed.height, {255, 255, 255});
  return drawn;
}

TEST(Figure, DrawsEachPanelUnchangedWhereTheLayoutSays) {
  const Figure figure = two_panel_figure();
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  ASSERT_EQ(placed.panels.size(), 2u);
  for (std::size_t n = 0; n < 2; ++n) {
    const Picture& panel = figure.panels[n].picture;
    const Box& at = placed.panels[n];
    ASSERT_EQ(at.width, panel.width);
    ASSERT_EQ(at.height, panel.height);
    for (int y = 0; y < panel.height; ++y)
      for (int x = 0; x < panel.width; ++x)
        ASSERT_EQ(drawn.at(at.x + x, at.y + y), panel.at(x, y)) << n << " at " << x << "," << y;
  }
  EXPECT_LT(placed.panels[0].x + placed.panels[0].width, placed.panels[1].x);  // side by side
}

TEST(Figure, HasATitleBandWithTextAboveEverything) {
  ASSERT_TRUE(have_font()) << "install fonts-dejavu-core (scripts/install-deps.sh)";
  const Figure figure = two_panel_figure();
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  EXPECT_GE(placed.title.height, 17);
  EXPECT_LT(placed.title.y + placed.title.height, placed.labels[0].y);
  EXPECT_GT(ink(drawn, placed.title), 100);
  Figure untitled = figure;
  untitled.title.clear();
  EXPECT_EQ(layout(untitled).title.height, 0);
  EXPECT_LT(layout(untitled).panels[0].y, placed.panels[0].y);
}

TEST(Figure, LabelsEachPanelJustAboveIt) {
  ASSERT_TRUE(have_font());
  const Figure figure = two_panel_figure();
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  for (std::size_t n = 0; n < 2; ++n) {
    const Box& label = placed.labels[n];
    const Box& panel = placed.panels[n];
    EXPECT_GT(ink(drawn, label), 20) << n;
    EXPECT_LE(label.y + label.height, panel.y) << n;
    EXPECT_GE(label.y + label.height, panel.y - 4) << n;
    EXPECT_LE(label.x, panel.x) << n;
    EXPECT_GE(label.x + label.width, panel.x + panel.width) << n;
  }
  // Each label stays within its own column: the second's text is not under the first.
  Figure one_label = figure;
  one_label.panels[1].label.clear();
  const Picture only_first = drawn_as_laid_out(one_label);
  EXPECT_EQ(ink(only_first, placed.labels[1]), 0);
  EXPECT_GT(ink(only_first, placed.labels[0]), 20);
}

TEST(Figure, GreyBarMatchesTheWindowAtItsEndsAndMiddle) {
  const Figure figure = two_panel_figure();
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  const Box& bar = placed.bars[0];
  ASSERT_GT(bar.width, 100);
  ASSERT_EQ(bar.width % 2, 1);                                     // one column is the middle value
  EXPECT_GE(bar.y, placed.panels[0].y + placed.panels[0].height);  // under its panel
  const int row = bar.y + bar.height / 2;
  EXPECT_EQ(drawn.at(bar.x, row), grey_of(-1000, -1000, 400));
  EXPECT_EQ(drawn.at(bar.x + bar.width / 2, row), grey_of(-300, -1000, 400));
  EXPECT_EQ(drawn.at(bar.x + bar.width - 1, row), grey_of(400, -1000, 400));
  // The same greys the panel gives those values: air black, bone (700 HU, above 400) white.
  const Box& panel = placed.panels[0];
  EXPECT_EQ(drawn.at(panel.x, panel.y), drawn.at(bar.x, row));
  EXPECT_EQ(drawn.at(panel.x + panel.width / 2, panel.y + panel.height / 4),
            drawn.at(bar.x + bar.width - 1, row));
  for (int x = bar.x + 1; x < bar.x + bar.width; ++x)
    ASSERT_GE(drawn.at(x, row).r, drawn.at(x - 1, row).r) << "not a ramp at " << x;
}

TEST(Figure, GreyBarCarriesItsValuesAndUnit) {
  ASSERT_TRUE(have_font());
  Figure figure = two_panel_figure();
  const FigureLayout placed = layout(figure);
  const Box& bar = placed.bars[0];
  const Box& key = placed.keys[0];
  const Picture drawn = drawn_as_laid_out(figure);
  // Tick values under the bar, the unit to its right.
  const Box under{key.x, bar.y + bar.height + 1, key.width,
                  key.y + key.height - bar.y - bar.height - 1};
  const Box right{bar.x + bar.width + 1, bar.y - 2, key.x + key.width - bar.x - bar.width - 1,
                  bar.height + 4};
  EXPECT_GT(ink(drawn, under), 40);
  EXPECT_GT(ink(drawn, right), 10);
  figure.panels[0].key.unit.clear();
  const Box plain = layout(figure).bars[0];
  EXPECT_EQ(ink(drawn_as_laid_out(figure),
                {plain.x + plain.width + 1, plain.y - 2,
                 key.x + key.width - plain.x - plain.width - 1, plain.height + 4}),
            0);
}

TEST(Figure, ColourWheelKeyIsTheFieldsOwnColours) {
  DisplacementField field(cube(16), glm::vec3(0));
  field.at(3, 8, 12) = glm::vec3(6, 0, 0);  // picture right, the largest in the plane
  const Panel panel = field_panel(field, "u", 8, 0, nullptr, 0);
  EXPECT_DOUBLE_EQ(panel.key.high, 6.0);
  EXPECT_EQ(panel.key.unit, "mm");
  const Figure figure{.title = "field", .panels = {panel}, .source = "u.nii.gz"};
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  const Box& wheel = placed.bars[0];
  const int cx = wheel.x + wheel.width / 2, cy = wheel.y + wheel.height / 2;
  const int radius = wheel.width / 2;
  EXPECT_EQ(drawn.at(cx, cy), (Rgb{255, 255, 255}));  // still: white, as in the panel
  EXPECT_EQ(drawn.at(cx + radius, cy), field_colour(6, 0, 6));
  EXPECT_EQ(drawn.at(cx, cy - radius), field_colour(0, 6, 6));  // up: superior
  EXPECT_EQ(drawn.at(cx - radius, cy), field_colour(-6, 0, 6));
  // The moving voxel in the panel has the colour of the wheel's right edge.
  const int s = panel.picture.width / 16;
  const Box& at = placed.panels[0];
  EXPECT_EQ(drawn.at(at.x + 3 * s + s / 2, at.y + (15 - 12) * s + s / 2),
            drawn.at(cx + radius, cy));
}

TEST(Figure, FieldPanelSaysHowLongTheArrowsAreDrawn) {
  DisplacementField field(cube(32), glm::vec3(0.5f, 0, 0));
  const Panel panel = field_panel(field, "u");
  EXPECT_NE(panel.key.note.find("arrows: every 8 voxels, drawn"), std::string::npos)
      << panel.key.note;
  EXPECT_EQ(field_panel(field, "u", -1, 0, nullptr, 0).key.note, "");
}

TEST(Figure, LabelLegendNamesTheLabelsInTheSlice) {
  const Image ct = small_ct();
  Labels labels(cube(32), 0);
  for (int k = 4; k < 28; ++k)
    for (int i = 4; i < 28; ++i) labels.at(i, 16, k) = i < 16 ? 2 : 7;
  labels.at(5, 3, 5) = 9;  // in another plane: not in the legend
  const Panel panel = labelled_panel(ct, labels, {{2, "lung_left"}, {9, "kidney"}}, "labels", 16);
  ASSERT_EQ(panel.key.swatches.size(), 2u);
  EXPECT_EQ(panel.key.swatches[0].name, "lung_left");
  EXPECT_EQ(panel.key.swatches[0].colour, label_colour(2));
  EXPECT_EQ(panel.key.swatches[1].name, "label 7");
  EXPECT_EQ(panel.key.swatches[1].colour, label_colour(7));
  EXPECT_EQ(panel.key.map, ColourKey::Map::grey);  // the CT under the outlines
  EXPECT_EQ(panel.key.unit, "HU");
  // The swatches are drawn in the key, under the bar.
  const Figure figure{.title = "", .panels = {panel}, .source = ""};
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  int coloured = 0;
  for (int y = placed.bars[0].y + placed.bars[0].height; y < drawn.height; ++y)
    for (int x = 0; x < drawn.width; ++x) coloured += drawn.at(x, y) == label_colour(7);
  EXPECT_GE(coloured, 100);  // a 10 × 10 swatch
}

TEST(Figure, SourceLineAtTheBottomKeepsTheEndOfALongPath) {
  ASSERT_TRUE(have_font());
  Figure figure = two_panel_figure();
  const Picture drawn = drawn_as_laid_out(figure);
  const FigureLayout placed = layout(figure);
  EXPECT_GT(ink(drawn, placed.source), 20);
  EXPECT_EQ(placed.source.y + placed.source.height + 10, placed.height);
  EXPECT_GE(placed.source.y, placed.keys[0].y + placed.keys[0].height);
  const std::string path = "/a/very/long/folder/name/that/goes/on/and/on/phase-07.nii.gz";
  const std::string cut = fit_text(path, text_width(path) / 2, {}, true);
  EXPECT_TRUE(cut.starts_with("…")) << cut;
  EXPECT_TRUE(cut.ends_with("phase-07.nii.gz")) << cut;
  EXPECT_LE(text_width(cut), text_width(path) / 2);
}

TEST(Figure, AFigureWithoutTextIsJustItsPanels) {
  const Figure figure{.title = "", .panels = {{Picture(40, 30, {9, 9, 9}), "", {}}}, .source = ""};
  const Picture drawn = drawn_as_laid_out(figure);
  EXPECT_EQ(drawn.width, 40 + 20);
  EXPECT_EQ(drawn.height, 30 + 2 + 20);
  EXPECT_TRUE(white(drawn, {0, 0, drawn.width, 10}));
}

TEST(Text, VerticalTextRunsUpwardsFromItsStart) {
  ASSERT_TRUE(have_font());
  Picture picture(60, 200, {255, 255, 255});
  const TextStyle style{13, {0, 0, 0}, false, true};
  const int length = text_width("volume v (ml)", style);
  draw_text(picture, 30, 180, "volume v (ml)", style);
  EXPECT_GT(ink(picture, {14, 180 - length, 18, length}), 50);
  EXPECT_EQ(ink(picture, {0, 182, 60, 18}), 0);              // nothing below its start
  EXPECT_EQ(ink(picture, {0, 0, 60, 180 - length - 2}), 0);  // nor beyond its end
}

TEST(Text, WidthIsWhatIsDrawn) {
  ASSERT_TRUE(have_font());
  Picture picture(300, 30, {255, 255, 255});
  const int width = text_width("Tidal 12.3 mm φ");
  EXPECT_GT(width, 60);
  draw_text(picture, 10, 20, "Tidal 12.3 mm φ");
  EXPECT_GT(ink(picture, {10, 0, width, 30}), 50);
  EXPECT_EQ(ink(picture, {10 + width + 2, 0, 300 - width - 12, 30}), 0);
}

}  // namespace
}  // namespace tidal::volume
