#include "services/haptics/devices/serial.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "base/clock.hpp"

namespace tidal::services::haptics {

namespace {

speed_t baud_constant(int baud) {
  switch (baud) {
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 921600:
      return B921600;
    case 1000000:
      return B1000000;
    case 2000000:
      return B2000000;
    default:
      return B115200;  // USB CDC ignores the rate
  }
}

}  // namespace

void SerialDevice::open() {
  close();
  fd_ = ::open(settings_.port.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0)
    throw DeviceError(fmt::format("{}: cannot open: {}; is the device plugged in?", describe(),
                                  std::strerror(errno)));
  termios tty{};
  if (::tcgetattr(fd_, &tty) == 0) {
    ::cfmakeraw(&tty);
    ::cfsetispeed(&tty, baud_constant(settings_.baud));
    ::cfsetospeed(&tty, baud_constant(settings_.baud));
    tty.c_cflag |= CLOCAL | CREAD;
    ::tcsetattr(fd_, TCSANOW, &tty);
  }
  decoder_ = {};
  last_frame_ns_ = monotonic_ns();
}

void SerialDevice::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

Result<std::optional<DeviceReading>> SerialDevice::read() {
  if (fd_ < 0) return Failed{describe() + ": not open"};
  std::optional<DeviceReading> newest;
  std::uint8_t bytes[512];
  while (true) {
    const ssize_t n = ::read(fd_, bytes, sizeof bytes);
    if (n > 0) {
      decoder_.feed(
          std::span<const std::uint8_t>(bytes, std::size_t(n)),
          [&](const haptic::serial::StateFrame& frame) {
            DeviceReading reading;
            for (int axis = 0; axis < 3; ++axis)
              reading.position_mm[axis] = frame.position_um[std::size_t(axis)] * 1e-3;
            reading.buttons = frame.buttons;
            reading.seq = frame.seq;
            reading.motor_fault = (frame.flags & haptic::serial::FLAG_MOTOR_FAULT) != 0;
            newest = reading;
          },
          [](const haptic::serial::ForceFrame&) {});  // a device never sends these
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) break;
    // 0 or EIO: the other end of the line is gone (unplugged, a pty's peer closed).
    return Failed{fmt::format("{}: the device is gone ({}); reconnecting", describe(),
                              n == 0 ? "end of file" : std::strerror(errno))};
  }
  const std::uint64_t now = monotonic_ns();
  if (newest) {
    last_frame_ns_ = now;
  } else if (now - last_frame_ns_ > std::uint64_t(settings_.timeout_ms) * 1'000'000u) {
    return Failed{fmt::format("{}: no state frame for {} ms; reconnecting", describe(),
                              settings_.timeout_ms)};
  }
  return newest;
}

Status SerialDevice::command_force(const glm::dvec3& force_n, std::uint64_t answers) {
  if (fd_ < 0) return Failed{describe() + ": not open"};
  haptic::serial::ForceFrame frame;
  frame.seq = ++sent_;
  frame.answers = std::uint32_t(answers);
  for (int axis = 0; axis < 3; ++axis)
    frame.force_mn[std::size_t(axis)] = haptic::serial::millinewtons(force_n[axis]);
  frame.flags = haptic::serial::FLAG_FORCE_ENABLE;
  std::array<std::uint8_t, haptic::serial::kMaxFrame> out{};
  const std::size_t n = haptic::serial::encode(frame, out);
  if (::write(fd_, out.data(), n) < 0 && errno != EAGAIN)
    return Failed{fmt::format("{}: cannot write: {}", describe(), std::strerror(errno))};
  return {};
}

}  // namespace tidal::services::haptics
