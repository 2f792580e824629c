#include "registration/registration.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "motion/field_algebra.hpp"
#include "motion/parallel.hpp"
#include "registration/regularizers.hpp"
#include "volume/sampling.hpp"

namespace tidal::registration {
namespace {

using volume::DisplacementField;
using volume::Geometry;
using volume::Image;

// Axes shorter than this are not halved again: a coarser grid would hold too little anatomy.
constexpr int kSmallestHalvedAxis = 16;
// Standard deviation (voxels of the finer grid) of the smoothing before halving, against
// aliasing; about the width of the two voxels that become one.
constexpr double kPyramidSigmaVoxels = 0.8;

double mean_spacing(const Geometry& g) {
  return (g.spacing_mm.x + g.spacing_mm.y + g.spacing_mm.z) / 3.0;
}

void require_image(const Image& image, const char* what) {
  if (const std::string problem = image.geometry.problem(); !problem.empty())
    throw RegistrationError(fmt::format("the {} image's grid is unusable: {}", what, problem));
  if (image.voxels.size() != image.geometry.voxel_count())
    throw RegistrationError(fmt::format("the {} image holds {} voxels, its grid {}", what,
                                        image.voxels.size(), image.geometry.voxel_count()));
  if (const auto bad = motion::find_non_finite(image))
    throw RegistrationError(
        fmt::format("the {} image holds a non-finite value at voxel ({}, {}, {})", what, bad->x,
                    bad->y, bad->z));
  const auto [low, high] = std::minmax_element(image.voxels.begin(), image.voxels.end());
  if (*low == *high)
    throw RegistrationError(
        fmt::format("the {} image is constant ({}): there is nothing to register", what, *low));
}

double variance(const Image& image) {
  double sum = 0, sum_squares = 0;
  for (float v : image.voxels) {
    sum += v;
    sum_squares += double(v) * v;
  }
  const double n = double(image.voxels.size());
  return std::max(sum_squares / n - (sum / n) * (sum / n), 1e-12);
}

// The grid with each axis of at least kSmallestHalvedAxis voxels halved; `factor` says which.
Geometry halved(const Geometry& g, glm::ivec3& factor) {
  Geometry coarse = g;
  for (int axis = 0; axis < 3; ++axis) {
    factor[axis] = g.size[axis] >= kSmallestHalvedAxis ? 2 : 1;
    coarse.size[axis] = (g.size[axis] + factor[axis] - 1) / factor[axis];
    coarse.spacing_mm[axis] = g.spacing_mm[axis] * factor[axis];
  }
  // Coarse voxel 0 sits at the centre of the fine voxels it stands for.
  coarse.origin_mm = g.to_xyz(0.5 * (glm::dvec3(factor) - 1.0));
  return coarse;
}

Image downsampled(const Image& image, unsigned threads) {
  glm::ivec3 factor;
  const Geometry coarse = halved(image.geometry, factor);
  Image smoothed = image;
  smooth_gaussian(smoothed, kPyramidSigmaVoxels * (glm::dvec3(factor) - 1.0), threads);
  Image out(coarse);
  motion::parallel_for(
      std::size_t(coarse.size.z), threads, [&](std::size_t begin, std::size_t end) {
        for (int k = int(begin); k < int(end); ++k)
          for (int j = 0; j < coarse.size.y; ++j)
            for (int i = 0; i < coarse.size.x; ++i)
              out.at(i, j, k) = volume::sample_linear(smoothed, coarse.to_xyz(glm::dvec3(i, j, k)));
      });
  return out;
}

// Finest first.
std::vector<Image> pyramid(const Image& image, int levels, unsigned threads) {
  std::vector<Image> out{image};
  while (int(out.size()) < levels) {
    glm::ivec3 factor;
    halved(out.back().geometry, factor);
    if (factor == glm::ivec3(1)) break;
    out.push_back(downsampled(out.back(), threads));
  }
  return out;
}

DisplacementField resampled(const DisplacementField& u, const Geometry& grid, unsigned threads) {
  DisplacementField out(grid);
  motion::parallel_for(std::size_t(grid.size.z), threads, [&](std::size_t begin, std::size_t end) {
    for (int k = int(begin); k < int(end); ++k)
      for (int j = 0; j < grid.size.y; ++j)
        for (int i = 0; i < grid.size.x; ++i)
          out.at(i, j, k) = volume::sample_linear(u, grid.to_xyz(glm::dvec3(i, j, k)));
  });
  return out;
}

// ∂image/∂xyz at a voxel by central differences (one-sided at the border), in mm⁻¹ · value.
glm::vec3 gradient(const Image& image, int i, int j, int k) {
  const Geometry& g = image.geometry;
  const int at[3] = {i, j, k};
  glm::dvec3 d_ijk(0.0);
  for (int axis = 0; axis < 3; ++axis) {
    int lo[3] = {i, j, k}, hi[3] = {i, j, k};
    lo[axis] = std::max(at[axis] - 1, 0);
    hi[axis] = std::min(at[axis] + 1, g.size[axis] - 1);
    if (hi[axis] == lo[axis]) continue;
    d_ijk[axis] = (image.at(hi[0], hi[1], hi[2]) - image.at(lo[0], lo[1], lo[2])) /
                  double(hi[axis] - lo[axis]);
  }
  return glm::vec3(g.direction * (d_ijk / g.spacing_mm));
}

struct Level {
  const Image& fixed;
  const Image& moving;
  double fixed_variance;
};

// The force of one iteration, in mm, with the step already applied: u + force lowers D.
// For NSSD, `step_mm2` is the gradient step τ; it is set on the first call of a level
// (step_mm2 ≤ 0) so that the 95th percentile of the force is half a voxel.
void add_force(const Level& level, const Image& warped, Metric metric, double& step_mm2,
               DisplacementField& u, unsigned threads) {
  const Geometry& g = level.fixed.geometry;
  const double h = mean_spacing(g);
  const float max_mm = float(0.5 * h);
  DisplacementField force(g);
  // The symmetric (ESM) gradient: the mean of the fixed and warped images' gradients
  // converges faster and more evenly than either alone.
  motion::parallel_for(std::size_t(g.size.z), threads, [&](std::size_t begin, std::size_t end) {
    for (int k = int(begin); k < int(end); ++k)
      for (int j = 0; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i) {
          const float difference = level.fixed.at(i, j, k) - warped.at(i, j, k);
          const glm::vec3 grad =
              0.5f * (gradient(level.fixed, i, j, k) + gradient(warped, i, j, k));
          glm::vec3 f(0.0f);
          if (metric == Metric::ssd) {
            const float denominator = glm::dot(grad, grad) + difference * difference / float(h * h);
            if (denominator > 1e-12f) f = difference * grad / denominator;
          } else {
            f = float(1.0 / level.fixed_variance) * difference * grad;
          }
          force.at(i, j, k) = f;
        }
  });
  if (metric == Metric::nssd) {
    if (step_mm2 <= 0) {
      std::vector<float> magnitudes(force.voxels.size());
      std::transform(force.voxels.begin(), force.voxels.end(), magnitudes.begin(),
                     [](const glm::vec3& f) { return glm::length(f); });
      auto p95 = magnitudes.begin() + std::ptrdiff_t(magnitudes.size() * 95 / 100);
      std::nth_element(magnitudes.begin(), p95, magnitudes.end());
      step_mm2 = *p95 > 0 ? double(max_mm) / *p95 : 1.0;
    }
    for (glm::vec3& f : force.voxels) f *= float(step_mm2);
  }
  for (std::size_t n = 0; n < u.voxels.size(); ++n) {
    glm::vec3 f = force.voxels[n];
    const float length = glm::length(f);
    if (length > max_mm) f *= max_mm / length;  // no step further than half a voxel
    u.voxels[n] += f;
  }
}

void regularize(DisplacementField& u, const Options& options) {
  if (options.regularizer == Regularizer::diffusive)
    diffuse_semi_implicit(u, options.alpha, options.threads);
  else
    smooth_gaussian(u, options.alpha, options.threads);
}

}  // namespace

Metric parse_metric(const std::string& name) {
  if (name == "ssd") return Metric::ssd;
  if (name == "nssd") return Metric::nssd;
  throw std::invalid_argument(fmt::format("unknown metric '{}' (ssd or nssd)", name));
}

Regularizer parse_regularizer(const std::string& name) {
  if (name == "diffusive") return Regularizer::diffusive;
  if (name == "gaussian") return Regularizer::gaussian;
  throw std::invalid_argument(
      fmt::format("unknown regularizer '{}' (diffusive or gaussian)", name));
}

const char* name_of(Metric metric) {
  return metric == Metric::ssd ? "ssd" : "nssd";
}
const char* name_of(Regularizer regularizer) {
  return regularizer == Regularizer::diffusive ? "diffusive" : "gaussian";
}

double metric_value(Metric metric, const Image& fixed, const Image& warped, unsigned threads) {
  std::vector<double> partial(motion::chunk_count(fixed.voxels.size(), threads), 0.0);
  motion::parallel_for_chunks(fixed.voxels.size(), threads,
                              [&](std::size_t chunk, std::size_t begin, std::size_t end) {
                                double sum = 0;
                                for (std::size_t n = begin; n < end; ++n) {
                                  const double d = double(fixed.voxels[n]) - warped.voxels[n];
                                  sum += d * d;
                                }
                                partial[chunk] = sum;
                              });
  double total = 0;
  for (double p : partial) total += p;
  const double mean = total / double(fixed.voxels.size());
  return metric == Metric::ssd ? mean : mean / variance(fixed);
}

Result register_images(const Image& fixed, const Image& moving, const Options& options) {
  require_image(fixed, "fixed");
  require_image(moving, "moving");
  if (!(options.alpha >= 0) || options.levels < 1 || options.max_iterations < 0 ||
      options.stop_window < 1)
    throw RegistrationError(fmt::format(
        "unusable options: alpha {} (≥ 0), levels {} (≥ 1), iterations {} (≥ 0), window {} (≥ 1)",
        options.alpha, options.levels, options.max_iterations, options.stop_window));
  const unsigned threads = options.threads;
  const std::vector<Image> fixed_levels = pyramid(fixed, options.levels, threads);
  const std::vector<Image> moving_levels = pyramid(moving, int(fixed_levels.size()), threads);

  Result result;
  result.metric_before = metric_value(
      options.metric, fixed,
      motion::warp_image_extending(moving, DisplacementField(fixed.geometry), threads), threads);
  DisplacementField u;
  const int levels = int(fixed_levels.size());
  for (int l = levels - 1; l >= 0; --l) {
    const Level level{fixed_levels[l],
                      moving_levels[std::min<std::size_t>(l, moving_levels.size() - 1)],
                      variance(fixed_levels[l])};
    u = u.voxels.empty() ? DisplacementField(level.fixed.geometry)
                         : resampled(u, level.fixed.geometry, threads);
    double step_mm2 = 0;
    std::vector<double> history;
    // Each iteration measures the field it starts from (the warp is needed for the force
    // anyway), so the stopping rule costs no extra warp.
    for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
      const Image warped = motion::warp_image_extending(level.moving, u, threads);
      history.push_back(metric_value(options.metric, level.fixed, warped, threads));
      if (options.progress)
        options.progress({.level = l,
                          .levels = levels,
                          .iteration = iteration,
                          .size = level.fixed.geometry.size,
                          .metric = history.back()});
      const std::size_t window = std::size_t(options.stop_window);
      if (history.size() > window) {
        const double earlier = history[history.size() - 1 - window];
        if (earlier - history.back() <= options.stop_relative * earlier) break;
      }
      add_force(level, warped, options.metric, step_mm2, u, threads);
      regularize(u, options);
      ++result.iterations;
    }
  }
  result.field = std::move(u);
  result.metric_after = metric_value(
      options.metric, fixed, motion::warp_image_extending(moving, result.field, threads), threads);
  return result;
}

}  // namespace tidal::registration
