#include "services/spirometry/devices/v4l2.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <thread>
#include <utility>

#include "base/clock.hpp"
#include "msg/surrogate_sample.hpp"

namespace tidal::services::spirometry {

namespace {

constexpr std::string_view kFormatNames[] = {"yuyv", "mjpeg", "grey"};

// The region the settings mean for an image of width x height.
RegionOfInterest effective_roi(const RegionOfInterest& roi, int width, int height) {
  if (roi.width == 0 || roi.height == 0) return {0, 0, width, height};
  return roi;
}

class SyntheticFrameSource final : public FrameSource {
 public:
  SyntheticFrameSource(const SyntheticMarker& marker, double fps) : marker_(marker), fps_(fps) {}

  void open() override {
    opened_ = std::chrono::steady_clock::now();
    index_ = 0;
  }

  Result<std::optional<Frame>> next(std::chrono::milliseconds timeout) override {
    const double t_s = static_cast<double>(index_) / fps_;
    const auto due = opened_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                   std::chrono::duration<double>(t_s));
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    if (due > deadline) {
      std::this_thread::sleep_until(deadline);
      return std::nullopt;
    }
    std::this_thread::sleep_until(due);
    Frame frame;
    frame.width = marker_.width;
    frame.height = marker_.height;
    frame.format = marker_.format;
    frame.stride_bytes = render_synthetic_frame(marker_, t_s, index_, pixels_);
    frame.bytes = pixels_;
    frame.stamp_ns = realtime_ns();
    ++index_;
    return frame;
  }

  void close() noexcept override {}

 private:
  SyntheticMarker marker_;
  double fps_;
  std::chrono::steady_clock::time_point opened_;
  std::uint64_t index_ = 0;
  std::vector<std::uint8_t> pixels_;
};

// The synthetic marker a camera's settings mean: in the middle of the region, breathing over
// a quarter of the region's extent along the axis.
SyntheticMarker synthetic_marker_for(const CameraSettings& settings) {
  const RegionOfInterest roi = effective_roi(settings.roi, settings.width, settings.height);
  SyntheticMarker marker;
  marker.width = settings.width;
  marker.height = settings.height;
  marker.format = frame_format_of(settings.pixel_format);
  marker.axis = settings.axis;
  const bool vertical = settings.axis == MarkerAxis::vertical;
  marker.amplitude_px = (vertical ? roi.height : roi.width) / 4.0;
  marker.radius_px = std::min(8.0, std::min(roi.width, roi.height) / 8.0);
  marker.rest_x_px = roi.x + (roi.width - 1) / 2.0 - (vertical ? 0 : marker.amplitude_px / 2);
  marker.rest_y_px = roi.y + (roi.height - 1) / 2.0 + (vertical ? marker.amplitude_px / 2 : 0);
  return marker;
}

// Where a frame's luma bytes are: `stride` bytes a row, `step` bytes a pixel.
struct LumaLayout {
  std::size_t stride;
  std::size_t step;
};

// The background's luma: marker.background plus noise, a sum of four uniforms (Irwin-Hall)
// scaled to noise_sigma, from splitmix64: close enough to Gaussian, bounded at 3.5 sigma, and
// cheap at 30 fps.
void draw_background(const SyntheticMarker& marker, std::uint64_t frame_index,
                     const LumaLayout& layout, std::vector<std::uint8_t>& pixels) {
  std::uint64_t state = marker.seed * 0x9E3779B97F4A7C15ull + frame_index * 0xD1B54A32D192ED03ull;
  const double noise_scale = marker.noise_sigma * std::sqrt(3.0) / 65536.0;
  for (std::size_t y = 0; y < static_cast<std::size_t>(marker.height); ++y) {
    for (std::size_t x = 0; x < static_cast<std::size_t>(marker.width); ++x) {
      std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
      z ^= z >> 31;
      const double sum = static_cast<double>((z & 0xffff) + ((z >> 16) & 0xffff) +
                                             ((z >> 32) & 0xffff) + (z >> 48));
      const double luma = marker.background + (sum - 2 * 65536.0) * noise_scale;
      pixels[y * layout.stride + x * layout.step] =
          static_cast<std::uint8_t>(std::clamp(std::lround(luma), 0l, 255l));
    }
  }
}

// The disc, anti-aliased: each pixel on its rim gets the share of it the disc covers.
void draw_disc(const SyntheticMarker& marker, PointPx centre, const LumaLayout& layout,
               std::vector<std::uint8_t>& pixels) {
  const double radius = marker.radius_px;
  const auto first = [](double at) { return static_cast<long>(std::floor(at)); };
  const long x0 = std::max(0l, first(centre.x - radius - 1));
  const long y0 = std::max(0l, first(centre.y - radius - 1));
  const long x1 = std::min(static_cast<long>(marker.width) - 1, first(centre.x + radius + 2));
  const long y1 = std::min(static_cast<long>(marker.height) - 1, first(centre.y + radius + 2));
  constexpr int kSamples = 8;  // per axis, for the coverage of pixels on the disc's rim
  for (long y = y0; y <= y1; ++y) {
    for (long x = x0; x <= x1; ++x) {
      const double dx = static_cast<double>(x) - centre.x;
      const double dy = static_cast<double>(y) - centre.y;
      const double distance = std::sqrt(dx * dx + dy * dy);
      double coverage = 0;
      if (distance <= radius - 0.75) {
        coverage = 1;
      } else if (distance < radius + 0.75) {
        // A pixel is the square around its centre; count sub-pixel samples inside the disc.
        int inside = 0;
        for (int j = 0; j < kSamples; ++j) {
          for (int i = 0; i < kSamples; ++i) {
            const double sx = dx - 0.5 + (i + 0.5) / kSamples;
            const double sy = dy - 0.5 + (j + 0.5) / kSamples;
            inside += sx * sx + sy * sy <= radius * radius;
          }
        }
        coverage = static_cast<double>(inside) / (kSamples * kSamples);
      }
      std::uint8_t& pixel = pixels[static_cast<std::size_t>(y) * layout.stride +
                                   static_cast<std::size_t>(x) * layout.step];
      const double luma = pixel + (marker.peak - marker.background) * coverage;
      pixel = static_cast<std::uint8_t>(std::clamp(std::lround(luma), 0l, 255l));
    }
  }
}

// A frame's luma inside a region, addressed from the region's corner.
struct RegionLuma {
  const Frame& frame;
  RegionOfInterest roi;
  std::size_t step;  // bytes from one pixel's luma to the next
  int width() const { return roi.width; }
  int height() const { return roi.height; }
  int operator()(int x, int y) const {
    return frame.bytes[static_cast<std::size_t>(roi.y + y) * frame.stride_bytes +
                       static_cast<std::size_t>(roi.x + x) * step];
  }
};

// An 8-connected component of pixels above threshold, in region pixels.
struct Blob {
  std::int32_t label = 0;  // 0: none
  double light = -1;       // luma above the background, summed over the blob
  int pixels = 0;
  bool touches_edge = false;  // reaches the region's edge
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

// Pass 1: labels -1 for a pixel that can be marker (above threshold), 0 for the others, whose
// mean is the background level it returns.
double mark_bright_pixels(const RegionLuma& luma, int threshold,
                          std::vector<std::int32_t>& labels) {
  const int w = luma.width();
  double background_sum = 0;
  std::size_t background_pixels = 0;
  for (int y = 0; y < luma.height(); ++y) {
    for (int x = 0; x < w; ++x) {
      const int value = luma(x, y);
      const bool bright = value > threshold;
      labels[static_cast<std::size_t>(y * w + x)] = bright ? -1 : 0;
      if (!bright) {
        background_sum += value;
        ++background_pixels;
      }
    }
  }
  return background_pixels > 0 ? background_sum / static_cast<double>(background_pixels)
                               : threshold;
}

// The blob that holds pixel `start`, flood-filled with `label`.
Blob fill_blob(const RegionLuma& luma, double background, int start, std::int32_t label,
               std::vector<std::int32_t>& labels, std::vector<std::int32_t>& stack) {
  const int w = luma.width(), h = luma.height();
  Blob blob{label, 0, 0, false, w, h, -1, -1};
  stack.clear();
  stack.push_back(start);
  labels[static_cast<std::size_t>(start)] = label;
  while (!stack.empty()) {
    const int at = stack.back();
    stack.pop_back();
    const int x = at % w;
    const int y = at / w;
    blob.light += luma(x, y) - background;
    ++blob.pixels;
    blob.touches_edge = blob.touches_edge || x == 0 || y == 0 || x == w - 1 || y == h - 1;
    blob.x0 = std::min(blob.x0, x);
    blob.x1 = std::max(blob.x1, x);
    blob.y0 = std::min(blob.y0, y);
    blob.y1 = std::max(blob.y1, y);
    for (int ny = std::max(0, y - 1); ny <= std::min(h - 1, y + 1); ++ny) {
      for (int nx = std::max(0, x - 1); nx <= std::min(w - 1, x + 1); ++nx) {
        auto& neighbour = labels[static_cast<std::size_t>(ny * w + nx)];
        if (neighbour == -1) {
          neighbour = label;
          stack.push_back(ny * w + nx);
        }
      }
    }
  }
  return blob;
}

// Pass 2: labels every blob; the one with the most light above the background.
Blob brightest_blob(const RegionLuma& luma, double background, std::vector<std::int32_t>& labels,
                    std::vector<std::int32_t>& stack) {
  Blob best;
  std::int32_t next_label = 1;
  for (int start = 0; start < luma.width() * luma.height(); ++start) {
    if (labels[static_cast<std::size_t>(start)] != -1) continue;
    const Blob blob = fill_blob(luma, background, start, next_label++, labels, stack);
    if (blob.light > best.light) best = blob;
  }
  return best;
}

// Pass 3: the centroid over the blob and its one-pixel rim (the rim holds the partly covered
// pixels below threshold), weighted by luma above background, in region pixels; nullopt when
// nothing weighs. The blob does not touch the region's edge, so its box grown by one pixel stays
// inside the region.
std::optional<PointPx> weighted_centre(const RegionLuma& luma, double background, const Blob& blob,
                                       const std::vector<std::int32_t>& labels) {
  const int w = luma.width(), h = luma.height();
  const auto in_blob = [&](int x, int y) {
    return x >= 0 && y >= 0 && x < w && y < h &&
           labels[static_cast<std::size_t>(y * w + x)] == blob.label;
  };
  double weight_sum = 0, x_sum = 0, y_sum = 0;
  for (int y = blob.y0 - 1; y <= blob.y1 + 1; ++y) {
    for (int x = blob.x0 - 1; x <= blob.x1 + 1; ++x) {
      bool in = in_blob(x, y);
      if (!in && labels[static_cast<std::size_t>(y * w + x)] == 0) {
        for (int ny = y - 1; ny <= y + 1 && !in; ++ny)
          for (int nx = x - 1; nx <= x + 1 && !in; ++nx) in = in_blob(nx, ny);
      }
      if (!in) continue;
      const double weight = std::max(0.0, luma(x, y) - background);
      weight_sum += weight;
      x_sum += weight * x;
      y_sum += weight * y;
    }
  }
  if (!(weight_sum > 0)) return std::nullopt;
  return PointPx{x_sum / weight_sum, y_sum / weight_sum};
}

}  // namespace

std::string_view pixel_format_name(PixelFormat format) {
  return kFormatNames[static_cast<int>(format)];
}

FrameFormat frame_format_of(PixelFormat format) {
  switch (format) {
    case PixelFormat::yuyv:
      return FrameFormat::yuyv;
    case PixelFormat::grey:
      return FrameFormat::grey;
    case PixelFormat::mjpeg:
      return FrameFormat::yuv420;  // libv4l2 decodes the JPEG; see make_v4l2_frame_source
  }
  return FrameFormat::grey;
}

std::optional<PixelFormat> pixel_format_from_name(std::string_view name) {
  for (std::size_t i = 0; i < std::size(kFormatNames); ++i)
    if (kFormatNames[i] == name) return static_cast<PixelFormat>(i);
  return std::nullopt;
}

std::optional<std::string> camera_settings_problem(const CameraSettings& settings) {
  if (settings.width <= 0 || settings.height <= 0)
    return fmt::format("width = {}, height = {}: both must be > 0", settings.width,
                       settings.height);
  if (settings.pixel_format == PixelFormat::yuyv && settings.width % 2 != 0)
    return fmt::format("width = {}: YUYV needs an even width", settings.width);
  if (!(settings.fps > 0)) return fmt::format("fps = {} must be > 0", settings.fps);
  if (settings.threshold < 0 || settings.threshold > 254)
    return fmt::format("threshold = {} must be within 0..254", settings.threshold);
  if (settings.min_blob_pixels < 1)
    return fmt::format("min_blob_pixels = {} must be >= 1", settings.min_blob_pixels);
  const RegionOfInterest& roi = settings.roi;
  if (roi.width < 0 || roi.height < 0 || roi.x < 0 || roi.y < 0)
    return fmt::format("roi = {{x = {}, y = {}, width = {}, height = {}}}: no value may be < 0",
                       roi.x, roi.y, roi.width, roi.height);
  const RegionOfInterest region = effective_roi(roi, settings.width, settings.height);
  if (region.x + region.width > settings.width || region.y + region.height > settings.height)
    return fmt::format(
        "roi = {{x = {}, y = {}, width = {}, height = {}}} reaches outside the {}x{} image",
        region.x, region.y, region.width, region.height, settings.width, settings.height);
  if (region.width < 3 || region.height < 3)
    return fmt::format("roi is {}x{}: it must be at least 3x3 pixels", region.width, region.height);
  return std::nullopt;
}

PointPx synthetic_marker_centre(const SyntheticMarker& marker, double t_s) {
  const double excursion_px =
      marker.amplitude_px * (1 - std::cos(2 * std::numbers::pi * t_s / marker.period_s)) / 2;
  if (marker.axis == MarkerAxis::vertical)
    return {marker.rest_x_px, marker.rest_y_px - excursion_px};
  return {marker.rest_x_px + excursion_px, marker.rest_y_px};
}

std::size_t render_synthetic_frame(const SyntheticMarker& marker, double t_s,
                                   std::uint64_t frame_index, std::vector<std::uint8_t>& pixels) {
  const auto width = static_cast<std::size_t>(marker.width);
  const auto height = static_cast<std::size_t>(marker.height);
  LumaLayout layout{width, 1};
  std::size_t bytes = width * height;
  if (marker.format == FrameFormat::yuyv) {
    layout = {2 * width, 2};
    bytes = layout.stride * height;
  } else if (marker.format == FrameFormat::yuv420) {
    bytes = width * height + 2 * ((width + 1) / 2) * ((height + 1) / 2);
  }
  pixels.assign(bytes, 128);  // chroma of grey; luma is written below
  draw_background(marker, frame_index, layout, pixels);
  draw_disc(marker, synthetic_marker_centre(marker, t_s), layout, pixels);
  return layout.stride;
}

std::unique_ptr<FrameSource> make_synthetic_frame_source(const SyntheticMarker& marker,
                                                         double fps) {
  return std::make_unique<SyntheticFrameSource>(marker, fps);
}

MarkerTracker::MarkerTracker(const CameraSettings& settings)
    : roi_(settings.roi),
      threshold_(settings.threshold),
      min_blob_pixels_(settings.min_blob_pixels) {}

MarkerFix MarkerTracker::find(const Frame& frame) {
  RegionOfInterest roi = effective_roi(roi_, frame.width, frame.height);
  roi.width = std::min(roi.width, frame.width - roi.x);
  roi.height = std::min(roi.height, frame.height - roi.y);
  MarkerFix fix;
  if (roi.width <= 0 || roi.height <= 0) return fix;
  const RegionLuma luma{frame, roi, frame.format == FrameFormat::yuyv ? 2u : 1u};
  labels_.resize(static_cast<std::size_t>(roi.width) * static_cast<std::size_t>(roi.height));
  stack_.reserve(labels_.size());
  const double background = mark_bright_pixels(luma, threshold_, labels_);
  const Blob best = brightest_blob(luma, background, labels_, stack_);
  fix.blob_pixels = best.pixels;
  fix.touches_edge = best.touches_edge;
  if (best.label == 0 || best.pixels < min_blob_pixels_ || best.touches_edge) return fix;
  if (const std::optional<PointPx> centre = weighted_centre(luma, background, best, labels_)) {
    fix.found = true;
    fix.centre = {roi.x + centre->x, roi.y + centre->y};
  }
  return fix;
}

V4l2Device::V4l2Device(CameraSettings settings, std::unique_ptr<FrameSource> frames)
    : settings_(std::move(settings)), frames_(std::move(frames)), tracker_(settings_) {}

void V4l2Device::open() {
  if (auto problem = camera_settings_problem(settings_))
    throw DeviceError(fmt::format("{}: {}", describe(), *problem));
  frames_->open();
}

Result<std::optional<Reading>> V4l2Device::read(std::chrono::milliseconds timeout) {
  const Result<std::optional<Frame>> next = frames_->next(timeout);
  if (!next) return Failed{next.error()};
  const std::optional<Frame>& frame = *next;
  if (!frame) return std::nullopt;
  const MarkerFix fix = tracker_.find(*frame);
  Reading reading;
  reading.stamp_ns = frame->stamp_ns;
  if (fix.found) {
    reading.raw = last_good_raw_ =
        settings_.axis == MarkerAxis::vertical ? fix.centre.y : fix.centre.x;
  } else {
    reading.raw = last_good_raw_;
    reading.quality = msg::SurrogateSample::QUALITY_OUT_OF_RANGE;
  }
  return reading;
}

void V4l2Device::close() noexcept {
  frames_->close();
}

std::string V4l2Device::describe() const {
  return fmt::format("v4l2 {} {}x{} {}",
                     settings_.synthetic ? "synthetic marker" : settings_.device, settings_.width,
                     settings_.height, pixel_format_name(settings_.pixel_format));
}

std::unique_ptr<Device> make_v4l2_device(const CameraSettings& settings) {
  auto frames = settings.synthetic
                    ? make_synthetic_frame_source(synthetic_marker_for(settings), settings.fps)
                    : make_v4l2_frame_source(settings);
  return std::make_unique<V4l2Device>(settings, std::move(frames));
}

}  // namespace tidal::services::spirometry
