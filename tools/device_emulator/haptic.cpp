#include "tools/device_emulator/haptic.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>

#include "base/thread_team.hpp"
#include "haptic/serial_protocol.hpp"
#include "program/flags.hpp"

namespace tidal::tools::device_emulator {

namespace {

namespace serial = haptic::serial;

glm::dvec3 parse_point(const std::string& text) {
  glm::dvec3 p(0.0);
  if (std::sscanf(text.c_str(), "%lf,%lf,%lf", &p.x, &p.y, &p.z) != 3)
    throw CLI::ValidationError("a point", "is \"" + text + "\": give X,Y,Z in mm, e.g. 0,-10,0");
  return p;
}

}  // namespace

void add_haptic_flags(CLI::App& haptic, HapticOptions& options) {
  namespace program = tidal::program;
  haptic.add_option("--pty", options.pty, "serve on this serial port or pty")->required();
  haptic.add_option("--mass-kg", options.mass_kg, "moving mass per axis")
      ->check(program::number_in(1e-3, 100))
      ->capture_default_str();
  haptic.add_option("--damping", options.damping_n_s_mm, "mechanism damping, N·s/mm")
      ->check(program::number_in(0, 10))
      ->capture_default_str();
  haptic.add_option("--motor-limit-n", options.motor_limit_n, "motor force limit per axis, N")
      ->check(program::number_in(0, 100))
      ->capture_default_str();
  haptic.add_option_function<std::string>(
      "--from", [&options](const std::string& v) { options.from_mm = parse_point(v); },
      "the hand's start X,Y,Z (mm, device frame)");
  haptic.add_option_function<std::string>(
      "--to", [&options](const std::string& v) { options.to_mm = parse_point(v); },
      "where the hand goes X,Y,Z (mm), at --speed, and stays");
  haptic.add_option("--speed", options.speed_mm_s, "the hand's speed, mm/s")
      ->check(program::number_in(0.01, 10'000))
      ->capture_default_str();
  haptic.add_option("--hand-stiffness", options.hand_stiffness_n_mm, "the grip's spring, N/mm")
      ->check(program::number_in(0, 100))
      ->capture_default_str();
}

int run_haptic(const HapticOptions& o, const std::atomic<bool>& stop) {
  const int fd = ::open(o.pty.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    fmt::print(stderr, "tidal-device-emulator: cannot open {}: {}\n", o.pty, std::strerror(errno));
    return 1;
  }
  termios tty{};
  if (::tcgetattr(fd, &tty) == 0) {
    ::cfmakeraw(&tty);
    ::tcsetattr(fd, TCSANOW, &tty);
  }
  (void)set_realtime_priority(70);  // a device's firmware is not delayed by the desktop
  fmt::print("ready\n");
  std::fflush(stdout);

  glm::dvec3 x = o.from_mm, v(0.0), commanded(0.0);  // mm, mm/s, N
  serial::Decoder decoder;
  std::uint32_t seq = 0;
  std::uint64_t force_frames = 0, late_frames = 0;
  std::uint32_t latency_max = 0;
  double energy_max_uj = 0;
  const double travel_s = glm::length(o.to_mm - o.from_mm) / o.speed_mm_s;
  timespec deadline{};
  ::clock_gettime(CLOCK_MONOTONIC, &deadline);
  constexpr int kSubsteps = 10;  // the mechanism integrated at 10 kHz
  const double dt = 1e-3 / kSubsteps;
  while (!stop) {
    deadline.tv_nsec += 1'000'000;
    if (deadline.tv_nsec >= 1'000'000'000) {
      deadline.tv_nsec -= 1'000'000'000;
      ++deadline.tv_sec;
    }
    ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr);
    std::uint8_t bytes[512];
    ssize_t n;
    while ((n = ::read(fd, bytes, sizeof bytes)) > 0)
      decoder.feed(
          std::span<const std::uint8_t>(bytes, std::size_t(n)), [](const serial::StateFrame&) {},
          [&](const serial::ForceFrame& frame) {
            for (int a = 0; a < 3; ++a)
              commanded[a] = (frame.flags & serial::FLAG_FORCE_ENABLE)
                                 ? frame.force_mn[std::size_t(a)] * 1e-3
                                 : 0.0;
            ++force_frames;
            const std::uint32_t latency = seq - frame.answers;  // in state frames: ticks
            latency_max = std::max(latency_max, latency);
            if (latency > 2) ++late_frames;
          });
    const double t = seq * 1e-3;
    const glm::dvec3 target =
        t < travel_s ? o.from_mm + (o.to_mm - o.from_mm) * (t / travel_s) : o.to_mm;
    for (int s = 0; s < kSubsteps; ++s) {
      const glm::dvec3 motor = glm::clamp(commanded, -o.motor_limit_n, o.motor_limit_n);
      const glm::dvec3 hand = o.hand_stiffness_n_mm * (target - x) - o.hand_damping_n_s_mm * v;
      const glm::dvec3 force = motor + hand - o.damping_n_s_mm * v;  // N
      v += force / o.mass_kg * 1000.0 * dt;  // N/kg = m/s² = 1000 mm/s²; semi-implicit Euler
      x += v * dt;
    }
    const double energy_uj = 0.5 * o.mass_kg * glm::dot(v, v) * 1e-6 * 1e6;  // (mm/s)² → µJ
    energy_max_uj = std::max(energy_max_uj, energy_uj);
    serial::StateFrame frame;
    frame.seq = ++seq;
    for (int a = 0; a < 3; ++a)
      frame.position_um[std::size_t(a)] = std::int32_t(std::lround(x[a] * 1000));
    frame.flags = serial::FLAG_MOTORS_ON;
    std::array<std::uint8_t, serial::kMaxFrame> out{};
    const std::size_t length = serial::encode(frame, out);
    if (::write(fd, out.data(), length) < 0 && errno != EAGAIN) break;  // the line is gone
    if (seq % std::uint32_t(o.report_ms) == 0) {
      fmt::print(
          "t_ms={} x_mm={:.4f} y_mm={:.4f} z_mm={:.4f} speed_mm_s={:.4f} energy_uj={:.6f} "
          "force_frames={} latency_max_ticks={} late_frames={} force_y_n={:.4f}\n",
          seq, x.x, x.y, x.z, glm::length(v), energy_max_uj, force_frames, latency_max, late_frames,
          commanded.y);
      std::fflush(stdout);
      energy_max_uj = 0;  // the largest kinetic energy of each report's window
    }
  }
  ::close(fd);
  return 0;
}

}  // namespace tidal::tools::device_emulator
