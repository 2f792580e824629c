// The render service (ARCHITECTURE §2): each frame borrows the newest /model/field and uploads
// it (then lets it go), reads the newest /haptics/needle, casts both eyes' bent rays, lays the
// HUD over them and publishes /render/stats with the field's seq, so that what is seen can be
// matched with what the haptics felt.
//
//   OffscreenContext gl;                       // or a Window (window.hpp)
//   RenderService service(options);            // loads the patient, builds the programs
//   PictureTarget target(service.picture_size());
//   const msg::FrameStats stats = service.frame(target.framebuffer());
//
// Construction throws tidal::Error (IoError for the patient, GlError, bus::Error); frame()
// does not throw. A service and its GL context belong to one thread.
#pragma once

#include <cstdint>
#include <filesystem>
#include <glm/glm.hpp>
#include <optional>
#include <string>
#include <vector>

#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/frame_stats.hpp"
#include "msg/motion_field.hpp"
#include "msg/needle_state.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/render/camera.hpp"
#include "services/render/hud.hpp"
#include "services/render/rays.hpp"
#include "services/render/stereo.hpp"
#include "services/render/transfer.hpp"
#include "services/render/volume_renderer.hpp"
#include "volume/volume.hpp"

namespace tidal::services::render {

struct RenderOptions {
  std::filesystem::path patient;  // the patient package (.vdb)
  glm::ivec2 eye_size{640, 480};  // pixels of each eye
  StereoMode stereo = StereoMode::mono;
  StereoRig rig;
  Camera camera;           // target and distance: 0 distance fits the CT
  bool fit_camera = true;  // aim at the CT's centre from a distance that shows all of it
  RaySettings rays;
  TransferFunction look = default_transfer();
  std::string window_name = "abdomen";  // for the HUD
  bool hud = true;
  std::string field_topic = "/model/field";
  std::string needle_topic = "/haptics/needle";
  std::string surrogate_topic = "/breathing/surrogate";  // the HUD's breathing curve
  std::string stats_topic = "/render/stats";
};

// Loads the CT and labels of a patient package for the renderer (IoError says why not).
struct LoadedPatient {
  volume::Image ct;
  volume::Labels labels;
  double volume_min_ml = 0, volume_max_ml = 0;
};
LoadedPatient load_patient(const std::filesystem::path& path);

class RenderService {
 public:
  explicit RenderService(const RenderOptions& options);

  // Renders one frame into `target` (a framebuffer of picture_size(); 0 with a window) and
  // publishes its stats. Waits for the GPU to finish, so frame_ms is the frame's whole time.
  msg::FrameStats frame(GLuint target);
  glm::ivec2 picture_size() const {
    return render::picture_size(options_.stereo, options_.eye_size);
  }

  // What the window's mouse and keys change.
  Camera& camera() { return options_.camera; }
  void set_eye_size(glm::ivec2 size) { options_.eye_size = size; }
  void set_window(const CtWindow& window, std::string name);
  const CtWindow& window() const { return renderer_.look().window; }
  const RenderOptions& options() const { return options_; }
  std::uint64_t frames() const { return frames_; }
  // The newest field's seq (0: none yet).
  std::uint64_t field_seq() const { return field_seq_; }

 private:
  void take_field();
  void take_breathing();
  std::optional<NeedlePose> take_needle();
  std::vector<EyeView> eyes() const;

  RenderOptions options_;
  LoadedPatient patient_;
  VolumeRenderer renderer_;
  bus::Subscriber<msg::MotionField> fields_;
  bus::Subscriber<msg::NeedleState> needles_;
  bus::Subscriber<msg::SurrogateSample> surrogates_;
  bus::Publisher<msg::FrameStats> stats_;
  std::uint64_t field_seq_ = 0, field_publish_ns_ = 0, field_stamp_ns_ = 0;
  HudState hud_;
  std::uint64_t frames_ = 0;
  std::vector<std::uint64_t> frame_ends_ns_;  // of the last second, for fps
};

// The camera that shows all of a CT from `camera`'s direction.
Camera fitted_camera(Camera camera, const volume::Geometry& ct);

}  // namespace tidal::services::render
