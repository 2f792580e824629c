// Displacement-field algebra on the grids of libs/volume: composition, inversion, the
// Jacobian determinant, and warping images and labels. A field u maps x to x + u(x) (mm, LPS)
// and is sampled trilinearly; within half a voxel past its outermost voxel centres its border
// values continue.
// The functions that take `threads` split their work over slices (0: one per core); any
// function may be called from any thread, and none keeps state.
#pragma once

#include <cstddef>
#include <optional>
#include <string>

#include "base/error.hpp"
#include "volume/volume.hpp"

namespace tidal::motion {

// Input the algebra cannot work with: an unusable grid, voxels that do not fit their grid,
// non-finite values. Grids may differ between the inputs of one function.
struct FieldError : Error {
  using Error::Error;
};

// The first voxel (in memory order) holding NaN or infinity, if any.
std::optional<glm::ivec3> find_non_finite(const volume::DisplacementField& field);
std::optional<glm::ivec3> find_non_finite(const volume::Image& image);
// Throws FieldError naming `what` if the grid is unusable or a value is not finite.
void require_usable(const volume::DisplacementField& field, const std::string& what);

// (u∘w)(x) = w(x) + u(x + w(x)): first w, then u. The result lies on w's grid; u may lie on
// another grid, and beyond it (further than half a voxel) u is 0, as in ITK's and plastimatch's
// displacement-field transforms. This is plastimatch's `compose w u`, to float rounding.
volume::DisplacementField compose(const volume::DisplacementField& u,
                                  const volume::DisplacementField& w, unsigned threads = 0);

struct InverseOptions {
  int max_iterations = 100;    // fixed-point iterations at most
  double tolerance_mm = 1e-3;  // stop when no voxel's inverse moves by more than this
  unsigned threads = 0;
};

// How far v is from inverting u: |u(x + v(x)) + v(x)| over v's voxels, with u extended as in
// invert() (so, beyond u's grid, not quite |(u∘v)(x)|).
struct InverseConsistency {
  double mean_mm = 0;
  double max_mm = 0;
  // Voxels off by more than kInconsistentMm: where the map folds or tears (the lungs sliding
  // along the chest wall), so that no inverse exists and the iteration cannot settle.
  std::size_t inconsistent_voxels = 0;
};
// A tenth of a millimetre: far below a voxel, far above the iteration's tolerance.
inline constexpr double kInconsistentMm = 0.1;

struct Inverse {
  volume::DisplacementField field;  // v on u's grid, so that x + v(x) + u(x + v(x)) ≈ x
  int iterations = 0;
  bool converged = false;  // reached tolerance_mm within max_iterations
  // Stopped early: for kStalledIterations iterations no further voxel settled. The voxels left
  // lie where the map folds or tears, where no inverse exists.
  bool stalled = false;
  InverseConsistency error;
};

inline constexpr int kStalledIterations = 10;

// The inverse v of u by the fixed-point iteration v(x) ← -u(x + v(x)), in which u's border
// values continue beyond its grid (so that near the border, where the inverse reaches out of
// the grid, the iteration settles rather than jumping between u = 0 and u ≠ 0); it converges where
// the map x ↦ x + u(x) folds nowhere and u changes by less than a voxel per voxel. Returns
// the result after the last iteration with its inverse-consistency error whether or not it
// converged; the caller decides whether the error is small enough.
Inverse invert(const volume::DisplacementField& u, const InverseOptions& options = {});

InverseConsistency inverse_consistency(const volume::DisplacementField& u,
                                       const volume::DisplacementField& v, unsigned threads = 0);

struct JacobianDeterminant {
  volume::Image determinant;  // det(I + ∂u/∂x) per voxel, on u's grid
  double min = 0;
  double max = 0;
  std::size_t folded_voxels = 0;  // determinant ≤ 0: the map folds or tears there
  double folded_fraction = 0;
};

// The Jacobian determinant of x ↦ x + u(x), by central differences in physical space (one-sided
// at the border; spacing and direction honoured). Exact for affine maps up to the float
// rounding of u.
JacobianDeterminant jacobian_determinant(const volume::DisplacementField& u, unsigned threads = 0);

// The image seen through the field: out(x) = image(x + u(x)) on u's grid, trilinear, and
// `outside` where x + u(x) leaves the image (further than half a voxel past its border).
volume::Image warp_image(const volume::Image& image, const volume::DisplacementField& u,
                         float outside = 0.0f, unsigned threads = 0);

// The same for a label map, by nearest voxel; 0 (background) outside.
volume::Labels warp_labels(const volume::Labels& labels, const volume::DisplacementField& u,
                           unsigned threads = 0);

// The same two with the input's border voxels continuing beyond it, for a patient who goes on
// past the edge of the scan: where breathing pulls tissue in from outside the field of view,
// the edge of the scan shows instead of a band of air.
volume::Image warp_image_extending(const volume::Image& image, const volume::DisplacementField& u,
                                   unsigned threads = 0);
volume::Labels warp_labels_extending(const volume::Labels& labels,
                                     const volume::DisplacementField& u, unsigned threads = 0);

}  // namespace tidal::motion
