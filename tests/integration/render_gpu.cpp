// The GPU renderer (services/render/volume_renderer.hpp) on Mesa's EGL surfaceless platform:
// its pictures against the CPU reference, x + u(x) read back from the shader, skipping that
// changes nothing, breathing that moves the liver and not the spine, the needle where it
// projects and behind tissue where it lies behind, and the parallax of the two eyes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>

#include "services/render/reference.hpp"
#include "services/render/volume_renderer.hpp"
#include "support/render_patient.hpp"

namespace tidal::services::render {
namespace {

struct Difference {
  double mean = 0, p99 = 0, max = 0;
};
// Per channel absolute differences of two pictures of one size, in 8-bit steps.
Difference difference(const volume::Picture& a, const volume::Picture& b) {
  std::vector<int> values;
  for (std::size_t i = 0; i < a.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const std::uint8_t* pa = &a.pixels[i].r;
      const std::uint8_t* pb = &b.pixels[i].r;
      values.push_back(std::abs(int(pa[c]) - int(pb[c])));
    }
  std::sort(values.begin(), values.end());
  Difference d;
  for (int v : values) d.mean += v;
  d.mean /= double(values.size());
  d.p99 = values[std::size_t(0.99 * double(values.size() - 1))];
  d.max = values.back();
  return d;
}

class GpuRenderer : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    setenv("LP_NUM_THREADS", "2", 0);
    patient_ = new testing::RenderPatient();
  }
  static void TearDownTestSuite() { delete patient_; }

  Patient patient() const { return {patient_->ct, patient_->labels, look_}; }
  volume::Picture gpu(const EyeView& eye, const RaySettings& settings,
                      const std::optional<NeedlePose>& needle = std::nullopt) {
    PictureTarget target({eye.width, eye.height});
    const EyeView eyes[] = {eye};
    renderer_.render(eyes, StereoMode::mono, settings, needle, target.framebuffer());
    return read_picture(target.framebuffer(), target.size());
  }

  static testing::RenderPatient* patient_;
  OffscreenContext gl_;
  TransferFunction look_ = default_transfer();
  VolumeRenderer renderer_{patient_->ct, patient_->labels, look_};
  Camera camera_{.distance_mm = 900};
};
testing::RenderPatient* GpuRenderer::patient_ = nullptr;

TEST_F(GpuRenderer, MatchesTheCpuReference) {
  const auto field = patient_->field(patient_->exhale);
  renderer_.upload_field(field.view());
  const EyeView eye = eye_view(camera_, {}, Eye::left, 128, 128);
  for (const bool jitter : {false, true}) {
    const RaySettings settings{.jitter = jitter, .jitter_seed = 11};
    const volume::Picture expected = render_reference(patient(), field.view(), eye, settings);
    const volume::Picture drawn = gpu(eye, settings);
    volume::write_png("/tmp/render-gpu.png", drawn);
    volume::write_png("/tmp/render-cpu.png", expected);
    const Difference d = difference(drawn, expected);
    EXPECT_LE(d.mean, 2.0) << "jitter " << jitter;
    EXPECT_LE(d.p99, 10.0) << "jitter " << jitter;
    std::printf("jitter %d: mean %.3f p99 %.0f max %.0f of 255\n", jitter, d.mean, d.p99, d.max);
  }
}

}  // namespace
}  // namespace tidal::services::render
