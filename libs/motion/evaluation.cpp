#include "motion/evaluation.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "base/parallel.hpp"

namespace tidal::motion {
namespace {

template <typename A, typename B>
void require_same_grid(const volume::Volume<A>& a, const volume::Volume<B>& b, const char* what) {
  if (!a.geometry.same_grid(b.geometry))
    throw std::invalid_argument(fmt::format("{}: grids differ ({} and {})", what,
                                            a.geometry.describe(), b.geometry.describe()));
}

bool is_one_of(std::int32_t label, std::span<const std::int32_t> ids) {
  return std::find(ids.begin(), ids.end(), label) != ids.end();
}

// One line of the squared-distance transform: f holds squared distances in mm² (∞ where
// unknown) at samples `step` mm apart; replaced by min_q f(q) + (step·(p − q))².
// Felzenszwalb & Huttenlocher 2012, lower envelope of parabolas.
void distance_transform_line(std::vector<double>& f, double step, std::vector<int>& v,
                             std::vector<double>& z, std::vector<double>& out) {
  const int n = int(f.size());
  const double inf = std::numeric_limits<double>::infinity();
  const double s2 = step * step;
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!std::isfinite(f[q])) continue;
    double s = -inf;
    while (k >= 0) {
      const int p = v[k];
      s = ((f[q] + s2 * q * q) - (f[p] + s2 * p * p)) / (2 * s2 * (q - p));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -inf : s;
    z[k + 1] = inf;
  }
  if (k < 0) return;  // nothing known on this line: it stays ∞
  for (int q = 0, j = 0; q < n; ++q) {
    while (z[j + 1] < q) ++j;
    const double d = q - v[j];
    out[q] = f[v[j]] + s2 * d * d;
  }
  std::copy(out.begin(), out.end(), f.begin());
}

// Squared distance in mm² from every voxel to the nearest voxel where `source` holds.
std::vector<double> squared_distance_to(const Mask& mask, bool source) {
  const volume::Geometry& g = mask.geometry;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> d(g.voxel_count());
  for (std::size_t n = 0; n < d.size(); ++n) d[n] = (mask.voxels[n] != 0) == source ? 0 : inf;
  const glm::ivec3 size = g.size;
  const std::size_t stride[3] = {1, std::size_t(size.x), std::size_t(size.x) * size.y};
  for (int axis = 0; axis < 3; ++axis) {
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    const std::size_t lines = std::size_t(size[a1]) * size[a2];
    parallel_for(lines, 0, [&](std::size_t begin, std::size_t end) {
      std::vector<double> f(size[axis]), z(size[axis] + 1), out(size[axis]);
      std::vector<int> v(size[axis]);
      for (std::size_t line = begin; line < end; ++line) {
        const std::size_t first = (line % size[a1]) * stride[a1] + (line / size[a1]) * stride[a2];
        for (int q = 0; q < size[axis]; ++q) f[q] = d[first + q * stride[axis]];
        distance_transform_line(f, g.spacing_mm[axis], v, z, out);
        for (int q = 0; q < size[axis]; ++q) d[first + q * stride[axis]] = f[q];
      }
    });
  }
  return d;
}

ErrorStats statistics(std::vector<float>& values) {
  ErrorStats stats;
  stats.voxels = values.size();
  if (values.empty()) return stats;
  double sum = 0;
  for (float value : values) sum += value;
  stats.mean_mm = sum / double(values.size());
  stats.max_mm = *std::max_element(values.begin(), values.end());
  // Nearest rank: the smallest value with at least 95 % of the values at or below it.
  const std::size_t rank = std::max<std::size_t>(1, (values.size() * 95 + 99) / 100) - 1;
  std::nth_element(values.begin(), values.begin() + std::ptrdiff_t(rank), values.end());
  stats.p95_mm = values[rank];
  return stats;
}

}  // namespace

Mask label_mask(const volume::Labels& labels, std::span<const std::int32_t> ids) {
  Mask mask(labels.geometry);
  for (std::size_t n = 0; n < labels.voxels.size(); ++n)
    mask.voxels[n] = is_one_of(labels.voxels[n], ids) ? 1 : 0;
  return mask;
}

volume::Image signed_distance_mm(const Mask& region) {
  const std::vector<double> to_inside = squared_distance_to(region, true);
  const std::vector<double> to_outside = squared_distance_to(region, false);
  volume::Image distance(region.geometry);
  for (std::size_t n = 0; n < distance.voxels.size(); ++n)
    distance.voxels[n] =
        region.voxels[n] != 0 ? -float(std::sqrt(to_outside[n])) : float(std::sqrt(to_inside[n]));
  return distance;
}

Mask boundary_band(const Mask& region, double distance_mm) {
  const volume::Image distance = signed_distance_mm(region);
  Mask band(region.geometry);
  for (std::size_t n = 0; n < band.voxels.size(); ++n)
    band.voxels[n] = std::abs(distance.voxels[n]) <= distance_mm ? 1 : 0;
  return band;
}

Mask intersection(const Mask& a, const Mask& b) {
  require_same_grid(a, b, "intersection of masks");
  Mask both(a.geometry);
  for (std::size_t n = 0; n < both.voxels.size(); ++n)
    both.voxels[n] = a.voxels[n] != 0 && b.voxels[n] != 0 ? 1 : 0;
  return both;
}

ErrorStats field_error(const volume::DisplacementField& estimate,
                       const volume::DisplacementField& truth, const Mask& region) {
  require_same_grid(estimate, truth, "field error");
  require_same_grid(estimate, region, "field error");
  std::vector<float> errors;
  for (std::size_t n = 0; n < region.voxels.size(); ++n)
    if (region.voxels[n] != 0) errors.push_back(glm::length(estimate.voxels[n] - truth.voxels[n]));
  return statistics(errors);
}

ErrorStats field_magnitude(const volume::DisplacementField& u, const Mask& region) {
  require_same_grid(u, region, "field magnitude");
  std::vector<float> lengths;
  for (std::size_t n = 0; n < region.voxels.size(); ++n)
    if (region.voxels[n] != 0) lengths.push_back(glm::length(u.voxels[n]));
  return statistics(lengths);
}

double dice(const volume::Labels& a, const volume::Labels& b, std::span<const std::int32_t> ids) {
  require_same_grid(a, b, "DICE");
  std::size_t in_a = 0, in_b = 0, in_both = 0;
  for (std::size_t n = 0; n < a.voxels.size(); ++n) {
    const bool x = is_one_of(a.voxels[n], ids), y = is_one_of(b.voxels[n], ids);
    in_a += x;
    in_b += y;
    in_both += x && y;
  }
  return in_a + in_b == 0 ? 1.0 : 2.0 * double(in_both) / double(in_a + in_b);
}

}  // namespace tidal::motion
