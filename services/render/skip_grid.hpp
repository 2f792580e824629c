// Empty-space skipping: a coarse grid of blocks of the reference CT, each holding its
// Chebyshev distance (in blocks) to the nearest block where the transfer function sees any
// tissue. A ray sample at x reads x + u(x), so a block is empty for a field only if it lies
// farther than the field's largest displacement from tissue: the shader skips a block whose
// distance exceeds dilation_blocks(max |u|). Skipping keeps every sample where the naive ray
// has it, so the picture is the same.
#pragma once

#include <cstdint>
#include <vector>

#include "services/render/transfer.hpp"
#include "volume/volume.hpp"

namespace tidal::services::render {

struct SkipGrid {
  static constexpr int kBlock = 8;     // voxels per block edge
  glm::ivec3 size{0};                  // blocks along i, j, k
  std::vector<std::uint8_t> distance;  // per block, i fastest; 255: at least that far

  std::uint8_t at(int i, int j, int k) const {
    return distance[(std::size_t(k) * size.y + j) * size.x + i];
  }
};

// Block b covers voxel centres b·8 … b·8 + 7; it holds tissue if any label within one voxel
// of them has an opacity.
SkipGrid build_skip_grid(const volume::Labels& labels, const TransferFunction& look);

// The blocks a displacement of `max_displacement_mm` can reach across on the CT's grid.
int dilation_blocks(double max_displacement_mm, const volume::Geometry& ct);

}  // namespace tidal::services::render
