#include "volume/picture.hpp"

#include <fmt/format.h>
#include <png.h>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>

namespace tidal::volume {
namespace {

using File = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

File open_file(const std::filesystem::path& path, const char* mode) {
  File file(std::fopen(path.c_str(), mode), &std::fclose);
  if (!file)
    throw std::runtime_error(
        fmt::format("cannot open {}: {}", path.string(), std::strerror(errno)));
  return file;
}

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

Rgb label_colour(std::int32_t id) {
  // Golden-ratio hues keep neighbouring ids apart.
  return from_hsv(std::fmod(id * 0.618033988749895, 1.0), 0.85, 1.0);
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

void write_png(const std::filesystem::path& path, const Picture& picture) {
  File file = open_file(path, "wb");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (png == nullptr || info == nullptr || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error(fmt::format("cannot write the PNG {}", path.string()));
  }
  png_init_io(png, file.get());
  png_set_IHDR(png, info, picture.width, picture.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < picture.height; ++y)
    png_write_row(
        png, reinterpret_cast<png_const_bytep>(&picture.pixels[std::size_t(y) * picture.width]));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
}

Picture read_png(const std::filesystem::path& path) {
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&image, path.c_str()))
    throw std::runtime_error(
        fmt::format("cannot read the PNG {}: {}", path.string(), image.message));
  image.format = PNG_FORMAT_RGB;
  Picture picture(static_cast<int>(image.width), static_cast<int>(image.height));
  if (!png_image_finish_read(&image, nullptr, picture.pixels.data(), 0, nullptr))
    throw std::runtime_error(
        fmt::format("cannot read the PNG {}: {}", path.string(), image.message));
  return picture;
}

Picture coronal(const Image& ct, int j, float low, float high, int scale) {
  const Geometry& g = ct.geometry;
  const int plane = middle_or(j, g.size.y);
  const int s = auto_scale(std::max(g.size.x, g.size.z), scale);
  Picture picture(g.size.x * s, g.size.z * s);
  for (int k = 0; k < g.size.z; ++k) {
    for (int i = 0; i < g.size.x; ++i) {
      const float value = ct.at(i, plane, k);
      const auto grey =
          static_cast<std::uint8_t>(std::clamp((value - low) / (high - low), 0.0f, 1.0f) * 255.0f);
      for (int dy = 0; dy < s; ++dy)
        for (int dx = 0; dx < s; ++dx)
          picture.at(i * s + dx, (g.size.z - 1 - k) * s + dy) = {grey, grey, grey};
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
  if (max_mm <= 0) {
    for (int k = 0; k < g.size.z; ++k)
      for (int i = 0; i < g.size.x; ++i) {
        const glm::vec3 u = field.at(i, plane, k);
        max_mm = std::max(max_mm, std::hypot(double(u.x), double(u.z)));
      }
    if (max_mm <= 0) max_mm = 1;
  }
  Picture picture = ct != nullptr ? coronal(*ct, plane, -1000, 400, s)
                                  : Picture(g.size.x * s, g.size.z * s, {255, 255, 255});
  for (int k = 0; k < g.size.z; ++k) {
    for (int i = 0; i < g.size.x; ++i) {
      const glm::vec3 u = field.at(i, plane, k);
      // Picture x follows +i, picture up follows +k (superior): hue is the in-plane angle.
      const double angle = std::atan2(double(u.z), double(u.x));
      const double magnitude = std::min(std::hypot(double(u.x), double(u.z)) / max_mm, 1.0);
      const Rgb c = from_hsv(angle / (2 * M_PI) + 0.5, magnitude, 1.0);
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
    const double length_scale = std::max(1.0, arrow_every * s * 0.45 / (max_mm * pixels_per_mm));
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

Picture beside(const std::vector<Picture>& pictures, int gap) {
  int width = 0, height = 0;
  for (const auto& p : pictures) {
    width += p.width + (width > 0 ? gap : 0);
    height = std::max(height, p.height);
  }
  Picture joined(width, height, {255, 255, 255});
  int left = 0;
  for (const auto& p : pictures) {
    for (int y = 0; y < p.height; ++y)
      for (int x = 0; x < p.width; ++x) joined.at(left + x, y) = p.at(x, y);
    left += p.width + gap;
  }
  return joined;
}

}  // namespace tidal::volume
