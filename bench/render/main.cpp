// bench/render: tidal-render's GPU ray caster (services/render/volume_renderer.hpp) on a 128³
// phantom patient with a 128³ field (24 MiB, as tidal-model publishes it): the time of a frame
// at 128², 256², 512² and 640×480 per eye, mono and stereo, bent and straight rays, naive and
// with empty-space skipping, all in one run so that the ratios compare like with like; and the
// upload of one 128³ field through the pixel buffer (docs/performance.md, "Rendering").
// Wall-clock time to glFinish: GL timer queries mean nothing on llvmpipe.
//
//   render_bench [--json] [--quick]      (--quick: 128² only, shorter; set LP_NUM_THREADS)
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "motion/phantom.hpp"
#include "services/render/gl.hpp"
#include "services/render/volume_renderer.hpp"

namespace {

using namespace tidal;
using namespace tidal::services::render;
using Clock = std::chrono::steady_clock;

struct Row {
  int width = 0, height = 0;
  bool stereo = false, bent = false, skipping = false;
  double fps = 0;     // frames per second: each eye is shown at this rate
  double eye_ms = 0;  // a frame's time divided by its eyes
};

struct Patient {
  volume::Image ct;
  volume::Labels labels;
  std::vector<float> field;  // exhale, 3 floats a voxel
  volume::Geometry grid;
};

Patient make_patient(int n) {
  volume::Geometry g;
  g.size = glm::ivec3(n);
  g.spacing_mm = glm::dvec3(352.0 / n);
  g.origin_mm = glm::dvec3(-0.5 * (n - 1) * g.spacing_mm.x);
  const motion::Patient patient = motion::Patient::from_seed(1);
  const motion::Phantom phantom(patient, g, {patient.breathing.tidal_volume_ml, 0});
  motion::Phantom::Frame frame = phantom.frame(phantom.reference());
  Patient out{std::move(frame.ct), std::move(frame.labels), {}, g};
  for (const glm::vec3& u : phantom.field({0, 0}).voxels)
    out.field.insert(out.field.end(), {u.x, u.y, u.z});
  return out;
}

// Frames until `seconds` have passed (at least `frames`), after one to warm up.
Row measure(VolumeRenderer& renderer, glm::ivec2 size, bool stereo, bool bent, bool skipping,
            double seconds, int frames) {
  const Camera camera{.distance_mm = 900, .azimuth_deg = 20, .elevation_deg = 10};
  std::vector<EyeView> eyes;
  for (const Eye eye :
       stereo ? std::vector<Eye>{Eye::left, Eye::right} : std::vector<Eye>{Eye::centre})
    eyes.push_back(eye_view(camera, {}, eye, size.x, size.y));
  const StereoMode mode = stereo ? StereoMode::side_by_side : StereoMode::mono;
  PictureTarget target(picture_size(mode, size));
  RaySettings settings{.bent = bent, .jitter = true, .skipping = skipping};
  renderer.render(eyes, mode, settings, std::nullopt, target.framebuffer());
  glFinish();
  const auto start = Clock::now();
  int done = 0;
  double elapsed = 0;
  while (done < frames || elapsed < seconds) {
    settings.jitter_seed = std::uint32_t(done);
    renderer.render(eyes, mode, settings, std::nullopt, target.framebuffer());
    glFinish();
    ++done;
    elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  }
  const double frame_s = elapsed / done;
  return {
      size.x, size.y, stereo, bent, skipping, 1.0 / frame_s, 1e3 * frame_s / double(eyes.size())};
}

double upload_ms(VolumeRenderer& renderer, const Patient& patient, int repeats) {
  const volume::DisplacementView view{patient.grid, patient.field.data()};
  renderer.upload_field(view);
  glFinish();
  const auto start = Clock::now();
  for (int i = 0; i < repeats; ++i) renderer.upload_field(view);
  glFinish();
  return 1e3 * std::chrono::duration<double>(Clock::now() - start).count() / repeats;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false, quick = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0)
      json = true;
    else if (std::strcmp(argv[i], "--quick") == 0)
      quick = true;
    else {
      std::fprintf(stderr, "usage: render_bench [--json] [--quick]\n");
      return 2;
    }
  }
  try {
    OffscreenContext gl;
    require_gl_45("render_bench needs Mesa's llvmpipe or a GPU driver with OpenGL 4.5");
    const Patient patient = make_patient(128);
    VolumeRenderer renderer(patient.ct, patient.labels, default_transfer());
    const double field_ms = upload_ms(renderer, patient, quick ? 3 : 20);
    std::vector<glm::ivec2> sizes{{128, 128}};
    if (!quick) sizes.insert(sizes.end(), {{256, 256}, {512, 512}, {640, 480}});
    if (!json) {
      fmt::print("render_bench on {}: 128³ patient, 128³ field (upload {:.1f} ms)\n", describe_gl(),
                 field_ms);
      fmt::print("{:>9} {:>6} {:>8} {:>8} {:>8} {:>9}\n", "per eye", "eyes", "rays", "skipping",
                 "fps", "ms/eye");
    }
    for (const glm::ivec2 size : sizes)
      for (const bool stereo : {false, true})
        for (const bool bent : {true, false})
          for (const bool skipping : {true, false}) {
            const Row row =
                measure(renderer, size, stereo, bent, skipping, quick ? 0.2 : 1.5, quick ? 2 : 4);
            if (json)
              fmt::print(
                  "{{\"width\":{},\"height\":{},\"stereo\":{},\"bent\":{},\"skipping\":{},\"fps\":{"
                  ":.3f},\"eye_ms\":{:.3f}}}\n",
                  row.width, row.height, row.stereo, row.bent, row.skipping, row.fps, row.eye_ms);
            else
              fmt::print("{:>9} {:>6} {:>8} {:>8} {:>8.2f} {:>9.1f}\n",
                         fmt::format("{}x{}", row.width, row.height), row.stereo ? 2 : 1,
                         row.bent ? "bent" : "straight", row.skipping ? "on" : "off", row.fps,
                         row.eye_ms);
            std::fflush(stdout);
          }
    if (json) fmt::print(stderr, "render_bench: a 128³ field uploads in {:.1f} ms\n", field_ms);
    return 0;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "render_bench: %s\n", error.what());
    return 1;
  }
}
