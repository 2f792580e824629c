#include "motion/field_algebra.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "base/parallel.hpp"
#include "motion/grid_mapping.hpp"

namespace tidal::motion {

using volume::DisplacementField;
using volume::Geometry;
using volume::Image;
using volume::Labels;

namespace {

template <typename T>
std::optional<glm::ivec3> first_non_finite(const volume::Volume<T>& volume, int components) {
  const float* values = reinterpret_cast<const float*>(volume.voxels.data());
  const std::size_t count = volume.voxels.size() * std::size_t(components);
  for (std::size_t n = 0; n < count; ++n) {
    if (!std::isfinite(values[n])) {
      const std::size_t voxel = n / std::size_t(components);
      const glm::ivec3 size = volume.geometry.size;
      return glm::ivec3(int(voxel % size.x), int(voxel / size.x % size.y),
                        int(voxel / (std::size_t(size.x) * size.y)));
    }
  }
  return std::nullopt;
}

template <typename T>
void require_grid(const volume::Volume<T>& volume, const std::string& what) {
  if (std::string problem = volume.geometry.problem(); !problem.empty())
    throw FieldError(fmt::format("{}: unusable grid: {}", what, problem));
  if (volume.voxels.size() != volume.geometry.voxel_count())
    throw FieldError(fmt::format("{}: holds {} voxels, but its grid {} needs {}", what,
                                 volume.voxels.size(), volume.geometry.describe(),
                                 volume.geometry.voxel_count()));
}

void require_usable_image(const Image& image, const std::string& what) {
  require_grid(image, what);
  if (auto voxel = find_non_finite(image))
    throw FieldError(fmt::format("{}: voxel ({}, {}, {}) is not a finite number", what, voxel->x,
                                 voxel->y, voxel->z));
}

// Runs body(i, j, k, index) over every voxel of `grid`, slices (k) split over the threads.
template <typename Body>
void for_each_voxel(const Geometry& grid, unsigned threads, Body&& body) {
  const glm::ivec3 size = grid.size;
  parallel_for(std::size_t(size.z), threads, [&](std::size_t k_begin, std::size_t k_end) {
    for (int k = int(k_begin); k < int(k_end); ++k)
      for (int j = 0; j < size.y; ++j) {
        std::size_t index = grid.index(0, j, k);
        for (int i = 0; i < size.x; ++i, ++index) body(i, j, k, index);
      }
  });
}

}  // namespace

std::optional<glm::ivec3> find_non_finite(const DisplacementField& field) {
  return first_non_finite(field, 3);
}

std::optional<glm::ivec3> find_non_finite(const Image& image) {
  return first_non_finite(image, 1);
}

void require_usable(const DisplacementField& field, const std::string& what) {
  require_grid(field, what);
  if (auto voxel = find_non_finite(field))
    throw FieldError(
        fmt::format("{}: the displacement at voxel ({}, {}, {}) is not a finite number", what,
                    voxel->x, voxel->y, voxel->z));
}

DisplacementField compose(const DisplacementField& u, const DisplacementField& w,
                          unsigned threads) {
  require_usable(u, "compose: the field applied second");
  require_usable(w, "compose: the field applied first");
  DisplacementField result(w.geometry);
  const detail::IndexMapping w_into_u(w.geometry, u.geometry);
  for_each_voxel(w.geometry, threads, [&](int i, int j, int k, std::size_t index) {
    const glm::vec3 first = w.voxels[index];
    // As ITK's and plastimatch's displacement-field transforms do: no displacement beyond
    // half a voxel past the field's outermost voxel centres.
    const glm::dvec3 p = w_into_u(i, j, k, first);
    result.voxels[index] =
        first +
        (detail::inside(u.geometry.size, p) ? detail::interpolate_clamped(u, p) : glm::vec3(0.0f));
  });
  return result;
}

InverseConsistency inverse_consistency(const DisplacementField& u, const DisplacementField& v,
                                       unsigned threads) {
  require_usable(u, "inverse consistency: the field");
  require_usable(v, "inverse consistency: its inverse");
  const detail::IndexMapping v_into_u(v.geometry, u.geometry);
  const Geometry& grid = v.geometry;
  const std::size_t slices = std::size_t(grid.size.z);
  std::vector<InverseConsistency> partial(chunk_count(slices, threads));
  parallel_for_chunks(
      slices, threads, [&](std::size_t chunk, std::size_t k_begin, std::size_t k_end) {
        double sum = 0, max = 0;
        std::size_t inconsistent = 0;
        for (int k = int(k_begin); k < int(k_end); ++k)
          for (int j = 0; j < grid.size.y; ++j) {
            std::size_t index = grid.index(0, j, k);
            for (int i = 0; i < grid.size.x; ++i, ++index) {
              const glm::vec3 back = v.voxels[index];
              const double error = glm::length(
                  glm::dvec3(back + detail::interpolate_clamped(u, v_into_u(i, j, k, back))));
              sum += error;
              max = std::max(max, error);
              if (error > kInconsistentMm) ++inconsistent;
            }
          }
        partial[chunk] = {sum, max, inconsistent};
      });
  InverseConsistency total;
  for (const InverseConsistency& part : partial) {
    total.mean_mm += part.mean_mm;
    total.max_mm = std::max(total.max_mm, part.max_mm);
    total.inconsistent_voxels += part.inconsistent_voxels;
  }
  total.mean_mm /= double(grid.voxel_count());
  return total;
}

Inverse invert(const DisplacementField& u, const InverseOptions& options) {
  require_usable(u, "invert: the field");
  if (options.max_iterations < 1 || !(options.tolerance_mm > 0))
    throw FieldError(
        fmt::format("invert: need at least one iteration and a positive tolerance, "
                    "not {} iterations and {} mm",
                    options.max_iterations, options.tolerance_mm));
  const Geometry& grid = u.geometry;
  const detail::IndexMapping same_grid(grid, grid);
  Inverse inverse;
  // -u is the inverse to first order, and a better start than 0.
  DisplacementField current(grid), next(grid);
  std::transform(u.voxels.begin(), u.voxels.end(), current.voxels.begin(),
                 [](const glm::vec3& d) { return -d; });
  const std::size_t slices = std::size_t(grid.size.z);
  struct Progress {
    double largest_change = 0;
    std::size_t unsettled = 0;  // voxels that moved by more than the tolerance
  };
  std::vector<Progress> partial(chunk_count(slices, options.threads));
  std::size_t fewest_unsettled = std::numeric_limits<std::size_t>::max();
  int iterations_without_progress = 0;
  for (inverse.iterations = 1; inverse.iterations <= options.max_iterations; ++inverse.iterations) {
    parallel_for_chunks(
        slices, options.threads, [&](std::size_t chunk, std::size_t k_begin, std::size_t k_end) {
          Progress part;
          for (int k = int(k_begin); k < int(k_end); ++k)
            for (int j = 0; j < grid.size.y; ++j) {
              std::size_t index = grid.index(0, j, k);
              for (int i = 0; i < grid.size.x; ++i, ++index) {
                const glm::vec3 back = current.voxels[index];
                const glm::vec3 updated = -detail::interpolate_clamped(u, same_grid(i, j, k, back));
                next.voxels[index] = updated;
                const double change = glm::length(updated - back);
                part.largest_change = std::max(part.largest_change, change);
                if (change > options.tolerance_mm) ++part.unsettled;
              }
            }
          partial[chunk] = part;
        });
    std::swap(current, next);
    Progress total;
    for (const Progress& part : partial) {
      total.largest_change = std::max(total.largest_change, part.largest_change);
      total.unsettled += part.unsettled;
    }
    if (total.largest_change <= options.tolerance_mm) {
      inverse.converged = true;
      break;
    }
    // Voxels where the map folds or tears never settle; once no more settle, stop.
    if (total.unsettled < fewest_unsettled) {
      fewest_unsettled = total.unsettled;
      iterations_without_progress = 0;
    } else if (++iterations_without_progress == kStalledIterations) {
      inverse.stalled = true;
      break;
    }
  }
  inverse.iterations = std::min(inverse.iterations, options.max_iterations);
  inverse.error = inverse_consistency(u, current, options.threads);
  inverse.field = std::move(current);
  return inverse;
}

JacobianDeterminant jacobian_determinant(const DisplacementField& u, unsigned threads) {
  require_usable(u, "Jacobian: the field");
  const Geometry& grid = u.geometry;
  const glm::ivec3 size = grid.size;
  // ∂u/∂x = (∂u/∂ijk) S⁻¹ R⁻¹, with S the spacing and R the direction.
  const glm::dmat3 to_physical = glm::inverse(grid.direction);
  const glm::dvec3 spacing = grid.spacing_mm;
  const std::size_t strides[3] = {1, std::size_t(size.x), std::size_t(size.x) * size.y};

  JacobianDeterminant result;
  result.determinant = Image(grid);
  struct Partial {
    double min = std::numeric_limits<double>::infinity();
    double max = -std::numeric_limits<double>::infinity();
    std::size_t folded = 0;
  };
  const std::size_t slices = std::size_t(size.z);
  std::vector<Partial> partial(chunk_count(slices, threads));
  parallel_for_chunks(
      slices, threads, [&](std::size_t chunk, std::size_t k_begin, std::size_t k_end) {
        Partial part;
        for (int k = int(k_begin); k < int(k_end); ++k)
          for (int j = 0; j < size.y; ++j)
            for (int i = 0; i < size.x; ++i) {
              const std::size_t index = grid.index(i, j, k);
              const int ijk[3] = {i, j, k};
              glm::dmat3 gradient_ijk(0.0);  // column a: ∂u/∂(index a) / spacing a
              for (int axis = 0; axis < 3; ++axis) {
                const int n = size[axis], at = ijk[axis];
                if (n == 1) continue;  // no extent, no change along it
                const std::size_t before = at > 0 ? index - strides[axis] : index;
                const std::size_t after = at < n - 1 ? index + strides[axis] : index;
                const double steps = (at > 0 && at < n - 1) ? 2.0 : 1.0;
                gradient_ijk[axis] = glm::dvec3(u.voxels[after]) - glm::dvec3(u.voxels[before]);
                gradient_ijk[axis] /= steps * spacing[axis];
              }
              const double det = glm::determinant(glm::dmat3(1.0) + gradient_ijk * to_physical);
              result.determinant.voxels[index] = float(det);
              part.min = std::min(part.min, det);
              part.max = std::max(part.max, det);
              if (det <= 0) ++part.folded;
            }
        partial[chunk] = part;
      });
  Partial total;
  for (const Partial& part : partial) {
    total.min = std::min(total.min, part.min);
    total.max = std::max(total.max, part.max);
    total.folded += part.folded;
  }
  result.min = total.min;
  result.max = total.max;
  result.folded_voxels = total.folded;
  result.folded_fraction = double(total.folded) / double(grid.voxel_count());
  return result;
}

namespace {

// Where x + u(x) leaves the input: `outside`, or with no value given, the nearest border voxel.
Image warp_image_with(const Image& image, const DisplacementField& u, std::optional<float> outside,
                      unsigned threads) {
  require_usable_image(image, "warp: the image");
  require_usable(u, "warp: the field");
  Image result(u.geometry);
  const detail::IndexMapping field_into_image(u.geometry, image.geometry);
  const glm::ivec3 image_size = image.geometry.size;
  for_each_voxel(u.geometry, threads, [&](int i, int j, int k, std::size_t index) {
    const glm::dvec3 p = field_into_image(i, j, k, u.voxels[index]);
    result.voxels[index] = !outside || detail::inside(image_size, p)
                               ? detail::interpolate_clamped(image, p)
                               : *outside;
  });
  return result;
}

Labels warp_labels_with(const Labels& labels, const DisplacementField& u, bool extending,
                        unsigned threads) {
  require_grid(labels, "warp: the labels");
  require_usable(u, "warp: the field");
  Labels result(u.geometry);
  const detail::IndexMapping field_into_labels(u.geometry, labels.geometry);
  const glm::dvec3 last(labels.geometry.size - 1);
  for_each_voxel(u.geometry, threads, [&](int i, int j, int k, std::size_t index) {
    glm::dvec3 p = field_into_labels(i, j, k, u.voxels[index]);
    if (extending) p = glm::clamp(p, glm::dvec3(0.0), last);
    result.voxels[index] = detail::nearest(labels, p, std::int32_t{0});
  });
  return result;
}

}  // namespace

Image warp_image(const Image& image, const DisplacementField& u, float outside, unsigned threads) {
  return warp_image_with(image, u, outside, threads);
}

Labels warp_labels(const Labels& labels, const DisplacementField& u, unsigned threads) {
  return warp_labels_with(labels, u, false, threads);
}

Image warp_image_extending(const Image& image, const DisplacementField& u, unsigned threads) {
  return warp_image_with(image, u, std::nullopt, threads);
}

Labels warp_labels_extending(const Labels& labels, const DisplacementField& u, unsigned threads) {
  return warp_labels_with(labels, u, true, threads);
}

}  // namespace tidal::motion
