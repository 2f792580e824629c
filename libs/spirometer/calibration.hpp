// What a breathing device's number means: a volume or a flow, and how its own units map to
// ml (or ml/s). Shared by tidal-spirometry and tidal-device-emulator.
#pragma once

namespace tidal::spirometer {

// What a device's calibrated value is: a volume, or a flow the service integrates.
enum class Quantity { volume, flow };

// raw · scale + offset: device units to ml (a volume) or ml/s (a flow).
struct Calibration {
  double scale = 1.0;
  double offset = 0.0;
  double apply(double raw) const { return raw * scale + offset; }
};

}  // namespace tidal::spirometer
