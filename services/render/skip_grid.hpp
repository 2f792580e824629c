// Empty-space skipping: the reference CT cut into blocks of 8³ voxels, and per block whether a
// ray may jump over it. A straight ray's sample reads where it is, so it skips blocks without
// tissue. A bent ray's sample at x reads x + u(x), so for a field a block is skipped only if no
// tissue lies anywhere its samples can read: the block moved by every displacement the field
// takes over it (the range of u per axis over the block, from the field's bricks, found once per
// field). The jump keeps every other sample where the naive ray has it: the picture is the same.
//
//   const SkipGrid grid = build_skip_grid(labels, look);          // per look
//   const DisplacementBricks bricks = displacement_bricks(field);  // per field, one pass
//   const std::vector<std::uint8_t> skip = empty_blocks(grid, ct.geometry, bricks);
//
// Plain data and functions: any thread.
#pragma once

#include <cstdint>
#include <vector>

#include "services/render/transfer.hpp"
#include "volume/displaced.hpp"
#include "volume/volume.hpp"

namespace tidal::services::render {

struct SkipGrid {
  static constexpr int kBlock = 8;   // voxels per block edge
  glm::ivec3 size{0};                // blocks along i, j, k
  std::vector<std::uint8_t> tissue;  // per block, i fastest: 1 where it holds tissue

  std::size_t index(int i, int j, int k) const {
    return (std::size_t(k) * size.y + j) * size.x + i;
  }
  // Whether any block in low … high (inclusive, clamped into the grid) holds tissue.
  bool any_tissue(glm::ivec3 low, glm::ivec3 high) const;

  std::vector<std::uint32_t> tissue_below;  // summed-area table, (size + 1)³, for any_tissue
};

// Block b covers voxel centres b·8 … b·8 + 7 (CT ijk b·8 − 0.5 up to b·8 + 7.5); it holds tissue
// if any label within one voxel of them has an opacity.
SkipGrid build_skip_grid(const volume::Labels& labels, const TransferFunction& look);

// The range of a field's displacement (mm, LPS, per axis) over bricks of 4³ of its voxels.
struct DisplacementBricks {
  static constexpr int kBrick = 4;  // field voxels per brick edge
  volume::Geometry field;           // the field's grid
  glm::ivec3 size{0};               // bricks along i, j, k
  std::vector<glm::vec3> low, high;
};
// One pass over the field; an empty view gives u = 0 everywhere.
DisplacementBricks displacement_bricks(const volume::DisplacementView& field);

// Per block of `grid` (i fastest): 1 where a bent ray's samples in it can read no tissue, for the
// field of `bricks` (u trilinear, border voxels repeating, as volume/displaced.hpp samples it).
std::vector<std::uint8_t> empty_blocks(const SkipGrid& grid, const volume::Geometry& ct,
                                       const DisplacementBricks& bricks);

}  // namespace tidal::services::render
