#include "services/render/skip_grid.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

namespace tidal::services::render {

namespace {

constexpr int kBlock = SkipGrid::kBlock;
constexpr int kBrick = DisplacementBricks::kBrick;

bool block_has_tissue(const volume::Labels& labels, const TransferFunction& look,
                      const glm::ivec3& block) {
  const glm::ivec3 low = glm::max(block * kBlock - 1, glm::ivec3(0));
  const glm::ivec3 high = glm::min(block * kBlock + kBlock, labels.geometry.size - 1);
  for (int k = low.z; k <= high.z; ++k)
    for (int j = low.y; j <= high.y; ++j)
      for (int i = low.x; i <= high.x; ++i)
        if (look.at(labels.at(i, j, k)).opacity_mm > 0.0f) return true;
  return false;
}

struct Range {
  glm::dvec3 low, high;
};

// The range of u (mm) over the CT ijk box low … high: the field's voxels that trilinear
// interpolation reads anywhere in it, through the bricks that hold them. Nothing when the range
// is not finite (an infinite u, a grid of zero spacing). A NaN u drops out of the bricks (std::min
// keeps the other value), so a block is judged by the field's numbers around it.
std::optional<Range> displacement_over(const DisplacementBricks& bricks, const volume::Geometry& ct,
                                       const glm::dvec3& low, const glm::dvec3& high) {
  glm::dvec3 field_low(std::numeric_limits<double>::infinity()), field_high(-field_low);
  for (int corner = 0; corner < 8; ++corner) {
    const glm::dvec3 ijk((corner & 1) ? high.x : low.x, (corner & 2) ? high.y : low.y,
                         (corner & 4) ? high.z : low.z);
    const glm::dvec3 in_field = bricks.field.to_ijk(ct.to_xyz(ijk));
    field_low = glm::min(field_low, in_field);
    field_high = glm::max(field_high, in_field);
  }
  const auto finite = [](const glm::dvec3& v) {
    return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
  };
  if (!finite(field_low) || !finite(field_high)) return std::nullopt;  // a broken grid
  // A voxel's floor and the next, with a hundredth of a voxel for the GPU's float texture
  // coordinates; border voxels repeat outside.
  const glm::dvec3 last(bricks.field.size - 1);
  const glm::ivec3 first_voxel(glm::clamp(glm::floor(field_low - 0.01), glm::dvec3(0.0), last));
  const glm::ivec3 last_voxel(
      glm::clamp(glm::floor(field_high + 0.01) + 1.0, glm::dvec3(0.0), last));
  Range range{glm::dvec3(std::numeric_limits<double>::infinity()),
              glm::dvec3(-std::numeric_limits<double>::infinity())};
  const glm::ivec3 from = first_voxel / kBrick, to = last_voxel / kBrick;
  for (int k = from.z; k <= to.z; ++k)
    for (int j = from.y; j <= to.y; ++j)
      for (int i = from.x; i <= to.x; ++i) {
        const std::size_t b = (std::size_t(k) * bricks.size.y + j) * bricks.size.x + i;
        range.low = glm::min(range.low, glm::dvec3(bricks.low[b]));
        range.high = glm::max(range.high, glm::dvec3(bricks.high[b]));
      }
  if (!finite(range.high - range.low)) return std::nullopt;
  return range;
}

}  // namespace

bool SkipGrid::any_tissue(glm::ivec3 low, glm::ivec3 high) const {
  low = glm::max(low, glm::ivec3(0));
  high = glm::min(high, size - 1) + 1;  // the table's corners are one past
  if (glm::any(glm::greaterThanEqual(low, high))) return false;
  const auto sum = [&](int i, int j, int k) {
    return std::int64_t(tissue_below[(std::size_t(k) * (size.y + 1) + j) * (size.x + 1) + i]);
  };
  const std::int64_t count = sum(high.x, high.y, high.z) - sum(low.x, high.y, high.z) -
                             sum(high.x, low.y, high.z) - sum(high.x, high.y, low.z) +
                             sum(low.x, low.y, high.z) + sum(low.x, high.y, low.z) +
                             sum(high.x, low.y, low.z) - sum(low.x, low.y, low.z);
  return count > 0;
}

SkipGrid build_skip_grid(const volume::Labels& labels, const TransferFunction& look) {
  SkipGrid grid;
  grid.size = (labels.geometry.size + kBlock - 1) / kBlock;
  grid.tissue.assign(std::size_t(grid.size.x) * grid.size.y * grid.size.z, 0);
  const glm::ivec3 corners = grid.size + 1;
  grid.tissue_below.assign(std::size_t(corners.x) * corners.y * corners.z, 0);
  const auto below = [&](int i, int j, int k) -> std::uint32_t& {
    return grid.tissue_below[(std::size_t(k) * corners.y + j) * corners.x + i];
  };
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i) {
        const bool tissue = block_has_tissue(labels, look, {i, j, k});
        grid.tissue[grid.index(i, j, k)] = tissue;
        below(i + 1, j + 1, k + 1) = tissue + below(i, j + 1, k + 1) + below(i + 1, j, k + 1) +
                                     below(i + 1, j + 1, k) - below(i, j, k + 1) -
                                     below(i, j + 1, k) - below(i + 1, j, k) + below(i, j, k);
      }
  return grid;
}

DisplacementBricks displacement_bricks(const volume::DisplacementView& field) {
  DisplacementBricks bricks;
  if (field.displacement_mm == nullptr) {  // u = 0: one brick of one voxel
    bricks.field.size = bricks.size = glm::ivec3(1);
    bricks.low.assign(1, glm::vec3(0.0f));
    bricks.high = bricks.low;
    return bricks;
  }
  bricks.field = field.geometry;
  const glm::ivec3 n = field.geometry.size;
  bricks.size = (n + kBrick - 1) / kBrick;
  const std::size_t count = std::size_t(bricks.size.x) * bricks.size.y * bricks.size.z;
  bricks.low.assign(count, glm::vec3(std::numeric_limits<float>::infinity()));
  bricks.high.assign(count, -bricks.low[0]);
  for (int k = 0; k < n.z; ++k)
    for (int j = 0; j < n.y; ++j) {
      const std::size_t row =
          (std::size_t(k / kBrick) * bricks.size.y + j / kBrick) * bricks.size.x;
      const float* voxels = field.displacement_mm + 3 * field.geometry.index(0, j, k);
      for (int brick = 0; brick < bricks.size.x; ++brick) {  // a brick's row of voxels at once
        glm::vec3& low = bricks.low[row + std::size_t(brick)];
        glm::vec3& high = bricks.high[row + std::size_t(brick)];
        const int end = std::min(kBrick, n.x - brick * kBrick);
        for (int axis = 0; axis < 3; ++axis) {
          const float* u = voxels + 3 * brick * kBrick + axis;
          float l = low[axis], h = high[axis];
          for (int i = 0; i < end; ++i) l = std::min(l, u[3 * i]), h = std::max(h, u[3 * i]);
          low[axis] = l, high[axis] = h;
        }
      }
    }
  return bricks;
}

std::vector<std::uint8_t> empty_blocks(const SkipGrid& grid, const volume::Geometry& ct,
                                       const DisplacementBricks& bricks) {
  // mm -> CT ijk without the origin, and its entries' magnitudes for a box's half widths.
  glm::dmat3 to_ijk, magnitude;
  for (int axis = 0; axis < 3; ++axis) {
    glm::dvec3 unit(0.0);
    unit[axis] = 1.0;
    to_ijk[axis] = ct.to_ijk(ct.origin_mm + unit);
    magnitude[axis] = glm::abs(to_ijk[axis]);
  }
  // Far enough past the grid that clamping changes no answer, near enough for an int.
  const double outside = double(kBlock) * (std::max({grid.size.x, grid.size.y, grid.size.z}) + 1);
  std::vector<std::uint8_t> empty(grid.tissue.size(), 0);
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i) {
        // The block's samples: CT ijk from b·8 − 0.5 up to (not including) b·8 + 7.5.
        const glm::dvec3 low = glm::dvec3(glm::ivec3(i, j, k) * kBlock) - 0.5;
        const glm::dvec3 high = low + double(kBlock);
        const std::optional<Range> u = displacement_over(bricks, ct, low, high);
        if (!u) continue;  // not finite: never skipped
        const glm::dvec3 centre = to_ijk * (0.5 * (u->low + u->high));
        const glm::dvec3 half = magnitude * (0.5 * (u->high - u->low));
        // The voxels nearest to where they read, and the blocks those lie in.
        const glm::dvec3 first = glm::floor(low + centre - half + 0.5);
        const glm::dvec3 last = glm::ceil(high + centre + half + 0.5) - 1.0;
        const auto block_of = [&](const glm::dvec3& voxel) {
          return glm::ivec3(glm::floor(glm::clamp(voxel, -outside, outside) / double(kBlock)));
        };
        empty[grid.index(i, j, k)] = !grid.any_tissue(block_of(first), block_of(last));
      }
  return empty;
}

}  // namespace tidal::services::render
