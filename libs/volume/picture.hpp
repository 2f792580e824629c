// Pictures a person looks at next to the numbers: coronal slices of a CT, label overlays,
// displacement fields as a colour wheel with arrows (like the paper's figures), written as PNG,
// and the figure around them that says what they are: a title, a label and a colour key under
// each panel (values and units), and the file the picture came from.
//
//   volume::Figure figure{.title = "Patient A: reference phase 00", .source = "phase-00.nii.gz"};
//   figure.panels.push_back(volume::grey_panel(ct, "CT", "HU"));
//   volume::write_png("phases.png", volume::draw(figure));
//
// Text is drawn by FreeType in the font fontconfig finds for "DejaVu Sans" (Debian's
// fonts-dejavu-core). Without a font every picture is still drawn, without its text, and the
// first text drawn warns once on stderr. Text may be drawn from any thread.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "volume/volume.hpp"

namespace tidal::volume {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb&) const = default;
};

struct Picture {
  int width = 0;
  int height = 0;
  std::vector<Rgb> pixels;  // row by row from the top

  Picture() = default;
  Picture(int w, int h, Rgb fill = {}) : width(w), height(h), pixels(std::size_t(w) * h, fill) {}
  Rgb& at(int x, int y) { return pixels[std::size_t(y) * width + x]; }
  const Rgb& at(int x, int y) const { return pixels[std::size_t(y) * width + x]; }
};

// Writes an 8-bit RGB PNG. Throws std::runtime_error naming the file if it cannot.
void write_png(const std::filesystem::path& path, const Picture& picture);
// Reads what write_png wrote (tests look at pixels).
Picture read_png(const std::filesystem::path& path);

// --- Slices

// The coronal plane j (-1: the middle one) of a CT: x to the right of the picture is the
// patient's right to left as radiologists view it, superior at the top; grey from `low` to
// `high` HU. Each voxel becomes `scale`×`scale` pixels (0: enough for about 512 pixels).
Picture coronal(const Image& ct, int j = -1, float low = -1000, float high = 400, int scale = 0);
// Labels drawn over a picture of the same slice (half transparent, one colour per id).
void overlay_labels(Picture& picture, const Labels& labels, int j = -1);
// The in-plane (x, z) displacement of coronal plane j as a colour wheel (hue: direction,
// saturation: magnitude up to `max_mm`; 0: the field's own maximum), with arrows every
// `arrow_every` voxels, over a faint CT if one is given.
Picture coronal_field(const DisplacementField& field, int j = -1, double max_mm = 0,
                      const Image* ct = nullptr, int arrow_every = 8);

// The colours the pictures above use, for keys and legends.
Rgb grey_of(float value, float low, float high);  // black at low, white at high
Rgb label_colour(std::int32_t id);
// An in-plane displacement (picture right, picture up) in mm, saturated at `max_mm`.
Rgb field_colour(double right_mm, double up_mm, double max_mm);

// --- Figures

// One category of a legend: a label's outline colour, a curve's colour.
struct Swatch {
  Rgb colour;
  std::string name;
};

// What a panel's colours mean, drawn under it.
struct ColourKey {
  enum class Map { none, grey, wheel };
  Map map = Map::none;
  // grey: the values drawn black and white; wheel: `high` is the displacement drawn fully
  // saturated (`low` unused).
  double low = 0, high = 1;
  std::string unit;              // "HU", "mm"; empty for a ratio
  std::vector<Swatch> swatches;  // categories, after the scale
  std::string note;              // one line at the end, e.g. how long the arrows are drawn
};

struct Panel {
  Picture picture;  // drawn unchanged
  std::string label;
  ColourKey key;
};

struct Figure {
  std::string title;  // wrapped to the figure's width
  std::vector<Panel> panels;
  std::string source;  // the files the picture came from: a footer line, shortened at its start
};

// A rectangle of a figure, in pixels from its top left corner.
struct Box {
  int x = 0, y = 0, width = 0, height = 0;
};

// Where draw() puts each part: the title band at the top, then per panel its label, the panel
// and its key under it, side by side; the source line at the bottom.
struct FigureLayout {
  int width = 0, height = 0;
  Box title, source;
  std::vector<Box> labels, panels, keys;
  std::vector<Box> bars;  // per key, its grey bar or colour wheel (empty: neither)
};
FigureLayout layout(const Figure& figure);
Picture draw(const Figure& figure);

// Panels of the slices above, with their keys filled in.
// The coronal plane j of `image` in grey from `low` to `high` `unit`.
Panel grey_panel(const Image& image, std::string label, std::string unit, int j = -1,
                 float low = -1000, float high = 400);
// A CT (HU) with its labels outlined, and a legend of the labels in the slice (`names` gives
// an id's name; an id without one is shown as its number).
using LabelNames = std::vector<std::pair<std::int32_t, std::string>>;
Panel labelled_panel(const Image& ct, const Labels& labels, const LabelNames& names,
                     std::string label, int j = -1);
// coronal_field's picture with a colour wheel for a key (its edge is the saturating magnitude,
// in mm) and the length the arrows are drawn at.
Panel field_panel(const DisplacementField& field, std::string label, int j = -1, double max_mm = 0,
                  const Image* ct = nullptr, int arrow_every = 8);

// --- Text (UTF-8, in pixels; nothing is drawn and widths are 0 without a font)

struct TextStyle {
  int size_px = 13;
  Rgb colour{0, 0, 0};
  bool bold = false;
  bool vertical = false;  // a quarter turn anticlockwise: read from bottom to top
};
// The length of `text` along its baseline.
int text_width(std::string_view text, const TextStyle& style = {});
// Draws `text` starting at (x, baseline), clipped to the picture; vertical text runs upwards.
void draw_text(Picture& picture, int x, int baseline, std::string_view text,
               const TextStyle& style = {});
// `text` cut to at most `width` pixels with "…": at its end, or at its start (for paths).
std::string fit_text(std::string_view text, int width, const TextStyle& style = {},
                     bool cut_start = false);
// Whether a font was found (false: text is not drawn, and one warning went to stderr).
bool have_font();

}  // namespace tidal::volume
