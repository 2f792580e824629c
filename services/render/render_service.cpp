#include "services/render/render_service.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "base/clock.hpp"
#include "volume/patient.hpp"

namespace tidal::services::render {

LoadedPatient load_patient(const std::filesystem::path& path) {
  volume::PatientPackage package = volume::read_patient(path);
  return {std::move(package.ct), std::move(package.labels), package.meta.volume_min_ml,
          package.meta.volume_max_ml};
}

Camera fitted_camera(Camera camera, const volume::Geometry& ct) {
  const glm::dvec3 centre = ct.to_xyz(0.5 * glm::dvec3(ct.size - 1));
  const glm::dvec3 extent = glm::dvec3(ct.size) * ct.spacing_mm;
  const double radius = 0.5 * std::max({extent.x, extent.y, extent.z});
  camera.target_mm = centre;
  camera.distance_mm = 1.15 * radius / std::sin(0.5 * glm::radians(camera.fov_y_deg)) + radius;
  return camera;
}

RenderService::RenderService(const RenderOptions& options)
    : options_(options),
      patient_(load_patient(options.patient)),
      renderer_(patient_.ct, patient_.labels, options.look),
      fields_(options.field_topic),
      needles_(options.needle_topic),
      surrogates_(options.surrogate_topic),
      stats_(options.stats_topic) {
  if (options_.fit_camera) options_.camera = fitted_camera(options_.camera, patient_.ct.geometry);
  hud_.volume_min_ml = patient_.volume_min_ml;
  hud_.volume_max_ml = patient_.volume_max_ml;
}

void RenderService::set_window(const CtWindow& window, std::string name) {
  TransferFunction look = renderer_.look();
  look.window = window;
  renderer_.set_look(look);
  options_.window_name = std::move(name);
}

void RenderService::take_field() {
  bus::Sample<msg::MotionField> field = fields_.latest();
  if (!field) return;
  if (field->header.seq == field_seq_ && field.publish_ns() == field_publish_ns_) {
    hud_.field_age_ms = 1e-6 * double(realtime_ns() - field_stamp_ns_);
    return;
  }
  renderer_.upload_field(volume::view_of(*field));  // copied: the borrow ends with this scope
  field_seq_ = field->header.seq;
  field_publish_ns_ = field.publish_ns();
  // When the breathing it shows was sampled; a field without a stamp counts from its publication.
  field_stamp_ns_ = field->header.stamp_ns != 0 ? field->header.stamp_ns : field.publish_ns();
  hud_.have_field = true;
  hud_.extrapolated = (field->flags & msg::MotionField::FLAG_EXTRAPOLATED) != 0;
  hud_.field_age_ms = 1e-6 * double(realtime_ns() - field_stamp_ns_);
  // Without a surrogate topic the curve has a point per field the frames took.
  if (surrogates_.status() != bus::SubscriberStatus::Connected)
    add_breathing(hud_, {1e-9 * double(field_stamp_ns_), field->volume_ml});
}

void RenderService::take_breathing() {
  for (int n = 0; n < 10'000; ++n) {  // every sample since the last frame (at most 100 Hz)
    const bus::Sample<msg::SurrogateSample> sample = surrogates_.next();
    if (!sample) return;
    const std::uint64_t stamp_ns =
        sample->header.stamp_ns != 0 ? sample->header.stamp_ns : sample.publish_ns();
    add_breathing(hud_, {1e-9 * double(stamp_ns), sample->volume_ml});
  }
}

std::optional<NeedlePose> RenderService::take_needle() {
  const bus::Sample<msg::NeedleState> needle = needles_.latest();
  if (!needle) return std::nullopt;
  hud_.have_needle = true;
  hud_.depth_mm = needle->depth_mm;
  hud_.tissue = needle->tissue_label == 0 ? "outside" : label_name(needle->tissue_label);
  hud_.force_n = std::hypot(needle->force_n[0], needle->force_n[1], needle->force_n[2]);
  const glm::dvec3 direction(needle->direction[0], needle->direction[1], needle->direction[2]);
  if (glm::length(direction) < 1e-6) return std::nullopt;
  return NeedlePose{
      .tip_mm = {needle->tip_patient_mm[0], needle->tip_patient_mm[1], needle->tip_patient_mm[2]},
      .direction = glm::normalize(direction)};
}

std::vector<EyeView> RenderService::eyes() const {
  std::vector<EyeView> views;
  for (const Eye eye : eyes_of(options_.stereo))
    views.push_back(
        eye_view(options_.camera, options_.rig, eye, options_.eye_size.x, options_.eye_size.y));
  return views;
}

msg::FrameStats RenderService::frame(GLuint target) {
  const std::uint64_t start_ns = monotonic_ns();
  msg::FrameStats stats;
  stats.header.stamp_ns = realtime_ns();  // when the field was taken
  take_field();
  take_breathing();
  const std::optional<NeedlePose> needle = take_needle();
  const std::vector<EyeView> views = eyes();
  renderer_.render(views, options_.stereo, options_.rays, needle, target);
  const glm::ivec2 size = picture_size();
  if (options_.hud) {
    hud_.window = options_.window_name;
    const volume::Picture hud = draw_hud(hud_);
    // One HUD per eye where the eyes sit side by side or one above the other.
    renderer_.overlay(hud, {8, 8}, target, size);
    if (options_.stereo == StereoMode::side_by_side)
      renderer_.overlay(hud, {8 + options_.eye_size.x, 8}, target, size);
    if (options_.stereo == StereoMode::top_bottom)
      renderer_.overlay(hud, {8, 8 + options_.eye_size.y}, target, size);
  }
  glFinish();
  const std::uint64_t end_ns = monotonic_ns();
  frame_ends_ns_.push_back(end_ns);
  std::erase_if(frame_ends_ns_, [&](std::uint64_t t) { return t + 1'000'000'000u < end_ns; });
  const double window_s = frame_ends_ns_.size() > 1
                              ? 1e-9 * double(frame_ends_ns_.back() - frame_ends_ns_.front())
                              : 0.0;
  hud_.fps = window_s > 0 ? double(frame_ends_ns_.size() - 1) / window_s
                          : 1e9 / double(std::max<std::uint64_t>(end_ns - start_ns, 1));
  stats.header.seq = ++frames_;
  stats.frame_ms = 1e-6 * double(end_ns - start_ns);
  stats.fps = hud_.fps;
  stats.field_seq = field_seq_;
  stats.width = std::uint32_t(size.x);
  stats.height = std::uint32_t(size.y);
  stats.stereo = options_.stereo != StereoMode::mono;
  auto loan = stats_.loan();
  *loan = stats;
  stats_.publish(std::move(loan));
  return stats;
}

}  // namespace tidal::services::render
