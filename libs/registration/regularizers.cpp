#include "registration/regularizers.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "motion/parallel.hpp"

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

// Solves (I - c Δ) x = rhs along one line, Δ the 1D Laplacian with mirrored (Neumann) ends;
// rhs is read `stride` apart, x is contiguous, `scratch` holds the eliminated super-diagonal.
void solve_line(const glm::vec3* rhs, std::size_t stride, glm::vec3* x, std::size_t n, float c,
                std::vector<float>& scratch) {
  if (n == 1) {
    x[0] = rhs[0];
    return;
  }
  scratch.resize(n);
  auto diagonal = [&](std::size_t i) { return 1.0f + (i == 0 || i == n - 1 ? c : 2.0f * c); };
  // Forward elimination: row i becomes x_i + scratch[i] x_{i+1} = x_i (stored in x).
  float pivot = diagonal(0);
  scratch[0] = -c / pivot;
  x[0] = rhs[0] / pivot;
  for (std::size_t i = 1; i < n; ++i) {
    pivot = diagonal(i) + c * scratch[i - 1];
    scratch[i] = -c / pivot;
    x[i] = (rhs[i * stride] + c * x[i - 1]) / pivot;
  }
  for (std::size_t i = n - 1; i-- > 0;) x[i] -= scratch[i] * x[i + 1];
}

template <typename T>
void convolve_axis(volume::Volume<T>& volume, int axis, const std::vector<float>& kernel,
                   unsigned threads) {
  const Lines lines(volume.geometry, axis);
  const int radius = int(kernel.size() / 2);
  const int n = int(lines.length);
  motion::parallel_for(lines.count, threads, [&](std::size_t begin, std::size_t end) {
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
    const double h = g.spacing_mm[axis] / mean_spacing(g);
    const float c = float(3.0 * alpha / (h * h));  // AOS: each axis takes three times the step
    const Lines lines(g, axis);
    motion::parallel_for(lines.count, threads, [&](std::size_t begin, std::size_t end) {
      std::vector<float> scratch;
      std::vector<glm::vec3> solved(lines.length);
      for (std::size_t l = begin; l < end; ++l) {
        const std::size_t start = lines.start(l);
        solve_line(input.data() + start, lines.stride, solved.data(), lines.length, c, scratch);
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
