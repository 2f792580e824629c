// The GLSL 4.50 sources of the renderer. Every formula mirrors rays.cpp, transfer.cpp and
// volume/displaced.hpp, which the CPU reference uses.
#pragma once

namespace tidal::services::render::shaders {

extern const char* const kFullScreenVertex;  // a triangle over the viewport, no attributes
extern const char* const kRayCastFragment;   // one eye's bent rays
extern const char* const kComposeFragment;   // the eyes into the stereo mode's picture
extern const char* const kOverlayFragment;   // the HUD texture over the picture
extern const char* const kNeedleVertex;
extern const char* const kNeedleFragment;
extern const char* const kProbeCompute;  // x + u(x) at given points, for the probe test

}  // namespace tidal::services::render::shaders
