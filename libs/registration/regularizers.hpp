// The smoothing steps of the variational registration (ARCHITECTURE §1, equations 1 and 3).
// Both act on a displacement field in place and share one weight α: the diffusion time of one
// step, in voxels² (spacing relative to the mean spacing, so anisotropic grids diffuse
// evenly in mm). A Gaussian of variance 2α is what the heat equation gives after that time,
// so `diffusive` and `gaussian` at the same α smooth about equally.
// `threads` 0: one per core. Neither throws nor keeps state.
#pragma once

#include <glm/glm.hpp>

#include "volume/volume.hpp"

namespace tidal::registration {

// One semi-implicit step of diffusion, (I - α Δ) u_new = u with Neumann borders, solved by
// additive operator splitting (Weickert 1998): u_new = 1/3 Σ_d (I - 3 α Δ_d)⁻¹ u, each
// (I - 3 α Δ_d)⁻¹ a tridiagonal solve (Thomas algorithm) along every line of axis d.
// Unconditionally stable for any α ≥ 0.
void diffuse_semi_implicit(volume::DisplacementField& u, double alpha, unsigned threads = 0);

// The sliding regulariser's view of a region whose boundary slides (the lungs along the chest
// wall), on one grid.
struct SlidingBoundary {
  volume::Volume<std::uint8_t> inside;  // 1 in the region
  volume::DisplacementField normal;     // unit normal of the boundary nearest each voxel
  volume::Image weight;                 // 1 near the boundary, 0 from kSlidingBlendVoxels off
};

// Where the sliding step holds fully (up to kSlidingFullVoxels mean spacings from the
// boundary) and where it has turned into plain diffusion (kSlidingBlendVoxels), linear in
// between. Plain diffusion of the tangential part carries a jump about 0.57^d (α = 1, d in
// voxels) into a voxel d from it, so 4 voxels leave ~10 % of what diffusion would; the normals
// of a distance map's ridges, deeper inside, do not matter beyond 8.
inline constexpr double kSlidingFullVoxels = 4.0;
inline constexpr double kSlidingBlendVoxels = 8.0;

// The region's boundary from its signed distance map (mm, negative inside, as
// motion::signed_distance_mm gives): the normal is the map's gradient, smoothed over a voxel.
SlidingBoundary sliding_boundary(const volume::Image& signed_distance_mm, unsigned threads = 0);

// One semi-implicit step of sliding-motion diffusion (Schmidt-Richberg et al. 2012): the
// normal part (u·n)n of u diffuses everywhere, as in diffuse_semi_implicit(); the tangential
// rest diffuses only within each side of the boundary (an AOS line is cut where it crosses),
// blended with plain diffusion by `boundary.weight`. So the tangential part may jump at the
// boundary and the normal part stays continuous. Same α and stability as
// diffuse_semi_implicit(), which it equals where the weight is 0.
void diffuse_sliding(volume::DisplacementField& u, double alpha, const SlidingBoundary& boundary,
                     unsigned threads = 0);

// Separable Gaussian smoothing of standard deviation sqrt(2 α) voxels (border voxels repeat).
void smooth_gaussian(volume::DisplacementField& u, double alpha, unsigned threads = 0);

// A Gaussian on a scalar image, standard deviation in voxels along i, j, k (for the pyramid).
void smooth_gaussian(volume::Image& image, const glm::dvec3& sigma_voxels, unsigned threads = 0);

}  // namespace tidal::registration
