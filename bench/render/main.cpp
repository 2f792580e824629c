// bench/render: tidal-render's GPU ray caster (services/render/volume_renderer.hpp) on a 128³
// phantom patient with a 128³ field (24 MiB, as tidal-model publishes it): the time of a frame
// at 128², 256², 512² and 640×480 per eye, mono and stereo, bent and straight rays, naive and
// with empty-space skipping, all in one run so that the ratios compare like with like; and the
// upload of one 128³ field through the pixel buffer, with the part of it that finds the blocks
// bent rays skip (docs/performance.md, "Rendering").
// Wall-clock time to glFinish: GL timer queries mean nothing on llvmpipe.
//
//   render_bench [--json] [--quick]      (--quick: 128² only, shorter; set LP_NUM_THREADS)
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "base/percentile.hpp"
#include "motion/phantom.hpp"
#include "services/render/gl.hpp"
#include "services/render/volume_renderer.hpp"

namespace {

using namespace tidal;
using namespace tidal::services::render;
using Clock = std::chrono::steady_clock;

struct Config {
  glm::ivec2 size{0};
  bool stereo = false, bent = false, skipping = false;
};

struct Row {
  Config config;
  std::vector<double> frame_s;  // every timed frame, of every round
  double fps() const { return 1.0 / percentile(frame_s, 0.5); }       // median frame
  double best_fps() const { return 1.0 / percentile(frame_s, 0.0); }  // fastest frame
  double eye_ms() const { return 1e3 * percentile(frame_s, 0.5) / (config.stereo ? 2 : 1); }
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

// One round of a configuration: frames until `seconds` have passed (at least `frames`), after
// one to warm up; each frame's time to glFinish goes into the row.
void measure(VolumeRenderer& renderer, Row& row, double seconds, int frames) {
  const Config& c = row.config;
  const Camera camera{.distance_mm = 900, .azimuth_deg = 20, .elevation_deg = 10};
  std::vector<EyeView> eyes;
  for (const Eye eye :
       c.stereo ? std::vector<Eye>{Eye::left, Eye::right} : std::vector<Eye>{Eye::centre})
    eyes.push_back(eye_view(camera, {}, eye, c.size.x, c.size.y));
  const StereoMode mode = c.stereo ? StereoMode::side_by_side : StereoMode::mono;
  PictureTarget target(picture_size(mode, c.size));
  RaySettings settings{.bent = c.bent, .jitter = true, .skipping = c.skipping};
  renderer.render(eyes, mode, settings, std::nullopt, target.framebuffer());
  glFinish();
  const auto start = Clock::now();
  for (int done = 0; done < frames || Clock::now() - start < std::chrono::duration<double>(seconds);
       ++done) {
    settings.jitter_seed = std::uint32_t(done);
    const auto frame_start = Clock::now();
    renderer.render(eyes, mode, settings, std::nullopt, target.framebuffer());
    glFinish();
    row.frame_s.push_back(std::chrono::duration<double>(Clock::now() - frame_start).count());
  }
}

// Of each upload: finding the blocks bent rays skip for the field (skip_grid.hpp), and how many
// blocks straight and bent rays skip.
struct Skipping {
  double ms = 0;
  std::size_t blocks = 0, straight = 0, bent = 0;
};
Skipping skipping_blocks(const Patient& patient, int repeats) {
  const SkipGrid grid = build_skip_grid(patient.labels, default_transfer());
  const volume::DisplacementView view{patient.grid, patient.field.data()};
  const auto count = [](const std::vector<std::uint8_t>& empty) {
    return std::size_t(std::count(empty.begin(), empty.end(), 1));
  };
  Skipping result{
      .blocks = grid.tissue.size(),
      .straight = count(empty_blocks(grid, patient.ct.geometry, displacement_bricks({})))};
  const auto start = Clock::now();
  for (int i = 0; i < repeats; ++i)
    result.bent = count(empty_blocks(grid, patient.ct.geometry, displacement_bricks(view)));
  result.ms = 1e3 * std::chrono::duration<double>(Clock::now() - start).count() / repeats;
  return result;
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
    const Skipping skipping = skipping_blocks(patient, quick ? 3 : 20);
    std::vector<glm::ivec2> sizes{{128, 128}};
    if (!quick) sizes.insert(sizes.end(), {{256, 256}, {512, 512}, {640, 480}});
    std::vector<Row> rows;
    for (const glm::ivec2 size : sizes)
      for (const bool stereo : {false, true})
        for (const bool bent : {true, false})
          for (const bool skipping : {true, false})
            rows.push_back({{size, stereo, bent, skipping}, {}});
    // Rounds over every configuration, so that a burst of other work on the machine falls on
    // all of them alike rather than on one.
    const int rounds = quick ? 1 : 3;
    for (int round = 0; round < rounds; ++round)
      for (Row& row : rows) measure(renderer, row, quick ? 0.2 : 0.6, 2);
    if (!json) {
      fmt::print("render_bench on {}: 128³ patient, 128³ field (upload {:.1f} ms), {} rounds\n",
                 describe_gl(), field_ms, rounds);
      fmt::print(
          "skipped blocks of 8³: straight rays {}, bent rays {} of {} (found in {:.1f} ms of "
          "the upload)\n",
          skipping.straight, skipping.bent, skipping.blocks, skipping.ms);
      fmt::print("{:>9} {:>5} {:>9} {:>9} {:>8} {:>9} {:>9}\n", "per eye", "eyes", "rays",
                 "skipping", "fps", "best fps", "ms/eye");
    } else {
      fmt::print(stderr,
                 "render_bench: a 128³ field uploads in {:.1f} ms ({:.1f} ms of it for the {} of "
                 "{} blocks bent rays skip; straight rays {})\n",
                 field_ms, skipping.ms, skipping.bent, skipping.blocks, skipping.straight);
    }
    for (const Row& row : rows) {
      const Config& c = row.config;
      if (json)
        fmt::print(
            "{{\"width\":{},\"height\":{},\"stereo\":{},\"bent\":{},\"skipping\":{},"
            "\"fps\":{:.3f},\"best_fps\":{:.3f},\"eye_ms\":{:.3f}}}\n",
            c.size.x, c.size.y, c.stereo, c.bent, c.skipping, row.fps(), row.best_fps(),
            row.eye_ms());
      else
        fmt::print("{:>9} {:>5} {:>9} {:>9} {:>8.2f} {:>9.2f} {:>9.1f}\n",
                   fmt::format("{}x{}", c.size.x, c.size.y), c.stereo ? 2 : 1,
                   c.bent ? "bent" : "straight", c.skipping ? "on" : "off", row.fps(),
                   row.best_fps(), row.eye_ms());
    }
    return 0;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "render_bench: %s\n", error.what());
    return 1;
  }
}
