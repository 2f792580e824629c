#include "volume/picture.hpp"

#include <fmt/format.h>
#include <png.h>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>

#include "volume/atomic_file.hpp"
#include "volume/io_error.hpp"

namespace tidal::volume {
namespace {

int middle_or(int j, int size) {
  return j < 0 ? size / 2 : std::min(j, size - 1);
}

// Pixels per voxel so that a picture of `voxels` across comes to about 512 pixels.
int auto_scale(int voxels, int scale) {
  return scale > 0 ? scale : std::max(1, 512 / std::max(voxels, 1));
}

// HSV with h in [0, 1), s and v in [0, 1].
Rgb from_hsv(double h, double s, double v) {
  const double h6 = (h - std::floor(h)) * 6.0;
  const int sector = static_cast<int>(h6) % 6;
  const double f = h6 - std::floor(h6);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = 0, g = 0, b = 0;
  switch (sector) {
    case 0:
      r = v, g = t, b = p;
      break;
    case 1:
      r = q, g = v, b = p;
      break;
    case 2:
      r = p, g = v, b = t;
      break;
    case 3:
      r = p, g = q, b = v;
      break;
    case 4:
      r = t, g = p, b = v;
      break;
    default:
      r = v, g = p, b = q;
      break;
  }
  auto byte = [](double c) {
    return static_cast<std::uint8_t>(std::clamp(c, 0.0, 1.0) * 255.0 + 0.5);
  };
  return {byte(r), byte(g), byte(b)};
}

// The largest in-plane displacement of coronal plane `plane`, or 1 mm for a still plane.
double in_plane_max_mm(const DisplacementField& field, int plane) {
  const Geometry& g = field.geometry;
  double max_mm = 0;
  for (int k = 0; k < g.size.z; ++k)
    for (int i = 0; i < g.size.x; ++i) {
      const glm::vec3 u = field.at(i, plane, k);
      max_mm = std::max(max_mm, std::hypot(double(u.x), double(u.z)));
    }
  return max_mm > 0 ? max_mm : 1;
}

// How many times longer than the displacement the arrows are drawn: an arrow of `max_mm` reaches
// about half way to the next one, and none is drawn shorter than it is.
double arrow_length_scale(const Geometry& g, int scale, double max_mm, int arrow_every) {
  const double pixels_per_mm = scale / g.spacing_mm.x;
  return std::max(1.0, arrow_every * scale * 0.45 / (max_mm * pixels_per_mm));
}

void draw_line(Picture& picture, double x0, double y0, double x1, double y1, Rgb colour) {
  const int steps = static_cast<int>(std::ceil(std::max(std::abs(x1 - x0), std::abs(y1 - y0)))) + 1;
  for (int s = 0; s <= steps; ++s) {
    const double t = static_cast<double>(s) / steps;
    const int x = static_cast<int>(std::lround(x0 + (x1 - x0) * t));
    const int y = static_cast<int>(std::lround(y0 + (y1 - y0) * t));
    if (x >= 0 && y >= 0 && x < picture.width && y < picture.height) picture.at(x, y) = colour;
  }
}

}  // namespace

Rgb grey_of(float value, float low, float high) {
  const auto grey =
      static_cast<std::uint8_t>(std::clamp((value - low) / (high - low), 0.0f, 1.0f) * 255.0f);
  return {grey, grey, grey};
}

Rgb label_colour(std::int32_t id) {
  // Golden-ratio hues keep neighbouring ids apart.
  return from_hsv(std::fmod(id * 0.618033988749895, 1.0), 0.85, 1.0);
}

Rgb field_colour(double right_mm, double up_mm, double max_mm) {
  const double angle = std::atan2(up_mm, right_mm);
  const double magnitude = std::min(std::hypot(right_mm, up_mm) / max_mm, 1.0);
  return from_hsv(angle / (2 * M_PI) + 0.5, magnitude, 1.0);
}

// Encoded in memory, then written whole through AtomicFile: a failed write leaves no cut PNG.
void write_png(const std::filesystem::path& path, const Picture& picture) {
  std::string encoded;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (png == nullptr || info == nullptr || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw IoError(path, "cannot encode the PNG", "check the free memory and write it again");
  }
  png_set_write_fn(
      png, &encoded,
      [](png_structp p, png_bytep data, png_size_t size) {
        static_cast<std::string*>(png_get_io_ptr(p))->append(reinterpret_cast<char*>(data), size);
      },
      nullptr);
  png_set_IHDR(png, info, picture.width, picture.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < picture.height; ++y)
    png_write_row(
        png, reinterpret_cast<png_const_bytep>(&picture.pixels[std::size_t(y) * picture.width]));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  write_file_atomically(path, encoded);
}

Picture read_png(const std::filesystem::path& path) {
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&image, path.c_str()))
    throw IoError(path, fmt::format("cannot read the PNG ({})", image.message), "give a PNG file");
  image.format = PNG_FORMAT_RGB;
  Picture picture(static_cast<int>(image.width), static_cast<int>(image.height));
  if (!png_image_finish_read(&image, nullptr, picture.pixels.data(), 0, nullptr))
    throw IoError(path, fmt::format("cannot read the PNG ({})", image.message), "give a PNG file");
  return picture;
}

Picture coronal(const Image& ct, int j, float low, float high, int scale) {
  const Geometry& g = ct.geometry;
  const int plane = middle_or(j, g.size.y);
  const int s = auto_scale(std::max(g.size.x, g.size.z), scale);
  Picture picture(g.size.x * s, g.size.z * s);
  for (int k = 0; k < g.size.z; ++k) {
    for (int i = 0; i < g.size.x; ++i) {
      const Rgb grey = grey_of(ct.at(i, plane, k), low, high);
      for (int dy = 0; dy < s; ++dy)
        for (int dx = 0; dx < s; ++dx) picture.at(i * s + dx, (g.size.z - 1 - k) * s + dy) = grey;
    }
  }
  return picture;
}

void overlay_labels(Picture& picture, const Labels& labels, int j) {
  const Geometry& g = labels.geometry;
  const int plane = middle_or(j, g.size.y);
  const int s = std::max(1, picture.width / std::max(g.size.x, 1));
  for (int y = 0; y < picture.height; ++y) {
    for (int x = 0; x < picture.width; ++x) {
      const int i = x / s, k = g.size.z - 1 - y / s;
      if (i >= g.size.x || k < 0) continue;
      const std::int32_t id = labels.at(i, plane, k);
      if (id == 0) continue;
      // Only the label's outline, so the anatomy under it stays visible.
      const bool edge = (i > 0 && labels.at(i - 1, plane, k) != id) ||
                        (i + 1 < g.size.x && labels.at(i + 1, plane, k) != id) ||
                        (k > 0 && labels.at(i, plane, k - 1) != id) ||
                        (k + 1 < g.size.z && labels.at(i, plane, k + 1) != id);
      Rgb& p = picture.at(x, y);
      const Rgb c = label_colour(id);
      const double a = edge ? 0.9 : 0.25;
      p = {static_cast<std::uint8_t>(p.r * (1 - a) + c.r * a),
           static_cast<std::uint8_t>(p.g * (1 - a) + c.g * a),
           static_cast<std::uint8_t>(p.b * (1 - a) + c.b * a)};
    }
  }
}

Picture coronal_field(const DisplacementField& field, int j, double max_mm, const Image* ct,
                      int arrow_every) {
  const Geometry& g = field.geometry;
  const int plane = middle_or(j, g.size.y);
  const int s = auto_scale(std::max(g.size.x, g.size.z), 0);
  if (max_mm <= 0) max_mm = in_plane_max_mm(field, plane);
  Picture picture = ct != nullptr ? coronal(*ct, plane, -1000, 400, s)
                                  : Picture(g.size.x * s, g.size.z * s, {255, 255, 255});
  for (int k = 0; k < g.size.z; ++k) {
    for (int i = 0; i < g.size.x; ++i) {
      const glm::vec3 u = field.at(i, plane, k);
      // Picture x follows +i, picture up follows +k (superior): hue is the in-plane angle.
      const Rgb c = field_colour(u.x, u.z, max_mm);
      const double magnitude = std::min(std::hypot(double(u.x), double(u.z)) / max_mm, 1.0);
      const double a = ct != nullptr ? 0.6 * magnitude : 1.0;
      for (int dy = 0; dy < s; ++dy)
        for (int dx = 0; dx < s; ++dx) {
          Rgb& p = picture.at(i * s + dx, (g.size.z - 1 - k) * s + dy);
          p = {static_cast<std::uint8_t>(p.r * (1 - a) + c.r * a),
               static_cast<std::uint8_t>(p.g * (1 - a) + c.g * a),
               static_cast<std::uint8_t>(p.b * (1 - a) + c.b * a)};
        }
    }
  }
  if (arrow_every > 0) {
    // Arrows as long as the displacement would be on the picture (pixels per mm), at least 2.
    const double pixels_per_mm = s / g.spacing_mm.x;
    const double length_scale = arrow_length_scale(g, s, max_mm, arrow_every);
    for (int k = arrow_every / 2; k < g.size.z; k += arrow_every)
      for (int i = arrow_every / 2; i < g.size.x; i += arrow_every) {
        const glm::vec3 u = field.at(i, plane, k);
        const double x0 = (i + 0.5) * s, y0 = (g.size.z - 1 - k + 0.5) * s;
        const double x1 = x0 + u.x * pixels_per_mm * length_scale;
        const double y1 = y0 - u.z * pixels_per_mm * length_scale;
        draw_line(picture, x0, y0, x1, y1, {0, 0, 0});
        const double heading = std::atan2(y1 - y0, x1 - x0);
        for (double side : {2.6, -2.6})
          draw_line(picture, x1, y1, x1 + 4 * std::cos(heading + side),
                    y1 + 4 * std::sin(heading + side), {0, 0, 0});
      }
  }
  return picture;
}

// --- Figures

namespace {

constexpr Rgb kWhite{255, 255, 255}, kFrame{150, 150, 150};
constexpr int kMargin = 10;        // around the figure
constexpr int kColumnGap = 14;     // between panels
constexpr int kKeyMinWidth = 220;  // a panel with a key is at least this wide
constexpr int kBarHeight = 12;     // the grey scale
constexpr int kWheelRadius = 22;
constexpr int kSpacing = 6;  // between the parts of a figure and of a key
const TextStyle kTitleStyle{17, {0, 0, 0}, true, false};
const TextStyle kLabelStyle{14, {20, 20, 20}, false, false};
const TextStyle kKeyStyle{11, {40, 40, 40}, false, false};
const TextStyle kSourceStyle{11, {110, 110, 110}, false, false};
constexpr int kTitleLine = 23, kLabelLine = 20, kKeyLine = 14, kSourceLine = 15;
constexpr std::size_t kTitleLines = 3, kSourceLines = 3;

std::string source_text(const Figure& figure) {
  return figure.source.empty() ? "" : "from: " + figure.source;
}

bool has_key(const ColourKey& key) {
  return key.map != ColourKey::Map::none || !key.swatches.empty() || !key.note.empty();
}

// A value as a tick reads it: three significant digits, a true minus sign.
std::string number_text(double value) {
  std::string text =
      std::abs(value) >= 1000 ? fmt::format("{:.0f}", value) : fmt::format("{:.3g}", value);
  if (text == "-0") text = "0";
  if (text.starts_with('-')) text.replace(0, 1, "−");
  return text;
}

// The lines of `text` broken at spaces to fit `width`, at most `most` of them; a word longer
// than a line is cut at its start (paths keep their file name).
std::vector<std::string> wrapped(const std::string& text, int width, const TextStyle& style,
                                 std::size_t most) {
  std::vector<std::string> lines;
  std::string line;
  std::size_t at = 0;
  while (at < text.size()) {
    std::size_t end = text.find(' ', at);
    if (end == std::string::npos) end = text.size();
    const std::string word = text.substr(at, end - at);
    const std::string longer = line.empty() ? word : line + " " + word;
    if (!line.empty() && text_width(longer, style) > width) {
      lines.push_back(line);
      line = word;
    } else {
      line = longer;
    }
    at = end + 1;
  }
  if (!line.empty()) lines.push_back(line);
  if (lines.size() > most) {
    lines.resize(most);
    lines.back() += " …";
  }
  for (std::string& l : lines) l = fit_text(l, width, style, l.find(' ') == std::string::npos);
  return lines;
}

void frame(Picture& picture, Box box, Rgb colour) {
  for (int x = box.x - 1; x <= box.x + box.width; ++x)
    for (int y : {box.y - 1, box.y + box.height})
      if (x >= 0 && y >= 0 && x < picture.width && y < picture.height) picture.at(x, y) = colour;
  for (int y = box.y; y < box.y + box.height; ++y)
    for (int x : {box.x - 1, box.x + box.width})
      if (x >= 0 && x < picture.width && y >= 0 && y < picture.height) picture.at(x, y) = colour;
}

void centred_text(Picture& picture, int centre, int baseline, const std::string& text,
                  const TextStyle& style, int left, int right) {
  const int width = text_width(text, style);
  const int x = std::clamp(centre - width / 2, left, std::max(left, right - width));
  draw_text(picture, x, baseline, text, style);
}

// The parts of a key. Each lays itself out in a box of `width` at (x, y), draws itself when
// `into` is given, and returns its height.

// A grey bar from `low` to `high`, its ends and middle marked with their values, the unit
// beside it; `bar` gets the bar's box.
int grey_scale(const ColourKey& key, int width, Picture* into, int x, int y, Box* bar) {
  const int unit_width = key.unit.empty() ? 0 : text_width(key.unit, kKeyStyle) + kSpacing;
  int bar_width = std::min(width - unit_width - 24, 301);
  bar_width -= 1 - bar_width % 2;  // odd, so that one column is the middle value
  *bar = {x + (width - bar_width - unit_width) / 2, y + 2, bar_width, kBarHeight};
  if (into != nullptr) {
    for (int c = 0; c < bar->width; ++c) {
      const double value = key.low + (key.high - key.low) * c / (bar->width - 1);
      const Rgb grey = grey_of(float(value), float(key.low), float(key.high));
      for (int r = 0; r < bar->height; ++r) into->at(bar->x + c, bar->y + r) = grey;
    }
    frame(*into, *bar, kFrame);
    const int tick_top = bar->y + bar->height + 1;
    for (int n = 0; n < 3; ++n) {
      const int column = bar->x + n * (bar->width - 1) / 2;
      for (int r = 0; r < 3; ++r) into->at(column, tick_top + r) = kFrame;
      const double value = key.low + (key.high - key.low) * n / 2;
      centred_text(*into, column, tick_top + 3 + kKeyLine - 2, number_text(value), kKeyStyle, x,
                   x + width);
    }
    if (!key.unit.empty())
      draw_text(*into, bar->x + bar->width + kSpacing, bar->y + bar->height - 2, key.unit,
                kKeyStyle);
  }
  return 2 + kBarHeight + 4 + kKeyLine;
}

// The colour wheel of field_colour up to `high`, the patient's directions around it, and what
// hue and saturation mean beside it; `box` gets the wheel's square.
int colour_wheel(const ColourKey& key, int width, Picture* into, int x, int y, Box* box) {
  const int letter = kKeyLine + 2;  // room for the direction letters around the wheel
  const Box wheel{x + letter, y + letter, 2 * kWheelRadius + 1, 2 * kWheelRadius + 1};
  *box = wheel;
  if (into != nullptr) {
    const int cx = wheel.x + kWheelRadius, cy = wheel.y + kWheelRadius;
    for (int dy = -kWheelRadius; dy <= kWheelRadius; ++dy)
      for (int dx = -kWheelRadius; dx <= kWheelRadius; ++dx)
        if (dx * dx + dy * dy <= kWheelRadius * kWheelRadius)
          into->at(cx + dx, cy + dy) =
              field_colour(dx * key.high / kWheelRadius, -dy * key.high / kWheelRadius, key.high);
    // Picture right is the patient's left, up is superior (coronal(), radiological view).
    const int half = kKeyStyle.size_px / 3;
    draw_text(*into, cx - half, wheel.y - 4, "S", kKeyStyle);
    draw_text(*into, cx - half / 2, wheel.y + wheel.height + kKeyLine - 1, "I", kKeyStyle);
    draw_text(*into, wheel.x - letter + 3, cy + half, "R", kKeyStyle);
    draw_text(*into, wheel.x + wheel.width + 4, cy + half, "L", kKeyStyle);
    const int text_x = wheel.x + wheel.width + letter + kSpacing;
    const std::string lines[] = {
        "hue: direction of motion", "white: still",
        fmt::format("full colour: ≥ {} {}", number_text(key.high), key.unit)};
    for (int n = 0; n < 3; ++n)
      draw_text(*into, text_x, wheel.y + 6 + n * kKeyLine + kKeyLine / 2,
                fit_text(lines[n], x + width - text_x, kKeyStyle), kKeyStyle);
  }
  return wheel.height + 2 * letter;
}

// Each swatch as a small square and its name, in rows as wide as the key.
int swatch_rows(const ColourKey& key, int width, Picture* into, int x, int y) {
  int column = 0, row = 0;
  for (const Swatch& swatch : key.swatches) {
    const int item_width = 10 + 4 + text_width(swatch.name, kKeyStyle);
    if (column > 0 && column + item_width > width) column = 0, ++row;
    const int top = y + row * kKeyLine;
    if (into != nullptr) {
      for (int r = 2; r < 12; ++r)
        for (int c = 0; c < 10; ++c) into->at(x + column + c, top + r) = swatch.colour;
      draw_text(*into, x + column + 14, top + 11,
                fit_text(swatch.name, width - column - 14, kKeyStyle), kKeyStyle);
    }
    column += item_width + 10;
  }
  return (row + 1) * kKeyLine;
}

// A whole key: its scale, its swatches, its note, one under the other; `scale` gets the box of
// the bar or wheel.
int draw_key(const ColourKey& key, int width, Picture* into, int x, int y, Box* scale) {
  int height = 0;
  if (key.map == ColourKey::Map::grey) height = grey_scale(key, width, into, x, y, scale);
  if (key.map == ColourKey::Map::wheel) height = colour_wheel(key, width, into, x, y, scale);
  if (!key.swatches.empty()) {
    if (height > 0) height += 4;
    height += swatch_rows(key, width, into, x, y + height);
  }
  if (!key.note.empty()) {
    if (height > 0) height += 4;
    if (into != nullptr)
      draw_text(*into, x, y + height + kKeyLine - 3, fit_text(key.note, width, kKeyStyle),
                kKeyStyle);
    height += kKeyLine;
  }
  return height;
}

}  // namespace

FigureLayout layout(const Figure& figure) {
  FigureLayout placed;
  std::vector<int> columns;
  int inner = 0, panel_height = 0;  // the panels' row: its width and height
  for (const Panel& panel : figure.panels) {
    columns.push_back(has_key(panel.key) ? std::max(panel.picture.width, kKeyMinWidth)
                                         : panel.picture.width);
    inner += columns.back() + (inner > 0 ? kColumnGap : 0);
    panel_height = std::max(panel_height, panel.picture.height);
  }
  placed.width = inner + 2 * kMargin;

  const int title_lines = int(wrapped(figure.title, inner, kTitleStyle, kTitleLines).size());
  placed.title = {kMargin, kMargin, inner, title_lines * kTitleLine};
  const int label_top = kMargin + placed.title.height + (title_lines > 0 ? kSpacing : 0);
  const bool labelled = std::any_of(figure.panels.begin(), figure.panels.end(),
                                    [](const Panel& p) { return !p.label.empty(); });
  const int label_height = labelled ? kLabelLine : 0;
  const int panel_top = label_top + label_height + 2;
  const int key_top = panel_top + panel_height + kSpacing;
  int x = kMargin, key_height = 0;
  for (std::size_t n = 0; n < figure.panels.size(); ++n) {
    const Panel& panel = figure.panels[n];
    placed.labels.push_back({x, label_top, columns[n], label_height});
    placed.panels.push_back({x + (columns[n] - panel.picture.width) / 2, panel_top,
                             panel.picture.width, panel.picture.height});
    Box scale{};
    const int height =
        has_key(panel.key) ? draw_key(panel.key, columns[n], nullptr, x, key_top, &scale) : 0;
    placed.keys.push_back({x, key_top, columns[n], height});
    placed.bars.push_back(scale);
    key_height = std::max(key_height, height);
    x += columns[n] + kColumnGap;
  }
  int y = panel_top + panel_height + (key_height > 0 ? kSpacing + key_height : 0);
  const int source_lines =
      int(wrapped(source_text(figure), inner, kSourceStyle, kSourceLines).size());
  if (source_lines > 0) {
    placed.source = {kMargin, y + kSpacing, inner, source_lines * kSourceLine};
    y += kSpacing + placed.source.height;
  }
  placed.height = y + kMargin;
  return placed;
}

Picture draw(const Figure& figure) {
  const FigureLayout placed = layout(figure);
  Picture picture(placed.width, placed.height, kWhite);
  const std::vector<std::string> title =
      wrapped(figure.title, placed.title.width, kTitleStyle, kTitleLines);
  for (std::size_t n = 0; n < title.size(); ++n)
    draw_text(picture, placed.title.x, placed.title.y + int(n + 1) * kTitleLine - 6, title[n],
              kTitleStyle);
  for (std::size_t n = 0; n < figure.panels.size(); ++n) {
    const Panel& panel = figure.panels[n];
    const Box& label = placed.labels[n];
    draw_text(picture, label.x, label.y + kLabelLine - 5,
              fit_text(panel.label, label.width, kLabelStyle), kLabelStyle);
    const Box& at = placed.panels[n];
    for (int y = 0; y < at.height; ++y)
      std::copy_n(&panel.picture.pixels[std::size_t(y) * at.width], at.width,
                  &picture.at(at.x, at.y + y));
    Box scale;
    const Box& key = placed.keys[n];
    if (key.height > 0) draw_key(panel.key, key.width, &picture, key.x, key.y, &scale);
  }
  const std::vector<std::string> source =
      wrapped(source_text(figure), placed.source.width, kSourceStyle, kSourceLines);
  for (std::size_t n = 0; n < source.size(); ++n)
    draw_text(picture, placed.source.x, placed.source.y + int(n + 1) * kSourceLine - 4, source[n],
              kSourceStyle);
  return picture;
}

Panel grey_panel(const Image& image, std::string label, std::string unit, int j, float low,
                 float high) {
  Panel panel{coronal(image, j, low, high), std::move(label), {}};
  panel.key.map = ColourKey::Map::grey;
  panel.key.low = low;
  panel.key.high = high;
  panel.key.unit = std::move(unit);
  return panel;
}

Panel labelled_panel(const Image& ct, const Labels& labels, const LabelNames& names,
                     std::string label, int j) {
  Panel panel = grey_panel(ct, std::move(label), "HU", j);
  overlay_labels(panel.picture, labels, j);
  const int plane = middle_or(j, labels.geometry.size.y);
  std::vector<std::int32_t> seen;
  for (int k = 0; k < labels.geometry.size.z; ++k)
    for (int i = 0; i < labels.geometry.size.x; ++i)
      if (const std::int32_t id = labels.at(i, plane, k); id != 0) seen.push_back(id);
  std::sort(seen.begin(), seen.end());
  seen.erase(std::unique(seen.begin(), seen.end()), seen.end());
  for (const std::int32_t id : seen) {
    const auto named = std::find_if(names.begin(), names.end(),
                                    [&](const auto& name) { return name.first == id; });
    panel.key.swatches.push_back(
        {label_colour(id), named != names.end() ? named->second : fmt::format("label {}", id)});
  }
  return panel;
}

Panel field_panel(const DisplacementField& field, std::string label, int j, double max_mm,
                  const Image* ct, int arrow_every) {
  const Geometry& g = field.geometry;
  const int plane = middle_or(j, g.size.y);
  if (max_mm <= 0) max_mm = in_plane_max_mm(field, plane);
  Panel panel{coronal_field(field, plane, max_mm, ct, arrow_every), std::move(label), {}};
  panel.key.map = ColourKey::Map::wheel;
  panel.key.high = max_mm;
  panel.key.unit = "mm";
  if (arrow_every > 0) {
    const double scale =
        arrow_length_scale(g, auto_scale(std::max(g.size.x, g.size.z), 0), max_mm, arrow_every);
    panel.key.note = scale > 1.05
                         ? fmt::format("arrows: every {} voxels, drawn {}× as long", arrow_every,
                                       number_text(scale))
                         : fmt::format("arrows: every {} voxels, true length", arrow_every);
  }
  return panel;
}

}  // namespace tidal::volume
