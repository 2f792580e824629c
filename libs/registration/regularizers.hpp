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

// Separable Gaussian smoothing of standard deviation sqrt(2 α) voxels (border voxels repeat).
void smooth_gaussian(volume::DisplacementField& u, double alpha, unsigned threads = 0);

// A Gaussian on a scalar image, standard deviation in voxels along i, j, k (for the pyramid).
void smooth_gaussian(volume::Image& image, const glm::dvec3& sigma_voxels, unsigned threads = 0);

}  // namespace tidal::registration
