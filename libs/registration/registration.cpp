#include "registration/registration.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "base/parallel.hpp"
#include "motion/evaluation.hpp"
#include "motion/field_algebra.hpp"
#include "registration/regularizers.hpp"
#include "volume/sampling.hpp"

namespace tidal::registration {
namespace {

using volume::DisplacementField;
using volume::Geometry;
using volume::Image;
using Mask = volume::Volume<std::uint8_t>;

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

// Percentiles of an image's values, for telling intensity scales apart.
struct ValueRange {
  float low = 0, high = 0;  // kRangePercentile and 100 − kRangePercentile
};
// 1 %: robust to a few hot or cold voxels, and still in the air around a body (−1000 HU).
constexpr double kRangePercentile = 1.0;
// Two images whose 1st or 99th percentiles lie further apart than this fraction of the wider
// range are on different intensity scales (a CT in HU and an image in [0, 1], an MR-like
// range from 0, a CT stored with an offset). CT phases of one patient differ by a few % here.
constexpr double kMaxRangeMismatch = 0.3;

ValueRange value_range(const Image& image) {
  // Every 7th voxel: enough for a percentile, and no pattern of the grid's strides.
  std::vector<float> values;
  values.reserve(image.voxels.size() / 7 + 1);
  for (std::size_t n = 0; n < image.voxels.size(); n += 7) values.push_back(image.voxels[n]);
  auto at = [&](double percentile) {
    auto it = values.begin() + std::ptrdiff_t(double(values.size() - 1) * percentile / 100.0);
    std::nth_element(values.begin(), it, values.end());
    return *it;
  };
  return {at(kRangePercentile), at(100.0 - kRangePercentile)};
}

void require_same_scale(const Image& fixed, const Image& moving) {
  const ValueRange f = value_range(fixed), m = value_range(moving);
  const double wider = std::max(double(f.high) - f.low, double(m.high) - m.low);
  const double mismatch =
      std::max(std::abs(double(f.low) - m.low), std::abs(double(f.high) - m.high));
  if (mismatch > kMaxRangeMismatch * wider)
    throw RegistrationError(fmt::format(
        "the images' values lie on different scales: fixed {:.4g} to {:.4g}, moving {:.4g} to "
        "{:.4g} (1st to 99th percentile), apart by more than {:.0f} % of the wider range; SSD "
        "and NSSD compare values directly, so give two images of one modality in the same "
        "units (CT in HU)",
        f.low, f.high, m.low, m.high, 100 * kMaxRangeMismatch));
}

// The fixed image's box must lie at least this much inside the moving image's: below it, too
// little of the fixed image has a counterpart to register to.
constexpr double kMinOverlap = 0.25;

void require_overlap(const Image& fixed, const Image& moving) {
  const Geometry& f = fixed.geometry;
  const Geometry& m = moving.geometry;
  // About 32 samples along each axis: the fraction to within a few %.
  const glm::ivec3 stride = glm::max(f.size / 32, glm::ivec3(1));
  std::size_t inside = 0, total = 0;
  for (int k = 0; k < f.size.z; k += stride.z)
    for (int j = 0; j < f.size.y; j += stride.y)
      for (int i = 0; i < f.size.x; i += stride.x) {
        const glm::dvec3 ijk = m.to_ijk(f.to_xyz(glm::dvec3(i, j, k)));
        ++total;
        if (glm::all(glm::greaterThanEqual(ijk, glm::dvec3(-0.5))) &&
            glm::all(glm::lessThanEqual(ijk, glm::dvec3(m.size) - 0.5)))
          ++inside;
      }
  const double overlap = double(inside) / double(total);
  if (overlap < kMinOverlap)
    throw RegistrationError(fmt::format(
        "the images hardly overlap: {:.0f} % of the fixed image ({}, origin ({:.1f}, {:.1f}, "
        "{:.1f}) mm) lies inside the moving image ({}, origin ({:.1f}, {:.1f}, {:.1f}) mm), at "
        "least {:.0f} % needed; check that both are of the same patient and share a coordinate "
        "system",
        100 * overlap, f.describe(), f.origin_mm.x, f.origin_mm.y, f.origin_mm.z, m.describe(),
        m.origin_mm.x, m.origin_mm.y, m.origin_mm.z, 100 * kMinOverlap));
}

// A mask the registration uses: on the fixed grid, with something inside, and, for the
// sliding mask, something outside too (else there is no boundary to slide along).
void require_mask(const Mask& mask, const Geometry& fixed, const char* what, bool needs_outside) {
  if (!mask.geometry.same_grid(fixed) || mask.voxels.size() != fixed.voxel_count())
    throw RegistrationError(
        fmt::format("the {} mask lies on {}, the fixed image on {}: give it "
                    "on the fixed image's grid",
                    what, mask.geometry.describe(), fixed.describe()));
  const std::size_t inside =
      std::size_t(std::count_if(mask.voxels.begin(), mask.voxels.end(), [](auto v) { return v; }));
  if (inside == 0)
    throw RegistrationError(fmt::format(
        "the {} mask is empty: no voxel is inside; check the labels it was made from", what));
  if (needs_outside && inside == mask.voxels.size())
    throw RegistrationError(fmt::format(
        "the {} mask covers the whole image: there is no boundary to slide along", what));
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
  tidal::parallel_for(std::size_t(coarse.size.z), threads, [&](std::size_t begin, std::size_t end) {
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

// Trilinear from the coarse voxels on the fine voxel's own side of the sliding boundary
// alone (weights renormalised), so that going to the finer level keeps the jump in the
// field instead of blurring it over a coarse voxel; plain trilinear where no corner is on
// that side.
glm::vec3 sample_on_side(const DisplacementField& u, const Mask& coarse_inside,
                         const glm::dvec3& xyz, std::uint8_t side) {
  const Geometry& g = u.geometry;
  const glm::dvec3 p = glm::clamp(g.to_ijk(xyz), glm::dvec3(0.0), glm::dvec3(g.size - 1));
  const glm::ivec3 base = glm::ivec3(glm::floor(p));
  const glm::dvec3 f = p - glm::dvec3(base);
  glm::vec3 sum(0.0f);
  double total = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const glm::ivec3 offset(corner & 1, (corner >> 1) & 1, corner >> 2);
    const glm::ivec3 at = glm::min(base + offset, g.size - 1);
    if (coarse_inside.at(at.x, at.y, at.z) != side) continue;
    const glm::dvec3 w3 = glm::mix(1.0 - f, f, glm::dvec3(offset));
    const double w = w3.x * w3.y * w3.z;
    sum += float(w) * u.at(at.x, at.y, at.z);
    total += w;
  }
  return total > 1e-6 ? sum / float(total) : volume::sample_linear_ijk(u, p);
}

// u on another grid (the next finer level); with the sliding masks of both grids, each side
// of the boundary from its own side.
DisplacementField resampled(const DisplacementField& u, const Geometry& grid, unsigned threads,
                            const Mask* coarse_inside = nullptr,
                            const Mask* fine_inside = nullptr) {
  DisplacementField out(grid);
  tidal::parallel_for(std::size_t(grid.size.z), threads, [&](std::size_t begin, std::size_t end) {
    for (int k = int(begin); k < int(end); ++k)
      for (int j = 0; j < grid.size.y; ++j)
        for (int i = 0; i < grid.size.x; ++i) {
          const glm::dvec3 xyz = grid.to_xyz(glm::dvec3(i, j, k));
          out.at(i, j, k) = coarse_inside
                                ? sample_on_side(u, *coarse_inside, xyz, fine_inside->at(i, j, k))
                                : volume::sample_linear(u, xyz);
        }
  });
  return out;
}

// The mask on each grid of the pyramid, finest first: a coarse voxel is inside when most of
// the fine voxels it stands for are (the trilinear sample at its centre, their mean, ≥ ½).
std::vector<Mask> mask_pyramid(const Mask& mask, const std::vector<Image>& levels) {
  std::vector<Mask> out{mask};
  for (std::size_t l = 1; l < levels.size(); ++l) {
    Image fine(out.back().geometry);
    std::copy(out.back().voxels.begin(), out.back().voxels.end(), fine.voxels.begin());
    const Geometry& grid = levels[l].geometry;
    Mask coarse(grid);
    for (int k = 0; k < grid.size.z; ++k)
      for (int j = 0; j < grid.size.y; ++j)
        for (int i = 0; i < grid.size.x; ++i)
          coarse.at(i, j, k) =
              volume::sample_linear(fine, grid.to_xyz(glm::dvec3(i, j, k))) >= 0.5f ? 1 : 0;
    out.push_back(std::move(coarse));
  }
  return out;
}

struct Level {
  const Image& fixed;
  const Image& moving;
  double fixed_variance;
  const Mask* metric_mask;  // where the force acts; null: everywhere
};

// The update of one iteration, in mm: the force with its step applied (u∘(id + update)
// lowers D), zero outside the metric mask, at most half a voxel long. For NSSD, `step_mm2` is the
// gradient step τ; it is set on the first call of a level (step_mm2 ≤ 0) so that the 95th
// percentile of the force is half a voxel.
DisplacementField force_step(const Level& level, const Image& warped, Metric metric,
                             double& step_mm2, unsigned threads) {
  const Geometry& g = level.fixed.geometry;
  const double h = mean_spacing(g);
  const float max_mm = float(0.5 * h);
  DisplacementField force(g);
  // The symmetric (ESM) gradient: the mean of the fixed and warped images' gradients
  // converges faster and more evenly than either alone.
  tidal::parallel_for(std::size_t(g.size.z), threads, [&](std::size_t begin, std::size_t end) {
    for (int k = int(begin); k < int(end); ++k)
      for (int j = 0; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i) {
          const float difference = level.fixed.at(i, j, k) - warped.at(i, j, k);
          const glm::vec3 grad = 0.5f * (volume::gradient_xyz(level.fixed, i, j, k) +
                                         volume::gradient_xyz(warped, i, j, k));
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
  for (std::size_t n = 0; n < force.voxels.size(); ++n) {
    glm::vec3& f = force.voxels[n];
    if (level.metric_mask && !level.metric_mask->voxels[n]) f = glm::vec3(0.0f);
    const float length = glm::length(f);
    if (length > max_mm) f *= max_mm / length;  // no step further than half a voxel
  }
  return force;
}

void regularize(DisplacementField& u, Regularizer regularizer, double alpha,
                const SlidingBoundary* boundary, unsigned threads) {
  switch (regularizer) {
    case Regularizer::diffusive:
      diffuse_semi_implicit(u, alpha, threads);
      break;
    case Regularizer::gaussian:
      smooth_gaussian(u, alpha, threads);
      break;
    case Regularizer::sliding:
      diffuse_sliding(u, alpha, *boundary, threads);
      break;
  }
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
  if (name == "sliding") return Regularizer::sliding;
  throw std::invalid_argument(
      fmt::format("unknown regularizer '{}' (diffusive, gaussian or sliding)", name));
}

const char* name_of(Metric metric) {
  return metric == Metric::ssd ? "ssd" : "nssd";
}
const char* name_of(Regularizer regularizer) {
  switch (regularizer) {
    case Regularizer::diffusive:
      return "diffusive";
    case Regularizer::gaussian:
      return "gaussian";
    case Regularizer::sliding:
      return "sliding";
  }
  return "?";
}

double metric_value(Metric metric, const Image& fixed, const Image& warped, unsigned threads) {
  return metric_value(metric, fixed, warped, Mask(), threads);
}

double metric_value(Metric metric, const Image& fixed, const Image& warped, const Mask& region,
                    unsigned threads) {
  const bool masked = !region.voxels.empty();
  struct Sum {
    double squares = 0;
    std::size_t voxels = 0;
  };
  std::vector<Sum> partial(tidal::chunk_count(fixed.voxels.size(), threads));
  tidal::parallel_for_chunks(fixed.voxels.size(), threads,
                             [&](std::size_t chunk, std::size_t begin, std::size_t end) {
                               Sum sum;
                               for (std::size_t n = begin; n < end; ++n) {
                                 if (masked && !region.voxels[n]) continue;
                                 const double d = double(fixed.voxels[n]) - warped.voxels[n];
                                 sum.squares += d * d;
                                 ++sum.voxels;
                               }
                               partial[chunk] = sum;
                             });
  Sum total;
  for (const Sum& p : partial) {
    total.squares += p.squares;
    total.voxels += p.voxels;
  }
  const double mean = total.squares / double(std::max<std::size_t>(total.voxels, 1));
  return metric == Metric::ssd ? mean : mean / variance(fixed);
}

Mask closed_region(const Mask& region, double closing_mm) {
  const std::size_t inside = std::size_t(std::count(region.voxels.begin(), region.voxels.end(), 1));
  if (closing_mm <= 0 || inside == 0 || inside == region.voxels.size()) return region;
  Mask out(region.geometry);
  const Image outside_mm = motion::signed_distance_mm(region);
  for (std::size_t n = 0; n < out.voxels.size(); ++n)
    out.voxels[n] = outside_mm.voxels[n] <= closing_mm ? 1 : 0;
  const Image dilated_mm = motion::signed_distance_mm(out);
  for (std::size_t n = 0; n < out.voxels.size(); ++n)
    out.voxels[n] = dilated_mm.voxels[n] < -closing_mm ? 1 : 0;
  return out;
}

Result register_images(const Image& fixed, const Image& moving, const Options& options) {
  require_image(fixed, "fixed");
  require_image(moving, "moving");
  if (!(options.alpha >= 0) || !(options.update_alpha >= 0) || options.levels < 1 ||
      options.max_iterations < 0 || options.stop_window < 1)
    throw RegistrationError(
        fmt::format("unusable options: alpha {} (≥ 0), update alpha {} (≥ 0), levels {} (≥ 1), "
                    "iterations {} (≥ 0), window {} (≥ 1)",
                    options.alpha, options.update_alpha, options.levels, options.max_iterations,
                    options.stop_window));
  require_same_scale(fixed, moving);
  require_overlap(fixed, moving);
  const bool sliding = options.regularizer == Regularizer::sliding;
  if (sliding) {
    if (options.sliding_mask.voxels.empty())
      throw RegistrationError(
          "the sliding regulariser needs a sliding mask (the lungs, on the fixed image's grid)");
    require_mask(options.sliding_mask, fixed.geometry, "sliding", true);
  }
  const bool metric_masked = !options.metric_mask.voxels.empty();
  if (metric_masked) require_mask(options.metric_mask, fixed.geometry, "metric", false);

  const unsigned threads = options.threads;
  const std::vector<Image> fixed_levels = pyramid(fixed, options.levels, threads);
  const std::vector<Image> moving_levels = pyramid(moving, int(fixed_levels.size()), threads);
  const std::vector<Mask> sliding_levels =
      sliding ? mask_pyramid(options.sliding_mask, fixed_levels) : std::vector<Mask>{};
  const std::vector<Mask> metric_levels =
      metric_masked ? mask_pyramid(options.metric_mask, fixed_levels) : std::vector<Mask>{};

  Result result;
  result.metric_before =
      metric_value(options.metric, fixed,
                   motion::warp_image_extending(moving, DisplacementField(fixed.geometry), threads),
                   options.metric_mask, threads);
  DisplacementField u;
  const int levels = int(fixed_levels.size());
  for (int l = levels - 1; l >= 0; --l) {
    const Mask no_mask;
    const Mask& metric_mask = metric_masked ? metric_levels[l] : no_mask;
    const Level level{fixed_levels[l],
                      moving_levels[std::min<std::size_t>(l, moving_levels.size() - 1)],
                      variance(fixed_levels[l]), metric_masked ? &metric_mask : nullptr};
    // A coarse level may lose a thin region altogether; it then diffuses plainly.
    std::optional<SlidingBoundary> boundary;
    if (sliding) {
      const Mask& mask = sliding_levels[l];
      const auto inside = std::count(mask.voxels.begin(), mask.voxels.end(), 1);
      if (inside > 0 && std::size_t(inside) < mask.voxels.size())
        boundary = sliding_boundary(motion::signed_distance_mm(mask), threads);
    }
    const Regularizer regularizer =
        sliding && !boundary ? Regularizer::diffusive : options.regularizer;
    if (u.voxels.empty())
      u = DisplacementField(level.fixed.geometry);
    else if (sliding)
      u = resampled(u, level.fixed.geometry, threads, &sliding_levels[l + 1], &sliding_levels[l]);
    else
      u = resampled(u, level.fixed.geometry, threads);
    double step_mm2 = 0;
    std::vector<double> history;
    // Each iteration measures the field it starts from (the warp is needed for the force
    // anyway), so the stopping rule costs no extra warp.
    for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
      const Image warped = motion::warp_image_extending(level.moving, u, threads);
      history.push_back(metric_value(options.metric, level.fixed, warped, metric_mask, threads));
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
      // Smoothing the update as well as the field (fluid- and diffusion-like, Vercauteren et
      // al. 2009) lets a smaller α follow the motion with less bias and no folds, and
      // composing the update, u ← u∘(id + δ) + δ, keeps the map invertible where adding it
      // would not.
      // The update's smoothing does not bias where the field settles (only the field's does),
      // so it may be stronger: smoother steps, less of the force's noise in the field.
      DisplacementField update = force_step(level, warped, options.metric, step_mm2, threads);
      regularize(update, regularizer, options.update_alpha, boundary ? &*boundary : nullptr,
                 threads);
      u = motion::compose(u, update, threads);
      regularize(u, regularizer, options.alpha, boundary ? &*boundary : nullptr, threads);
      ++result.iterations;
    }
  }
  result.field = std::move(u);
  result.metric_after = metric_value(options.metric, fixed,
                                     motion::warp_image_extending(moving, result.field, threads),
                                     options.metric_mask, threads);
  return result;
}

}  // namespace tidal::registration
