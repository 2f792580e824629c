// The variational registration: its diffusive step against the analytic solution, recovery of
// a known smooth displacement, and the true-field error on a small phantom pair.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "motion/evaluation.hpp"
#include "motion/field_algebra.hpp"
#include "motion/phantom.hpp"
#include "registration/registration.hpp"
#include "registration/regularizers.hpp"

namespace tidal::registration {
namespace {

using volume::DisplacementField;
using volume::Geometry;
using volume::Image;

Geometry cube(int size, double spacing_mm) {
  Geometry g;
  g.size = glm::ivec3(size);
  g.spacing_mm = glm::dvec3(spacing_mm);
  g.origin_mm = glm::dvec3(-0.5 * (size - 1) * spacing_mm);
  return g;
}

TEST(DiffuseSemiImplicit, ScalesACosineModeByTheAnalyticAosFactor) {
  // cos(π m (i + ½) / n) is an eigenvector of the Neumann Laplacian along i with eigenvalue
  // -(2 - 2 cos(π m / n)) and is constant along j and k, so AOS scales it by
  // (1 / (1 + 3 α λ) + 2) / 3 exactly.
  Geometry g = cube(8, 1.0);
  g.size = {20, 6, 5};
  const int n = g.size.x, mode = 3;
  const double alpha = 0.7;
  DisplacementField u(g);
  auto shape = [&](int i) { return std::cos(std::numbers::pi * mode * (i + 0.5) / n); };
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < n; ++i) u.at(i, j, k) = glm::vec3(1.0f, -2.0f, 0.5f) * float(shape(i));
  diffuse_semi_implicit(u, alpha, 2);
  const double lambda = 2 - 2 * std::cos(std::numbers::pi * mode / n);
  const double factor = (1 / (1 + 3 * alpha * lambda) + 2) / 3;
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < n; ++i) {
        const glm::vec3 expected = glm::vec3(1.0f, -2.0f, 0.5f) * float(factor * shape(i));
        EXPECT_NEAR(u.at(i, j, k).x, expected.x, 1e-5) << i;
        EXPECT_NEAR(u.at(i, j, k).y, expected.y, 1e-5) << i;
        EXPECT_NEAR(u.at(i, j, k).z, expected.z, 1e-5) << i;
      }
}

TEST(DiffuseSemiImplicit, KeepsAConstantFieldAndLowersItsVariation) {
  DisplacementField constant(cube(10, 2.0), glm::vec3(1.5f, -0.5f, 2.0f));
  diffuse_semi_implicit(constant, 2.0, 2);
  for (const glm::vec3& v : constant.voxels)
    EXPECT_NEAR(glm::length(v - glm::vec3(1.5f, -0.5f, 2.0f)), 0.0, 1e-5);
  DisplacementField spike(cube(10, 2.0));
  spike.at(5, 5, 5) = glm::vec3(3.0f);
  smooth_gaussian(spike, 1.0, 2);
  EXPECT_LT(spike.at(5, 5, 5).x, 1.0f);
  double total = 0;
  for (const glm::vec3& v : spike.voxels) total += v.x;
  EXPECT_NEAR(total, 3.0, 0.01);  // moved, not made (the kernel ends at 3σ: 0.3 % cut off)
}

// Blobs of different sizes and contrasts: structure at every scale, as in anatomy.
Image textured(const Geometry& g) {
  Image image(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const glm::dvec3 p = g.to_xyz(glm::dvec3(i, j, k));
        const double body = std::exp(-glm::dot(p, p) / (2 * 22.0 * 22.0));
        const double detail = std::sin(p.x / 5.0) * std::cos(p.y / 6.0) * std::sin(p.z / 7.0 + 1);
        image.at(i, j, k) = float(1000 * body + 200 * detail * body);
      }
  return image;
}

glm::vec3 smooth_motion(const glm::dvec3& p) {
  return glm::vec3(2.0 * std::sin(p.z / 18.0), -1.5 * std::cos(p.x / 20.0),
                   2.5 * std::exp(-glm::dot(p, p) / (2 * 20.0 * 20.0)));
}

TEST(RegisterImages, RecoversAKnownSmoothDisplacement) {
  const Geometry g = cube(32, 2.0);
  const Image moving = textured(g);
  DisplacementField truth(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) truth.at(i, j, k) = smooth_motion(g.to_xyz({i, j, k}));
  const Image fixed = motion::warp_image_extending(moving, truth, 2);
  for (Metric metric : {Metric::ssd, Metric::nssd}) {
    Options options;
    options.metric = metric;
    options.levels = 2;
    options.alpha = 1.0;
    options.max_iterations = 120;  // per level: within 0.01 mm of converged, and a fast test
    const Result result = register_images(fixed, moving, options);
    EXPECT_LT(result.metric_after, 0.2 * result.metric_before) << name_of(metric);
    // The error in the interior, where the texture is strong enough to say where things went.
    double error = 0, initial = 0;
    int count = 0;
    for (int k = 6; k < 26; ++k)
      for (int j = 6; j < 26; ++j)
        for (int i = 6; i < 26; ++i) {
          error += glm::length(result.field.at(i, j, k) - truth.at(i, j, k));
          initial += glm::length(truth.at(i, j, k));
          ++count;
        }
    fmt::print("{}: mean error {:.3f} mm of {:.3f} mm\n", name_of(metric), error / count,
               initial / count);
    // Measured: SSD 0.37 mm, NSSD 0.65 mm (its gradient force converges more slowly).
    EXPECT_LT(error / count, metric == Metric::ssd ? 0.6 : 1.0) << name_of(metric);
    EXPECT_EQ(motion::jacobian_determinant(result.field, 2).folded_voxels, 0u) << name_of(metric);
  }
}

TEST(RegisterImages, ReportsProgressAndStopsWhenTheMetricSettles) {
  const Geometry g = cube(16, 2.0);
  const Image image = textured(g);
  int calls = 0;
  Options options;
  options.levels = 1;
  options.max_iterations = 500;
  options.progress = [&](const Progress& p) {
    ++calls;
    EXPECT_EQ(p.levels, 1);
  };
  const Result result = register_images(image, image, options);
  EXPECT_EQ(calls, result.iterations + 1);            // the last measurement stopped it
  EXPECT_LE(result.iterations, options.stop_window);  // nothing to gain: stops at once
}

TEST(RegisterImages, RefusesAConstantImageAndUnusableOptions) {
  const Geometry g = cube(16, 2.0);
  EXPECT_THROW(register_images(Image(g, 5.0f), textured(g)), RegistrationError);
  Options options;
  options.alpha = -1;
  EXPECT_THROW(register_images(textured(g), textured(g), options), RegistrationError);
  options.alpha = 0.5;
  options.update_alpha = -1;
  EXPECT_THROW(register_images(textured(g), textured(g), options), RegistrationError);
  EXPECT_THROW(parse_metric("mi"), std::invalid_argument);
}

// The message of the RegistrationError that `call` throws, or "" if it throws none.
template <typename Call>
std::string registration_error(Call&& call) {
  try {
    call();
  } catch (const RegistrationError& error) {
    return error.what();
  }
  return "";
}

TEST(RegisterImages, RefusesImagesOnDifferentIntensityScales) {
  const Geometry g = cube(16, 2.0);
  const Image ct = textured(g);  // 0 to ~1200, like soft tissue and bone in HU
  Image unit = ct, offset = ct;
  for (float& v : unit.voxels) v /= 1200.0f;    // [0, 1]
  for (float& v : offset.voxels) v += 1024.0f;  // stored without the rescale intercept
  EXPECT_NE(registration_error([&] { register_images(ct, unit); }).find("different scales"),
            std::string::npos);
  EXPECT_NE(registration_error([&] { register_images(offset, ct); }).find("different scales"),
            std::string::npos);
  // A little contrast change, as between breathing phases, is the same scale.
  Image brighter = ct;
  for (float& v : brighter.voxels) v = 1.05f * v + 20.0f;
  Options options;
  options.max_iterations = 1;
  EXPECT_NO_THROW(register_images(ct, brighter, options));
}

TEST(RegisterImages, RefusesImagesThatHardlyOverlap) {
  const Image fixed = textured(cube(16, 2.0));
  Image moving = fixed;
  moving.geometry.origin_mm.x += 30.0;  // 15 of 16 voxel columns off: 6 % overlap
  const std::string message = registration_error([&] { register_images(fixed, moving); });
  EXPECT_NE(message.find("hardly overlap"), std::string::npos) << message;
  EXPECT_NE(message.find("6 %"), std::string::npos) << message;
  moving.geometry.origin_mm.x -= 16.0;  // half the box: enough
  Options options;
  options.max_iterations = 1;
  EXPECT_NO_THROW(register_images(fixed, moving, options));
}

TEST(RegisterImages, RefusesMissingEmptyOrMisplacedMasks) {
  const Geometry g = cube(16, 2.0);
  const Image image = textured(g);
  Options options;
  options.regularizer = Regularizer::sliding;
  EXPECT_NE(registration_error([&] {
              register_images(image, image, options);
            }).find("needs a sliding mask"),
            std::string::npos);
  options.sliding_mask = motion::Mask(g);
  EXPECT_NE(registration_error([&] {
              register_images(image, image, options);
            }).find("sliding mask is empty"),
            std::string::npos);
  options.sliding_mask = motion::Mask(g, 1);
  EXPECT_NE(registration_error([&] {
              register_images(image, image, options);
            }).find("covers the whole image"),
            std::string::npos);
  options.sliding_mask = motion::Mask(cube(8, 4.0), 1);
  EXPECT_NE(registration_error([&] {
              register_images(image, image, options);
            }).find("give it on the fixed image's grid"),
            std::string::npos);
  Options metric;
  metric.metric_mask = motion::Mask(g);
  EXPECT_NE(registration_error([&] {
              register_images(image, image, metric);
            }).find("metric mask is empty"),
            std::string::npos);
}

TEST(ClosedRegion, FillsAThinLayerBetweenOrgansAndKeepsTheOuterBoundary) {
  // Two slabs of 6 voxels with a layer of 1 voxel between them, as lung and liver with the
  // diaphragm between, inside a grid with room around.
  const Geometry g = cube(20, 2.0);
  motion::Mask slabs(g);
  for (int k = 4; k < 17; ++k)
    for (int j = 4; j < 16; ++j)
      for (int i = 4; i < 16; ++i)
        if (k != 10) slabs.at(i, j, k) = 1;
  const motion::Mask closed = closed_region(slabs, 4.0);
  EXPECT_EQ(closed.at(9, 9, 10), 1);  // the layer is inside now
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        if (k != 10) {
          EXPECT_EQ(closed.at(i, j, k), slabs.at(i, j, k)) << i << " " << j << " " << k;
        }
  EXPECT_EQ(closed_region(slabs, 0.0).voxels, slabs.voxels);
}

// Two textured halves of a box: the half below x = 0 slides 2 mm along z, the other stays, as
// the lungs along the chest wall.
TEST(RegisterImages, SlidingKeepsTheTangentialJumpThatDiffusionSmears) {
  const Geometry g = cube(24, 2.0);
  const Image moving = textured(g);
  DisplacementField truth(g);
  motion::Mask inside(g);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        if (g.to_xyz({i, j, k}).x < 0) {
          truth.at(i, j, k) = glm::vec3(0, 0, 2);
          inside.at(i, j, k) = 1;
        }
  const Image fixed = motion::warp_image_extending(moving, truth, 2);
  // Within 2 voxels of the boundary, where diffusion has to blur the jump, away from the
  // grid's border (where the texture fades).
  motion::Mask band = motion::boundary_band(inside, 4.0);
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i)
        if (std::min(std::min(j, k), g.size.x - 1 - std::max(j, k)) < 6) band.at(i, j, k) = 0;
  double error_mm[2] = {0, 0};
  for (Regularizer regularizer : {Regularizer::diffusive, Regularizer::sliding}) {
    Options options;
    options.regularizer = regularizer;
    options.sliding_mask = inside;
    options.levels = 2;
    options.max_iterations = 60;  // per level: most of the way, and a fast test
    const Result result = register_images(fixed, moving, options);
    error_mm[regularizer == Regularizer::sliding] =
        motion::field_error(result.field, truth, band).mean_mm;
    EXPECT_EQ(motion::jacobian_determinant(result.field, 2).folded_voxels, 0u);
  }
  fmt::print("jump of 2 mm, error near it: diffusive {:.3f} mm, sliding {:.3f} mm\n", error_mm[0],
             error_mm[1]);
  EXPECT_LT(error_mm[1], 0.6 * error_mm[0]);
}

TEST(RegisterImages, RecoversPhantomBreathingInLungsAndLiver) {
  const motion::Patient patient = motion::Patient::from_seed(1);
  const motion::SpirometrySignal signal(patient);
  const motion::Acquisition acquisition = motion::acquire_cycle(signal, 14);  // as `tidal phantom`
  const Geometry grid = cube(48, 384.0 / 48);
  const motion::Phantom phantom(patient, grid, acquisition.phases[acquisition.reference].state);
  std::size_t deepest = 0;
  for (std::size_t p = 0; p < acquisition.phases.size(); ++p)
    if (acquisition.phases[p].state.volume_ml < acquisition.phases[deepest].state.volume_ml)
      deepest = p;
  const motion::Phantom::Frame reference = phantom.frame(phantom.reference(), 2);
  const motion::Phantom::Frame exhale = phantom.frame(acquisition.phases[deepest].state, 2);
  const Result result = register_images(exhale.ct, reference.ct);  // the defaults
  double error = 0, before = 0;
  int count = 0;
  for (std::size_t n = 0; n < grid.voxel_count(); ++n) {
    // The field lies on the fixed (exhaled) image's grid: its labels say where each organ is.
    const auto tissue = motion::Tissue(exhale.labels.voxels[n]);
    if (tissue != motion::Tissue::lung_left && tissue != motion::Tissue::lung_right &&
        tissue != motion::Tissue::liver)
      continue;
    error += glm::length(result.field.voxels[n] - exhale.field.voxels[n]);
    before += glm::length(exhale.field.voxels[n]);
    ++count;
  }
  ASSERT_GT(count, 0);
  fmt::print("phantom 48³: true-field error in lungs and liver {:.2f} mm (motion {:.2f} mm)\n",
             error / count, before / count);
  EXPECT_LT(error / count, 3.5);  // measured 2.7 mm at 8 mm voxels, of 18 mm of motion
  EXPECT_EQ(motion::jacobian_determinant(result.field, 2).folded_voxels, 0u);
}

}  // namespace
}  // namespace tidal::registration
