// The `v4l2` backend: a camera watching a bright marker on the chest (like Varian RPM's
// marker block). Each frame, the brightest blob inside a region of interest is found and its
// intensity-weighted centroid, with sub-pixel accuracy, is the breathing signal.
//
// raw is the centroid's coordinate along `axis`, in pixels of the full image (not of the
// region), so moving the region keeps the calibration. The service turns it into a volume:
// raw * scale + offset = ml (a chest that rises moves the marker up, so with a vertical axis
// the scale is usually negative).
//
// A frame-source seam separates the camera (libv4l2) from tracking, so synthetic frames run the
// same tracking code.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "services/spirometry/device.hpp"

namespace tidal::services::spirometry {

// What the camera sends. MJPEG is decoded by libv4l2: the backend asks libv4l2 for YUV420
// and tracks on its Y plane, so no JPEG code is ours. The synthetic source hands over YUV420
// for MJPEG, i.e. what libv4l2 gives after decoding: libv4l2's decoding itself is exercised
// only with a real camera.
enum class PixelFormat { yuyv, mjpeg, grey };
enum class MarkerAxis { vertical, horizontal };  // which centroid coordinate is the breathing

// In pixels of the full image; width or height 0: the whole image.
struct RegionOfInterest {
  int x = 0;
  int y = 0;
  int width = 0;
  int height = 0;
};

struct CameraSettings {
  std::string device = "/dev/video0";
  int width = 640;  // the size asked of the camera; open() fails if it gives another
  int height = 480;
  PixelFormat pixel_format = PixelFormat::yuyv;
  double fps = 30;  // frames per second asked of the camera; also the rate the service expects
  RegionOfInterest roi;
  int threshold = 200;       // luma (0..255) above which a pixel can be marker
  int min_blob_pixels = 20;  // fewer pixels above threshold: no marker
  MarkerAxis axis = MarkerAxis::vertical;
  // Frames from the built-in synthetic marker (a bright disc breathing along `axis` in the
  // middle of the region) instead of the camera: demos and tests without a camera.
  bool synthetic = false;
};

// "yuyv", "mjpeg", "grey"; nullopt for any other name.
std::optional<PixelFormat> pixel_format_from_name(std::string_view name);
std::string_view pixel_format_name(PixelFormat format);
// What is wrong with settings no camera could satisfy (region outside the image, threshold
// outside 0..254, ...), in words naming the setting; nullopt when none is.
std::optional<std::string> camera_settings_problem(const CameraSettings& settings);

// The layout of the pixels a FrameSource hands over: grey (1 byte a pixel), yuyv (Y U Y V,
// luma in every other byte), yuv420 (planar: the Y plane first, what libv4l2 makes of MJPEG).
enum class FrameFormat { grey, yuyv, yuv420 };

// What a camera set to `format` hands over (MJPEG: YUV420, as libv4l2 decodes it).
FrameFormat frame_format_of(PixelFormat format);

struct Frame {
  int width = 0;
  int height = 0;
  FrameFormat format = FrameFormat::grey;
  std::size_t stride_bytes = 0;         // bytes from one row of luma to the next
  std::span<const std::uint8_t> bytes;  // valid until the source's next next() or close()
  std::uint64_t stamp_ns = 0;           // CLOCK_REALTIME when the frame was captured
};

// Where frames come from: the camera, or the synthetic marker. One thread uses a source.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual void open() = 0;  // Throws DeviceError saying what to check.
  // The next frame, waiting at most `timeout`; nullopt when none came in time; a failure when
  // the camera failed. Never throws.
  virtual Result<std::optional<Frame>> next(std::chrono::milliseconds timeout) = 0;
  virtual void close() noexcept = 0;
};

// The camera through libv4l2: v4l2_open, VIDIOC_S_FMT (YUYV / GREY as asked, YUV420 for MJPEG),
// VIDIOC_S_PARM, mmap buffers, STREAMON, poll + DQBUF. Errors name the device and errno text.
// In a build without TIDAL_V4L2 its open() says the build lacks it.
std::unique_ptr<FrameSource> make_v4l2_frame_source(const CameraSettings& settings);

// A bright anti-aliased disc on a dark noisy background. It rests at (rest_x_px, rest_y_px)
// at full exhale and moves by amplitude_px * (1 - cos(2 pi t / period_s)) / 2 along the axis
// (up for vertical: y decreases), so a breath is a smooth rise and fall.
struct SyntheticMarker {
  int width = 640;
  int height = 480;
  FrameFormat format = FrameFormat::grey;
  MarkerAxis axis = MarkerAxis::vertical;
  double rest_x_px = 320;
  double rest_y_px = 260;
  double amplitude_px = 40;
  double period_s = 4;
  double radius_px = 8;
  int background = 30;     // luma of the background
  int peak = 240;          // luma of the disc
  double noise_sigma = 3;  // standard deviation of the background's noise, in luma
  std::uint64_t seed = 1;
};
// Where the disc's centre is at time t_s (seconds since the source opened).
struct PointPx {
  double x = 0;
  double y = 0;
};
PointPx synthetic_marker_centre(const SyntheticMarker& marker, double t_s);
// Writes the frame at t_s into `pixels` (resized to fit) and returns its luma stride.
std::size_t render_synthetic_frame(const SyntheticMarker& marker, double t_s,
                                   std::uint64_t frame_index, std::vector<std::uint8_t>& pixels);
// Frames of `marker` paced at `fps` in real time from open() on, in `marker.format` (for a
// camera set to MJPEG, use yuv420: what libv4l2 hands over after decoding).
std::unique_ptr<FrameSource> make_synthetic_frame_source(const SyntheticMarker& marker, double fps);

// Where the marker is in one frame.
struct MarkerFix {
  bool found = false;         // a blob of at least min_blob_pixels, not touching the region's edge
  PointPx centre;             // intensity-weighted centroid in full-image pixels (when found)
  int blob_pixels = 0;        // pixels above threshold in the chosen blob (0: none)
  bool touches_edge = false;  // the chosen blob reaches the region's edge: partly outside
};

// Finds the marker: the connected (8-neighbour) component above threshold inside the region
// with the most light above the background (so the region must exclude lamps and reflections
// brighter than the marker: one on the region's edge hides the marker), its centroid weighted by
// luma minus background over the blob and its one-pixel rim (so partly covered edge pixels count,
// for sub-pixel accuracy). Keeps its working memory between frames: no allocation once warmed up.
class MarkerTracker {
 public:
  explicit MarkerTracker(const CameraSettings& settings);
  MarkerFix find(const Frame& frame);

 private:
  RegionOfInterest roi_;
  int threshold_;
  int min_blob_pixels_;
  std::vector<std::int32_t> labels_;  // per region pixel: 0 below threshold, else blob number
  std::vector<std::int32_t> stack_;   // flood fill
};

// A Device over any FrameSource. A frame without a good fix (no blob, too small, touching the
// region's edge) gives a Reading with QUALITY_OUT_OF_RANGE and the last good raw value (0
// before the first): the service flags it and never publishes it as good; the next good fix
// clears the flag. No frame within the timeout: nullopt.
class V4l2Device final : public Device {
 public:
  V4l2Device(CameraSettings settings, std::unique_ptr<FrameSource> frames);
  void open() override;
  Result<std::optional<Reading>> read(std::chrono::milliseconds timeout) override;
  void close() noexcept override;
  std::string describe() const override;  // "v4l2 /dev/video0 640x480 yuyv"
  std::string source() const override { return "v4l2"; }
  Quantity quantity() const override { return Quantity::volume; }
  double rate_hz() const override { return settings_.fps; }

 private:
  CameraSettings settings_;
  std::unique_ptr<FrameSource> frames_;
  MarkerTracker tracker_;
  double last_good_raw_ = 0;
};

// The device the settings describe: the synthetic marker when `synthetic` is set, else the
// camera.
std::unique_ptr<Device> make_v4l2_device(const CameraSettings& settings);

}  // namespace tidal::services::spirometry
