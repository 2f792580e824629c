// The surrogate signal at one moment, shared by the motion model, the phantom and the services.
#pragma once

namespace tidal::motion {

// A breathing state: spirometer volume v [ml] and flow v' [ml/s] (positive: inhaling).
struct BreathingState {
  double volume_ml = 0;
  double flow_ml_s = 0;
  bool operator==(const BreathingState&) const = default;
};

}  // namespace tidal::motion
