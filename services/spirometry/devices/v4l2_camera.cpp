// The v4l2 backend's one operating-system seam: a camera through libv4l2. Built with TIDAL_V4L2;
// without it, backends.cpp says the build lacks it.
#include <fcntl.h>
#include <fmt/format.h>
#include <libv4l2.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

#include "base/clock.hpp"
#include "services/spirometry/devices/v4l2.hpp"

namespace tidal::services::spirometry {

namespace {

std::string fourcc(std::uint32_t code) {
  std::string text;
  for (int i = 0; i < 4; ++i) text.push_back(static_cast<char>((code >> (8 * i)) & 0xff));
  return text;
}

class V4l2FrameSource final : public FrameSource {
 public:
  explicit V4l2FrameSource(const CameraSettings& settings) : settings_(settings) {}
  ~V4l2FrameSource() override { close(); }

  void open() override {
    close();
    const int file = ::open(settings_.device.c_str(), O_RDWR | O_NONBLOCK);
    if (file < 0) {
      throw DeviceError(fmt::format(
          "v4l2 {}: cannot open ({}). Check that the camera is plugged in and the path is "
          "right (`v4l2-ctl --list-devices`), and that this user may open it (usually group "
          "video: `ls -l {}`)",
          settings_.device, std::strerror(errno), settings_.device));
    }
    // Asked before libv4l2 takes the file, which would print its own complaint to stderr.
    try {
      check_capture_device(file);
    } catch (...) {
      ::close(file);
      throw;
    }
    fd_ = v4l2_fd_open(file, 0);
    if (fd_ < 0) {
      ::close(file);
      fail("v4l2_fd_open");
    }
    try {
      configure();
      start();
    } catch (...) {
      close();
      throw;
    }
  }

  Result<std::optional<Frame>> next(std::chrono::milliseconds timeout) override {
    if (dequeued_ >= 0) {  // the frame handed out last time goes back to the driver
      v4l2_buffer buffer = make_buffer(static_cast<std::uint32_t>(dequeued_));
      dequeued_ = -1;
      if (ioctl_retrying(VIDIOC_QBUF, &buffer) < 0) return Failed{failure("VIDIOC_QBUF")};
    }
    pollfd ready{fd_, POLLIN, 0};
    const int polled = ::poll(&ready, 1, static_cast<int>(timeout.count()));
    if (polled < 0 && errno != EINTR) return Failed{failure("poll")};
    if (polled <= 0) return std::nullopt;
    v4l2_buffer buffer = make_buffer(0);
    if (v4l2_ioctl(fd_, VIDIOC_DQBUF, &buffer) < 0) {
      if (errno == EAGAIN || errno == EINTR) return std::nullopt;
      return Failed{failure("VIDIOC_DQBUF")};
    }
    dequeued_ = static_cast<int>(buffer.index);
    // A frame the driver marks broken, or one too short to hold the luma, is dropped: the
    // service sees one stale period, never a half frame.
    if ((buffer.flags & V4L2_BUF_FLAG_ERROR) != 0 || buffer.bytesused < stride_bytes_ * height_)
      return std::nullopt;
    return frame_of(buffer);
  }

  void close() noexcept override {
    if (fd_ < 0) return;
    if (streaming_) {
      v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      v4l2_ioctl(fd_, VIDIOC_STREAMOFF, &type);
    }
    for (const auto& mapped : buffers_) v4l2_munmap(mapped.start, mapped.length);
    buffers_.clear();
    v4l2_close(fd_);
    fd_ = -1;
    streaming_ = false;
    dequeued_ = -1;
  }

 private:
  struct Mapped {
    void* start;
    std::size_t length;
  };

  // A dequeued buffer as a Frame, stamped in CLOCK_REALTIME.
  Frame frame_of(const v4l2_buffer& buffer) const {
    Frame frame;
    frame.width = static_cast<int>(width_);
    frame.height = static_cast<int>(height_);
    frame.format = frame_format_of(settings_.pixel_format);
    frame.stride_bytes = stride_bytes_;
    frame.bytes = {static_cast<const std::uint8_t*>(buffers_[buffer.index].start),
                   buffer.bytesused};
    // The topic carries CLOCK_REALTIME; drivers stamp with CLOCK_MONOTONIC, or with nothing
    // we can use (then the time of dequeueing is the best we know).
    const std::uint64_t captured_ns =
        static_cast<std::uint64_t>(buffer.timestamp.tv_sec) * 1'000'000'000u +
        static_cast<std::uint64_t>(buffer.timestamp.tv_usec) * 1000u;
    const std::uint64_t now_ns = monotonic_ns();
    const bool monotonic =
        (buffer.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
    const std::uint64_t age_ns =
        monotonic && captured_ns != 0 && captured_ns <= now_ns ? now_ns - captured_ns : 0;
    frame.stamp_ns = realtime_ns() - age_ns;
    return frame;
  }

  // "v4l2 DEVICE: CALL failed: errno's text", while errno is the call's.
  std::string failure(std::string_view call) const {
    return fmt::format("v4l2 {}: {} failed: {}", settings_.device, call, std::strerror(errno));
  }
  [[noreturn]] void fail(std::string_view call) const { throw DeviceError(failure(call)); }

  int ioctl_retrying(unsigned long request, void* argument) const {
    int result = 0;
    do {
      result = v4l2_ioctl(fd_, request, argument);
    } while (result < 0 && errno == EINTR);
    return result;
  }
  // For setting up: throws DeviceError.
  void control(unsigned long request, void* argument, std::string_view name) const {
    if (ioctl_retrying(request, argument) < 0) fail(name);
  }

  static v4l2_buffer make_buffer(std::uint32_t index) {
    v4l2_buffer buffer{};
    buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buffer.memory = V4L2_MEMORY_MMAP;
    buffer.index = index;
    return buffer;
  }

  // A file that is not a V4L2 device, or a camera's second node (UVC cameras add a metadata
  // node that cannot capture), fails here with a message saying so.
  void check_capture_device(int file) const {
    v4l2_capability capability{};
    if (::ioctl(file, VIDIOC_QUERYCAP, &capability) < 0)
      throw DeviceError(
          fmt::format("v4l2 {}: is not a V4L2 device ({}); find the camera's node with `v4l2-ctl "
                      "--list-devices`",
                      settings_.device, std::strerror(errno)));
    const std::uint32_t caps = (capability.capabilities & V4L2_CAP_DEVICE_CAPS) != 0
                                   ? capability.device_caps
                                   : capability.capabilities;
    if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0 || (caps & V4L2_CAP_STREAMING) == 0)
      throw DeviceError(fmt::format(
          "v4l2 {}: {} cannot stream video frames (a metadata or output node?); use the "
          "camera's capture node from `v4l2-ctl --list-devices`",
          settings_.device, reinterpret_cast<const char*>(capability.card)));
  }

  void configure() {
    // For MJPEG we ask libv4l2 for planar YUV420: it decodes the camera's JPEG frames itself
    // and we track on the Y plane.
    const std::uint32_t wanted = settings_.pixel_format == PixelFormat::yuyv ? V4L2_PIX_FMT_YUYV
                                 : settings_.pixel_format == PixelFormat::grey
                                     ? V4L2_PIX_FMT_GREY
                                     : V4L2_PIX_FMT_YUV420;
    v4l2_format format{};
    format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    format.fmt.pix.width = static_cast<std::uint32_t>(settings_.width);
    format.fmt.pix.height = static_cast<std::uint32_t>(settings_.height);
    format.fmt.pix.pixelformat = wanted;
    format.fmt.pix.field = V4L2_FIELD_NONE;
    control(VIDIOC_S_FMT, &format, "VIDIOC_S_FMT");
    if (format.fmt.pix.pixelformat != wanted)
      throw DeviceError(fmt::format(
          "v4l2 {}: the camera cannot give pixel_format = \"{}\" (it offers {}); set one it "
          "lists in `v4l2-ctl -d {} --list-formats-ext`",
          settings_.device, pixel_format_name(settings_.pixel_format),
          fourcc(format.fmt.pix.pixelformat), settings_.device));
    if (format.fmt.pix.width != static_cast<std::uint32_t>(settings_.width) ||
        format.fmt.pix.height != static_cast<std::uint32_t>(settings_.height))
      throw DeviceError(fmt::format(
          "v4l2 {}: the camera gives {}x{}, not width = {}, height = {}; set a size it lists in "
          "`v4l2-ctl -d {} --list-formats-ext`",
          settings_.device, format.fmt.pix.width, format.fmt.pix.height, settings_.width,
          settings_.height, settings_.device));
    width_ = format.fmt.pix.width;
    height_ = format.fmt.pix.height;
    stride_bytes_ = format.fmt.pix.bytesperline != 0
                        ? format.fmt.pix.bytesperline
                        : width_ * (settings_.pixel_format == PixelFormat::yuyv ? 2 : 1);

    v4l2_streamparm rate{};
    rate.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    rate.parm.capture.timeperframe.numerator = 1000;
    rate.parm.capture.timeperframe.denominator =
        static_cast<std::uint32_t>(std::lround(settings_.fps * 1000));
    // Some drivers have no frame-rate control; then the camera's own rate is what we get.
    if (v4l2_ioctl(fd_, VIDIOC_S_PARM, &rate) == 0 &&
        rate.parm.capture.timeperframe.numerator != 0) {
      const double fps = static_cast<double>(rate.parm.capture.timeperframe.denominator) /
                         rate.parm.capture.timeperframe.numerator;
      if (std::abs(fps - settings_.fps) > 0.01 * settings_.fps)
        throw DeviceError(fmt::format(
            "v4l2 {}: the camera runs at {:.3g} fps, not fps = {}; set a rate it lists in "
            "`v4l2-ctl -d {} --list-formats-ext`",
            settings_.device, fps, settings_.fps, settings_.device));
    }
  }

  void start() {
    v4l2_requestbuffers request{};
    request.count = 4;
    request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    request.memory = V4L2_MEMORY_MMAP;
    control(VIDIOC_REQBUFS, &request, "VIDIOC_REQBUFS");
    if (request.count == 0)
      throw DeviceError(
          fmt::format("v4l2 {}: the camera gave no capture buffers (is another "
                      "program streaming from it?)",
                      settings_.device));
    for (std::uint32_t index = 0; index < request.count; ++index) {
      v4l2_buffer buffer = make_buffer(index);
      control(VIDIOC_QUERYBUF, &buffer, "VIDIOC_QUERYBUF");
      void* start = v4l2_mmap(nullptr, buffer.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_,
                              buffer.m.offset);
      if (start == MAP_FAILED) fail("mmap");
      buffers_.push_back({start, buffer.length});
    }
    for (std::uint32_t index = 0; index < request.count; ++index) {
      v4l2_buffer buffer = make_buffer(index);
      control(VIDIOC_QBUF, &buffer, "VIDIOC_QBUF");
    }
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    control(VIDIOC_STREAMON, &type, "VIDIOC_STREAMON");
    streaming_ = true;
  }

  CameraSettings settings_;
  int fd_ = -1;
  std::vector<Mapped> buffers_;
  bool streaming_ = false;
  int dequeued_ = -1;  // the buffer handed out by the last next(), queued again on the next
  std::uint32_t width_ = 0;
  std::uint32_t height_ = 0;
  std::size_t stride_bytes_ = 0;
};

}  // namespace

std::unique_ptr<FrameSource> make_v4l2_frame_source(const CameraSettings& settings) {
  return std::make_unique<V4l2FrameSource>(settings);
}

}  // namespace tidal::services::spirometry
