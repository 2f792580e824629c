#include "services/render/skip_grid.hpp"

#include <algorithm>
#include <cmath>

namespace tidal::services::render {

namespace {

bool block_has_tissue(const volume::Labels& labels, const TransferFunction& look,
                      const glm::ivec3& block) {
  const glm::ivec3 low = glm::max(block * SkipGrid::kBlock - 1, glm::ivec3(0));
  const glm::ivec3 high =
      glm::min(block * SkipGrid::kBlock + SkipGrid::kBlock, labels.geometry.size - 1);
  for (int k = low.z; k <= high.z; ++k)
    for (int j = low.y; j <= high.y; ++j)
      for (int i = low.x; i <= high.x; ++i)
        if (look.at(labels.at(i, j, k)).opacity_mm > 0.0f) return true;
  return false;
}

}  // namespace

SkipGrid build_skip_grid(const volume::Labels& labels, const TransferFunction& look) {
  SkipGrid grid;
  grid.size = (labels.geometry.size + SkipGrid::kBlock - 1) / SkipGrid::kBlock;
  const std::size_t count = std::size_t(grid.size.x) * grid.size.y * grid.size.z;
  grid.distance.assign(count, 255);
  const auto index = [&](int i, int j, int k) {
    return (std::size_t(k) * grid.size.y + j) * grid.size.x + i;
  };
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i)
        if (block_has_tissue(labels, look, {i, j, k})) grid.distance[index(i, j, k)] = 0;
  // Grow by one block a round (a 3×3×3 dilation): what round r reaches is r blocks away.
  for (int round = 1; round < 255; ++round) {
    std::vector<std::uint8_t> next = grid.distance;
    bool grew = false;
    for (int k = 0; k < grid.size.z; ++k)
      for (int j = 0; j < grid.size.y; ++j)
        for (int i = 0; i < grid.size.x; ++i) {
          if (grid.distance[index(i, j, k)] != 255) continue;
          for (int dk = -1; dk <= 1 && next[index(i, j, k)] == 255; ++dk)
            for (int dj = -1; dj <= 1; ++dj)
              for (int di = -1; di <= 1; ++di) {
                const glm::ivec3 n(i + di, j + dj, k + dk);
                if (glm::any(glm::lessThan(n, glm::ivec3(0))) ||
                    glm::any(glm::greaterThanEqual(n, grid.size)))
                  continue;
                if (grid.distance[index(n.x, n.y, n.z)] < round) {
                  next[index(i, j, k)] = std::uint8_t(round);
                  grew = true;
                }
              }
        }
    grid.distance = std::move(next);
    if (!grew) break;
  }
  return grid;
}

int dilation_blocks(double max_displacement_mm, const volume::Geometry& ct) {
  if (!(max_displacement_mm > 0)) return 0;
  const double block_mm =
      SkipGrid::kBlock * std::min({ct.spacing_mm.x, ct.spacing_mm.y, ct.spacing_mm.z});
  return std::min(255, int(std::ceil(max_displacement_mm / block_mm)));
}

}  // namespace tidal::services::render
