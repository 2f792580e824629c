// Pictures a person looks at next to the numbers: coronal slices of a CT, label overlays,
// displacement fields as a colour wheel with arrows (like the paper's figures), written as PNG.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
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
// Side by side, with `gap` pixels of white between.
Picture beside(const std::vector<Picture>& pictures, int gap = 8);

}  // namespace tidal::volume
