// The GPU renderer (services/render/volume_renderer.hpp) on Mesa's EGL surfaceless platform:
// its pictures against the CPU reference, x + u(x) read back from the shader, skipping that
// changes nothing, breathing that moves the liver and not the spine, the needle where it
// projects and behind tissue where it lies behind, and the parallax of the two eyes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <glm/gtc/type_ptr.hpp>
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
    const Difference d = difference(drawn, expected);
    EXPECT_LE(d.mean, 2.0) << "jitter " << jitter;
    EXPECT_LE(d.p99, 10.0) << "jitter " << jitter;
    std::printf("jitter %d: mean %.3f p99 %.0f max %.0f of 255\n", jitter, d.mean, d.p99, d.max);
  }
}

TEST_F(GpuRenderer, ReadsBackTheCpuHeadersDisplacedPointsToAThousandthOfAVoxel) {
  const auto field = patient_->field(patient_->exhale);
  renderer_.upload_field(field.view());
  std::mt19937 random(3);
  const volume::Geometry& g = patient_->ct.geometry;
  std::vector<glm::dvec3> points;
  for (int n = 0; n < 4000; ++n) {
    glm::dvec3 ijk;
    for (int axis = 0; axis < 3; ++axis)
      ijk[axis] = std::uniform_real_distribution<double>(-0.5, g.size[axis] - 0.5)(random);
    points.push_back(g.to_xyz(ijk));
  }
  const std::vector<glm::dvec3> gpu = renderer_.probe(points);
  double worst_voxels = 0, largest_u = 0;
  for (std::size_t n = 0; n < points.size(); ++n) {
    const glm::dvec3 cpu = volume::displaced(field.view(), points[n]);
    worst_voxels = std::max(worst_voxels, glm::length((gpu[n] - cpu) / g.spacing_mm));
    largest_u = std::max(largest_u, glm::length(cpu - points[n]));
  }
  std::printf("probe: worst %.2g voxel over %zu points, |u| up to %.1f mm\n", worst_voxels,
              points.size(), largest_u);
  EXPECT_GT(largest_u, 10.0);  // the exhale field moves the liver by centimetres
  EXPECT_LE(worst_voxels, 1e-3);
}

TEST_F(GpuRenderer, SkippingEmptySpaceChangesNoPixel) {
  // The whole look, and the liver alone: most blocks empty, the liver moving by centimetres
  // into blocks that are empty in the reference (only the field's range over them keeps them),
  // seen from the front and from the side (the craniocaudal motion in profile).
  TransferFunction liver;
  liver.set("liver", look_.at(*label_named("liver")));
  double largest_u = 0;
  for (const double azimuth : {30.0, 90.0}) {
    const EyeView eye =
        eye_view({.distance_mm = 900, .azimuth_deg = azimuth}, {}, Eye::centre, 128, 96);
    for (const TransferFunction& look : {look_, liver}) {
      renderer_.set_look(look);
      for (const auto state :
           {patient_->inhale, patient_->exhale, motion::BreathingState{300, 250}}) {
        const auto field = patient_->field(state);
        for (std::size_t v = 0; v < field.values.size(); v += 3)
          largest_u = std::max(largest_u, double(glm::length(glm::make_vec3(&field.values[v]))));
        renderer_.upload_field(field.view());
        const volume::Picture naive = gpu(eye, {.skipping = false});
        const volume::Picture skipped = gpu(eye, {.skipping = true});
        EXPECT_LE(difference(naive, skipped).max, 1.0) << "azimuth " << azimuth;
      }
    }
  }
  EXPECT_GT(largest_u, 20.0);
  renderer_.set_look(look_);
}

// Per pixel, the largest channel difference of two pictures.
double pixel_difference(const volume::Picture& a, const volume::Picture& b, int x, int y) {
  const volume::Rgb p = a.at(x, y), q = b.at(x, y);
  return std::max({std::abs(p.r - q.r), std::abs(p.g - q.g), std::abs(p.b - q.b)});
}

TEST_F(GpuRenderer, BreathingMovesTheDiaphragmAndLiverAndNotTheSpine) {
  // From behind (the patient's back and spine first), where the phantom's back stays still.
  const EyeView eye = eye_view({.distance_mm = 900, .azimuth_deg = 180}, {}, Eye::centre, 128, 128);
  const auto inhale = patient_->field(patient_->inhale);
  const auto exhale = patient_->field(patient_->exhale);
  renderer_.upload_field(inhale.view());
  const volume::Picture at_inhale = gpu(eye, {});
  renderer_.upload_field(exhale.view());
  const volume::Picture at_exhale = gpu(eye, {});
  const motion::Anatomy& anatomy = patient_->patient.anatomy;
  double spine = 0, liver = 0;
  for (double z = -140; z <= 100; z += 5) {  // the vertebrae's spinous processes, top to bottom
    const glm::dvec3 p = eye.project({0, anatomy.spine_y_mm + 50, z});
    spine = std::max(spine, pixel_difference(at_inhale, at_exhale, int(std::lround(p.x)),
                                             int(std::lround(p.y))));
  }
  for (double x = -100; x <= -30; x += 5)  // the right dome and the liver under it
    for (double dz = -30; dz <= 10; dz += 5) {
      const glm::dvec3 p = eye.project({x, 0, anatomy.dome_right_z_mm + dz});
      liver = std::max(liver, pixel_difference(at_inhale, at_exhale, int(std::lround(p.x)),
                                               int(std::lround(p.y))));
    }
  std::printf("inhale vs exhale: spine up to %.0f, diaphragm and liver up to %.0f of 255\n", spine,
              liver);
  EXPECT_LE(spine, 2.0);
  EXPECT_GE(liver, 40.0);
}

// Whether a pixel shows the needle's bluish metal rather than the reddish patient or black.
bool metal(const volume::Rgb& p) {
  return p.b > p.r + 5 && p.g > 60;
}

TEST_F(GpuRenderer, DrawsTheNeedleAtItsProjectedPixelAndHidesItBehindTissue) {
  const EyeView eye = eye_view(camera_, {}, Eye::centre, 128, 128);
  // In front of the abdomen (the skin is at y ≈ -118), pointing in and down.
  const NeedlePose front{.tip_mm = {-60, -135, -60},
                         .direction = glm::normalize(glm::dvec3(0, 0.5, -1))};
  const volume::Picture with = gpu(eye, {}, front);
  const volume::Picture without = gpu(eye, {});
  const glm::dvec3 tip = eye.project(front.tip_mm - front.direction * 4.0);
  const int x = int(std::lround(tip.x)), y = int(std::lround(tip.y));
  EXPECT_TRUE(metal(with.at(x, y))) << int(with.at(x, y).r) << " " << int(with.at(x, y).b);
  EXPECT_FALSE(metal(without.at(x, y)));
  // The same needle behind the patient's back: the body in front hides it.
  NeedlePose behind = front;
  behind.tip_mm.y = 180;
  const volume::Picture hidden = gpu(eye, {}, behind);
  const glm::dvec3 back = eye.project(behind.tip_mm - behind.direction * 4.0);
  const int bx = int(std::lround(back.x)), by = int(std::lround(back.y));
  EXPECT_LE(pixel_difference(hidden, without, bx, by), 3.0);
  // With the front half cut away the needle inside shows again.
  RaySettings cut;
  cut.cut = {.enabled = true, .point_mm = {0, 250, 0}, .normal = {0, -1, 0}};
  EXPECT_TRUE(metal(gpu(eye, cut, behind).at(bx, by)));
}

// The column of the needle's metal in row y of a picture (mean x of its pixels), -1 if none.
double needle_column(const volume::Picture& picture, int y) {
  double sum = 0;
  int count = 0;
  for (int x = 0; x < picture.width; ++x)
    if (metal(picture.at(x, y))) sum += x, ++count;
  return count > 0 ? sum / count : -1;
}

TEST_F(GpuRenderer, EyesShowParallaxOfTheExpectedSignAroundTheConvergencePlane) {
  TransferFunction clear;  // nothing but the needle
  renderer_.set_look(clear);
  const StereoRig rig{.eye_separation_mm = 64, .convergence_mm = 900};  // the plane y = 0
  const EyeView left = eye_view(camera_, rig, Eye::left, 128, 128);
  const EyeView right = eye_view(camera_, rig, Eye::right, 128, 128);
  const auto parallax = [&](double y_mm) {
    const NeedlePose needle{.tip_mm = {20, y_mm, -40}, .direction = {0, 0, -1}, .radius_mm = 2};
    const int row = int(std::lround(left.project({20, y_mm, -20}).y));
    return needle_column(gpu(right, {}, needle), row) - needle_column(gpu(left, {}, needle), row);
  };
  const double before = parallax(-400), on = parallax(0), behind = parallax(400);
  std::printf("parallax (right - left): before %.2f, on %.2f, behind %.2f pixels\n", before, on,
              behind);
  EXPECT_LT(before, -2.0);
  EXPECT_NEAR(on, 0.0, 0.5);
  EXPECT_GT(behind, 1.0);
  renderer_.set_look(look_);
}

TEST_F(GpuRenderer, ComposesTheEyesAsEachStereoModeLaysThemOut) {
  const StereoRig rig{.eye_separation_mm = 64};
  const EyeView eyes[] = {eye_view(camera_, rig, Eye::left, 64, 48),
                          eye_view(camera_, rig, Eye::right, 64, 48)};
  const volume::Picture left = gpu(eyes[0], {}), right = gpu(eyes[1], {});
  ASSERT_GT(difference(left, right).mean, 1.0);  // the eyes differ
  const auto stereo = [&](StereoMode mode) {
    PictureTarget target(picture_size(mode, {64, 48}));
    renderer_.render(eyes, mode, {}, std::nullopt, target.framebuffer());
    return read_picture(target.framebuffer(), target.size());
  };
  const volume::Picture sbs = stereo(StereoMode::side_by_side);
  const volume::Picture tb = stereo(StereoMode::top_bottom);
  const volume::Picture anaglyph = stereo(StereoMode::anaglyph);
  const volume::Picture rows = stereo(StereoMode::interlaced);
  ASSERT_EQ(sbs.width, 128);
  ASSERT_EQ(tb.height, 96);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      ASSERT_EQ(sbs.at(x, y), left.at(x, y));
      ASSERT_EQ(sbs.at(x + 64, y), right.at(x, y));
      ASSERT_EQ(tb.at(x, y), left.at(x, y));
      ASSERT_EQ(tb.at(x, y + 48), right.at(x, y));
      ASSERT_EQ(rows.at(x, y), (y % 2 == 0 ? left : right).at(x, y));
      const volume::Rgb l = left.at(x, y);
      ASSERT_NEAR(anaglyph.at(x, y).r, 0.299 * l.r + 0.587 * l.g + 0.114 * l.b, 1.0);
      ASSERT_EQ(anaglyph.at(x, y).g, right.at(x, y).g);
      ASSERT_EQ(anaglyph.at(x, y).b, right.at(x, y).b);
    }
}

}  // namespace
}  // namespace tidal::services::render
