#include "registration/regularizers.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "base/parallel.hpp"
#include "volume/sampling.hpp"

namespace tidal::registration {
namespace {

using volume::Geometry;

// The lines of a grid along one axis: where each starts in memory and the stride between
// neighbours on it, so that one routine serves i, j and k alike.
struct Lines {
  std::size_t count = 0;
  std::size_t length = 0;
  std::size_t stride = 1;
  std::size_t line_step_a = 0, line_step_b = 0;
  std::size_t lines_a = 1;  // lines along the first of the two other axes

  Lines(const Geometry& g, int axis) {
    const std::size_t sx = 1, sy = std::size_t(g.size.x), sz = sy * std::size_t(g.size.y);
    const std::size_t n[3] = {std::size_t(g.size.x), std::size_t(g.size.y), std::size_t(g.size.z)};
    const std::size_t s[3] = {sx, sy, sz};
    const int a = axis == 0 ? 1 : 0, b = axis == 2 ? 1 : 2;
    length = n[axis];
    stride = s[axis];
    lines_a = n[a];
    line_step_a = s[a];
    line_step_b = s[b];
    count = n[a] * n[b];
  }
  std::size_t start(std::size_t line) const {
    return (line % lines_a) * line_step_a + (line / lines_a) * line_step_b;
  }
};

double mean_spacing(const Geometry& g) {
  return (g.spacing_mm.x + g.spacing_mm.y + g.spacing_mm.z) / 3.0;
}

// Solves (I - Δ_c) x = rhs along one line, Δ_c the 1D Laplacian whose edge between voxels i
// and i + 1 has weight coupling[i] (0 cuts the line there; the ends are Neumann, so each
// piece is too): rhs is read `stride` apart, x is contiguous, `scratch` holds the eliminated
// super-diagonal (Thomas algorithm).
void solve_line(const glm::vec3* rhs, std::size_t stride, glm::vec3* x, std::size_t n,
                const float* coupling, std::vector<float>& scratch) {
  if (n == 1) {
    x[0] = rhs[0];
    return;
  }
  scratch.resize(n);
  auto diagonal = [&](std::size_t i) {
    return 1.0f + (i > 0 ? coupling[i - 1] : 0.0f) + (i + 1 < n ? coupling[i] : 0.0f);
  };
  // Forward elimination: row i becomes x_i + scratch[i] x_{i+1} = x_i (stored in x).
  float pivot = diagonal(0);
  scratch[0] = -coupling[0] / pivot;
  x[0] = rhs[0] / pivot;
  for (std::size_t i = 1; i < n; ++i) {
    pivot = diagonal(i) + coupling[i - 1] * scratch[i - 1];
    scratch[i] = i + 1 < n ? -coupling[i] / pivot : 0.0f;
    x[i] = (rhs[i * stride] + coupling[i - 1] * x[i - 1]) / pivot;
  }
  for (std::size_t i = n - 1; i-- > 0;) x[i] -= scratch[i] * x[i + 1];
}

// AOS weight of one axis: each of the three axes takes three times the step.
float aos_coupling(const Geometry& g, int axis, double alpha) {
  const double h = g.spacing_mm[axis] / mean_spacing(g);
  return float(3.0 * alpha / (h * h));
}

template <typename T>
void convolve_axis(volume::Volume<T>& volume, int axis, const std::vector<float>& kernel,
                   unsigned threads) {
  const Lines lines(volume.geometry, axis);
  const int radius = int(kernel.size() / 2);
  const int n = int(lines.length);
  tidal::parallel_for(lines.count, threads, [&](std::size_t begin, std::size_t end) {
    std::vector<T> line(lines.length);
    for (std::size_t l = begin; l < end; ++l) {
      T* data = volume.voxels.data() + lines.start(l);
      for (int i = 0; i < n; ++i) line[i] = data[i * lines.stride];
      for (int i = 0; i < n; ++i) {
        T sum{};
        for (int t = -radius; t <= radius; ++t)
          sum += line[std::clamp(i + t, 0, n - 1)] * kernel[t + radius];
        data[i * lines.stride] = sum;
      }
    }
  });
}

std::vector<float> gaussian_kernel(double sigma_voxels) {
  const int radius = std::max(1, int(std::ceil(3.0 * sigma_voxels)));
  std::vector<float> kernel(2 * radius + 1);
  double total = 0;
  for (int t = -radius; t <= radius; ++t)
    total += kernel[t + radius] = float(std::exp(-0.5 * t * t / (sigma_voxels * sigma_voxels)));
  for (float& w : kernel) w = float(w / total);
  return kernel;
}

template <typename T>
void smooth_separable(volume::Volume<T>& volume, const glm::dvec3& sigma_voxels, unsigned threads) {
  for (int axis = 0; axis < 3; ++axis)
    if (sigma_voxels[axis] > 1e-3 && volume.geometry.size[axis] > 1)
      convolve_axis(volume, axis, gaussian_kernel(sigma_voxels[axis]), threads);
}

}  // namespace

void diffuse_semi_implicit(volume::DisplacementField& u, double alpha, unsigned threads) {
  if (alpha <= 0) return;
  const Geometry& g = u.geometry;
  const std::vector<glm::vec3> input = u.voxels;
  std::fill(u.voxels.begin(), u.voxels.end(), glm::vec3(0.0f));
  for (int axis = 0; axis < 3; ++axis) {
    const Lines lines(g, axis);
    const std::vector<float> coupling(lines.length, aos_coupling(g, axis, alpha));
    tidal::parallel_for(lines.count, threads, [&](std::size_t begin, std::size_t end) {
      std::vector<float> scratch;
      std::vector<glm::vec3> solved(lines.length);
      for (std::size_t l = begin; l < end; ++l) {
        const std::size_t start = lines.start(l);
        solve_line(input.data() + start, lines.stride, solved.data(), lines.length, coupling.data(),
                   scratch);
        for (std::size_t i = 0; i < lines.length; ++i)
          u.voxels[start + i * lines.stride] += solved[i] / 3.0f;
      }
    });
  }
}

SlidingBoundary sliding_boundary(const volume::Image& signed_distance_mm, unsigned threads) {
  const Geometry& g = signed_distance_mm.geometry;
  SlidingBoundary boundary{volume::Volume<std::uint8_t>(g), volume::DisplacementField(g),
                           volume::Image(g)};
  const double h = mean_spacing(g);
  const double full_mm = kSlidingFullVoxels * h, blend_mm = kSlidingBlendVoxels * h;
  // The normal is the gradient of the distance map (central differences, one-sided at the
  // border), smoothed over about a voxel so that it turns smoothly along a staircase edge.
  tidal::parallel_for(std::size_t(g.size.z), threads, [&](std::size_t begin, std::size_t end) {
    for (int k = int(begin); k < int(end); ++k)
      for (int j = 0; j < g.size.y; ++j)
        for (int i = 0; i < g.size.x; ++i) {
          const std::size_t n = g.index(i, j, k);
          const float distance_mm = signed_distance_mm.voxels[n];
          boundary.normal.voxels[n] = volume::gradient_xyz(signed_distance_mm, i, j, k);
          boundary.inside.voxels[n] = distance_mm < 0 ? 1 : 0;
          boundary.weight.voxels[n] = float(
              std::clamp((blend_mm - std::abs(distance_mm)) / (blend_mm - full_mm), 0.0, 1.0));
        }
  });
  smooth_separable(boundary.normal, glm::dvec3(1.0), threads);
  for (glm::vec3& n : boundary.normal.voxels) {
    const float length = glm::length(n);
    n = length > 1e-6f ? n / length : glm::vec3(0.0f);
  }
  return boundary;
}

void diffuse_sliding(volume::DisplacementField& u, double alpha, const SlidingBoundary& boundary,
                     unsigned threads) {
  if (alpha <= 0) return;
  const Geometry& g = u.geometry;
  const std::vector<glm::vec3> input = u.voxels;
  std::vector<glm::vec3> tangential(input.size());
  tidal::parallel_for(input.size(), threads, [&](std::size_t begin, std::size_t end) {
    for (std::size_t n = begin; n < end; ++n) {
      const glm::vec3 normal = boundary.normal.voxels[n];
      tangential[n] = input[n] - glm::dot(input[n], normal) * normal;
    }
  });
  // u_new = D(u) + w·(D_cut(u_t) − D(u_t)): the normal part (u − u_t) diffuses across the
  // boundary, the tangential part only within each side where w = 1, plain diffusion where
  // w = 0. D is linear, so D(u_n) + D(u_t) = D(u) saves a solve.
  std::fill(u.voxels.begin(), u.voxels.end(), glm::vec3(0.0f));
  for (int axis = 0; axis < 3; ++axis) {
    const Lines lines(g, axis);
    const float c = aos_coupling(g, axis, alpha);
    const std::vector<float> uncut(lines.length, c);
    tidal::parallel_for(lines.count, threads, [&](std::size_t begin, std::size_t end) {
      std::vector<float> scratch, cut(lines.length);
      std::vector<glm::vec3> solved(lines.length), tangential_cut(lines.length),
          tangential_uncut(lines.length);
      for (std::size_t l = begin; l < end; ++l) {
        const std::size_t start = lines.start(l);
        solve_line(input.data() + start, lines.stride, solved.data(), lines.length, uncut.data(),
                   scratch);
        // A line that does not cross the boundary solves the same system cut or not.
        bool crosses = false;
        for (std::size_t i = 0; i < lines.length; ++i) {
          const std::size_t n = start + i * lines.stride;
          const bool across = i + 1 < lines.length &&
                              boundary.inside.voxels[n] != boundary.inside.voxels[n + lines.stride];
          cut[i] = across ? 0.0f : c;
          crosses = crosses || across;
        }
        if (crosses) {
          solve_line(tangential.data() + start, lines.stride, tangential_cut.data(), lines.length,
                     cut.data(), scratch);
          solve_line(tangential.data() + start, lines.stride, tangential_uncut.data(), lines.length,
                     uncut.data(), scratch);
          for (std::size_t i = 0; i < lines.length; ++i)
            solved[i] += boundary.weight.voxels[start + i * lines.stride] *
                         (tangential_cut[i] - tangential_uncut[i]);
        }
        for (std::size_t i = 0; i < lines.length; ++i)
          u.voxels[start + i * lines.stride] += solved[i] / 3.0f;
      }
    });
  }
}

void smooth_gaussian(volume::DisplacementField& u, double alpha, unsigned threads) {
  if (alpha <= 0) return;
  const Geometry& g = u.geometry;
  const glm::dvec3 sigma = std::sqrt(2.0 * alpha) * mean_spacing(g) / g.spacing_mm;
  smooth_separable(u, sigma, threads);
}

void smooth_gaussian(volume::Image& image, const glm::dvec3& sigma_voxels, unsigned threads) {
  smooth_separable(image, sigma_voxels, threads);
}

}  // namespace tidal::registration
