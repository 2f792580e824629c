// Scores for every step of the method against a known truth (ARCHITECTURE §1, evaluation):
// the error of a displacement field inside a region, and the overlap (DICE) of label maps.
// Used by `tidal model eval`, `tidal register`'s reports and bench/registration, so that every
// number Tidal prints about accuracy is computed one way. Nothing here throws but the
// grid checks (std::invalid_argument); nothing keeps state.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "volume/volume.hpp"

namespace tidal::motion {

// A region of a grid: 1 inside, 0 outside.
using Mask = volume::Volume<std::uint8_t>;

// The voxels whose label is one of `ids`.
Mask label_mask(const volume::Labels& labels, std::span<const std::int32_t> ids);

// Signed Euclidean distance in mm to the other side of `region`'s boundary, between voxel
// centres (exact, separable transform of Felzenszwalb & Huttenlocher): −(distance to the
// nearest outside voxel) inside, +(distance to the nearest inside voxel) outside. A voxel next
// to the boundary is one spacing away. An empty or full region gives +∞ or −∞ everywhere.
volume::Image signed_distance_mm(const Mask& region);

// The voxels within `distance_mm` of the boundary of `region`, on either side: the band
// where sliding motion matters (|signed_distance_mm| ≤ distance_mm).
Mask boundary_band(const Mask& region, double distance_mm);

// Voxels in both masks.
Mask intersection(const Mask& a, const Mask& b);

struct ErrorStats {
  double mean_mm = 0;
  double p95_mm = 0;  // the 95th percentile (nearest rank)
  double max_mm = 0;
  std::size_t voxels = 0;  // in the region; 0 leaves the statistics 0
};

// |estimate(x) − truth(x)| over the voxels of `region`. All three on one grid, else
// std::invalid_argument naming the two grids.
ErrorStats field_error(const volume::DisplacementField& estimate,
                       const volume::DisplacementField& truth, const Mask& region);

// |u(x)| over the voxels of `region`: the motion an error is to be read against.
ErrorStats field_magnitude(const volume::DisplacementField& u, const Mask& region);

// 2|A ∩ B| / (|A| + |B|) of the voxels labelled with one of `ids` in each map; 1 when both
// are empty. Same grid, else std::invalid_argument.
double dice(const volume::Labels& a, const volume::Labels& b, std::span<const std::int32_t> ids);

}  // namespace tidal::motion
