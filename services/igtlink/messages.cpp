#include "services/igtlink/messages.hpp"

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <iterator>
#include <utility>

namespace tidal::services::igtlink {

namespace {

constexpr std::uint64_t kNanosecondsPerSecond = 1'000'000'000;

bool finite(const std::array<double, 3>& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

static_assert(sizeof(Matrix) == sizeof(igtl::Matrix4x4), "Matrix is copied as igtl::Matrix4x4");

std::span<const std::byte> packed(igtl::MessageBase& message) {
  message.Pack();
  return {static_cast<const std::byte*>(message.GetPackPointer()),
          std::size_t(message.GetPackSize())};
}

void set_header(igtl::MessageBase& message, const std::string& device, std::uint64_t stamp_ns) {
  message.SetDeviceName(device.c_str());
  const Timestamp stamp = timestamp_of(stamp_ns);
  message.SetTimeStamp(stamp.seconds, stamp.fraction);
}

}  // namespace

std::optional<Matrix> needle_to_reference(const msg::NeedleState& needle) {
  if (!finite(needle.tip_patient_mm) || !finite(needle.direction)) return std::nullopt;
  // LPS to RAS: x and y change sign.
  const std::array<double, 3> tip{-needle.tip_patient_mm[0], -needle.tip_patient_mm[1],
                                  needle.tip_patient_mm[2]};
  std::array<double, 3> n{-needle.direction[0], -needle.direction[1], needle.direction[2]};
  const double length = std::hypot(n[0], n[1], n[2]);
  if (!(length > 1e-9) || !std::isfinite(length)) return std::nullopt;
  for (double& c : n) c /= length;
  // The smallest rotation that takes +z onto n (Rodrigues about z × n); the needle is round,
  // so its roll is free. Straight down -z it is a half turn about x.
  double r[3][3];
  if (n[2] > -1 + 1e-12) {
    const double k = 1 / (1 + n[2]);
    r[0][0] = 1 - k * n[0] * n[0], r[0][1] = -k * n[0] * n[1], r[0][2] = n[0];
    r[1][0] = -k * n[0] * n[1], r[1][1] = 1 - k * n[1] * n[1], r[1][2] = n[1];
    r[2][0] = -n[0], r[2][1] = -n[1], r[2][2] = n[2];
  } else {
    r[0][0] = 1, r[0][1] = 0, r[0][2] = 0;
    r[1][0] = 0, r[1][1] = -1, r[1][2] = 0;
    r[2][0] = 0, r[2][1] = 0, r[2][2] = -1;
  }
  Matrix m{};
  for (int row = 0; row < 3; ++row) {
    for (int column = 0; column < 3; ++column) m[row][column] = float(r[row][column]);
    m[row][3] = float(tip[row]);
  }
  m[3][3] = 1;
  return m;
}

Timestamp timestamp_of(std::uint64_t stamp_ns) {
  const std::uint64_t nanoseconds = stamp_ns % kNanosecondsPerSecond;
  return {std::uint32_t(stamp_ns / kNanosecondsPerSecond),
          std::uint32_t(((nanoseconds << 32) + kNanosecondsPerSecond / 2) / kNanosecondsPerSecond)};
}

std::uint64_t nanoseconds_of(Timestamp stamp) {
  return std::uint64_t(stamp.seconds) * kNanosecondsPerSecond +
         ((std::uint64_t(stamp.fraction) * kNanosecondsPerSecond + (1ull << 31)) >> 32);
}

const char* breathing_phase(double flow_ml_s, double pause_flow_ml_s) {
  if (!(std::fabs(flow_ml_s) >= pause_flow_ml_s)) return "pause";  // NaN too
  return flow_ml_s > 0 ? "inhale" : "exhale";
}

void breathing_text(const msg::SurrogateSample& sample, double pause_flow_ml_s, std::string& text) {
  using S = msg::SurrogateSample;
  text.clear();
  auto out = std::back_inserter(text);
  fmt::format_to(out, "volume_ml={:.1f} flow_ml_s={:.1f} phase={} quality=", sample.volume_ml,
                 sample.flow_ml_s, breathing_phase(sample.flow_ml_s, pause_flow_ml_s));
  if (sample.quality == 0) fmt::format_to(out, "good");
  const char* separator = "";
  for (const auto& [flag, name] :
       {std::pair{S::QUALITY_STALE, "stale"}, std::pair{S::QUALITY_OUT_OF_RANGE, "out-of-range"},
        std::pair{S::QUALITY_DEVICE_ERROR, "device-error"},
        std::pair{S::QUALITY_DRIFT_CORRECTED, "drift-corrected"}})
    if (sample.quality & flag) fmt::format_to(out, "{}{}", std::exchange(separator, "+"), name);
  fmt::format_to(out, " seq={}", sample.header.seq);
}

MessagePacker::MessagePacker()
    : transform_(igtl::TransformMessage::New()), string_(igtl::StringMessage::New()) {}

std::span<const std::byte> MessagePacker::transform(const std::string& device, const Matrix& matrix,
                                                    std::uint64_t stamp_ns) {
  set_header(*transform_, device, stamp_ns);
  igtl::Matrix4x4 m;
  std::memcpy(m, matrix.data(), sizeof m);
  transform_->SetMatrix(m);
  return packed(*transform_);
}

std::span<const std::byte> MessagePacker::string(const std::string& device, const std::string& text,
                                                 std::uint64_t stamp_ns) {
  set_header(*string_, device, stamp_ns);
  string_->SetEncoding(3);  // US-ASCII (IANA MIBenum 3): the text is ours, always ASCII
  string_->SetString(text.c_str());
  return packed(*string_);
}

}  // namespace tidal::services::igtlink
