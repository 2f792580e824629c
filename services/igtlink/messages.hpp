// Tidal's topics as OpenIGTLink messages (header version 1), packed by libopenigtlink:
//
//   MessagePacker packer;
//   if (const auto matrix = needle_to_reference(needle))
//     send(packer.transform("NeedleToReference", *matrix, needle.header.stamp_ns));
//
// Coordinates: Tidal's patient frame is LPS (ARCHITECTURE §4); 3D Slicer's world is RAS, and
// an OpenIGTLink TRANSFORM to Slicer is in RAS mm. So x and y change sign on the way out.
// The needle frame is the one Slicer's CreateModels "Needle" model is drawn in: the tip at the
// origin, the shaft along -z, so +z points from hub to tip.
// A MessagePacker belongs to one thread; what it returns is valid until its next call.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>

#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>

#include "msg/needle_state.hpp"
#include "msg/surrogate_sample.hpp"

namespace tidal::services::igtlink {

// A rigid transform, row-major [row][column] as igtl::Matrix4x4: rotation and translation (mm).
using Matrix = std::array<std::array<float, 4>, 4>;

// NeedleToReference in RAS: rotation columns x, y, z with z the needle's direction, and the
// translation the tip where it is seen (tip_patient_mm). Nothing when the tip or the direction
// is not finite or the direction is zero (nothing is better than a wrong needle in Slicer).
std::optional<Matrix> needle_to_reference(const msg::NeedleState& needle);

// OpenIGTLink's 32.32 fixed-point time (seconds since the epoch, fraction of 2^-32 s), rounded
// to the nearest, so that nanoseconds come back exactly (libopenigtlink's own conversion is off
// by up to 11 ns).
struct Timestamp {
  std::uint32_t seconds = 0;
  std::uint32_t fraction = 0;
};
Timestamp timestamp_of(std::uint64_t stamp_ns);
std::uint64_t nanoseconds_of(Timestamp stamp);

// "inhale", "exhale" or "pause" (|flow| below pause_flow_ml_s, or not finite).
const char* breathing_phase(double flow_ml_s, double pause_flow_ml_s);

// The BreathingState text, key=value pairs separated by spaces:
// "volume_ml=512.5 flow_ml_s=-120.0 phase=exhale quality=good seq=42", quality "good" or the
// QUALITY_* flags set, joined by '+' (stale, out-of-range, device-error, drift-corrected).
// Writes into `text`, reusing its capacity.
void breathing_text(const msg::SurrogateSample& sample, double pause_flow_ml_s, std::string& text);

class MessagePacker {
 public:
  MessagePacker();
  // Whole messages, header and body, CRC set.
  std::span<const std::byte> transform(const std::string& device, const Matrix& matrix,
                                       std::uint64_t stamp_ns);
  std::span<const std::byte> string(const std::string& device, const std::string& text,
                                    std::uint64_t stamp_ns);

 private:
  igtl::TransformMessage::Pointer transform_;
  igtl::StringMessage::Pointer string_;
};

}  // namespace tidal::services::igtlink
