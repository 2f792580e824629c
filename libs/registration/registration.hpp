// Dense variational registration (ARCHITECTURE §1, equations 1 and 3): for a fixed image F and
// a moving image M, the displacement u on F's grid that minimises D[F, M∘(id + u)] + α·R(u),
// in the manner of ITK's VariationalRegistration (Werner, Schmidt-Richberg, Ehrhardt): each
// iteration takes a force step that lowers D, smooths it, composes it with the field and
// smooths the field (regularizers.hpp), coarse to fine over a pyramid. u maps x to x + u(x)
// (mm, LPS), as in libs/motion: warping M by the result gives an image that looks like F.
// Any thread may call; nothing is kept between calls. `threads` 0: one per core.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "base/error.hpp"
#include "volume/volume.hpp"

namespace tidal::registration {

// Input registration cannot work with: an unusable grid, voxels that do not fit it, values
// that are not finite, an image of one voxel or constant intensity (nothing to match); two
// images on different intensity scales (their 1st or 99th percentiles apart by more than 30 %
// of the wider 1st–99th percentile range: a CT in HU against an image in [0, 1] or an MR-like
// range); a fixed image of which less than 25 % lies inside the moving image's box; a mask
// that is empty, not on the fixed grid, or (the sliding mask) covers everything.
struct RegistrationError : Error {
  using Error::Error;
};

enum class Metric {
  ssd,  // mean of (F - M∘φ)²; demons force (F - W)∇/(|∇|² + (F - W)²/h²), h the mean spacing
  nssd,  // the same over the variance of F (the paper's D_NSSD); its gradient as force, at a
         // step fixed per level from the first force. No step goes beyond half a voxel.
};
enum class Regularizer {
  diffusive,  // semi-implicit diffusion step (AOS)
  gaussian,   // Gaussian smoothing of the field
  sliding,    // diffusion that lets the field slide along the boundary of Options::sliding_mask
};

// Parses "ssd" / "nssd" and "diffusive" / "gaussian" / "sliding"; throws
// std::invalid_argument otherwise.
Metric parse_metric(const std::string& name);
Regularizer parse_regularizer(const std::string& name);
const char* name_of(Metric metric);
const char* name_of(Regularizer regularizer);

struct Progress {
  int level = 0;   // 0 is the finest
  int levels = 1;  // in the pyramid
  int iteration = 0;
  glm::ivec3 size{0};  // this level's grid
  double metric = 0;   // the distance term before this iteration's step
};

struct Options {
  Metric metric = Metric::ssd;
  Regularizer regularizer = Regularizer::diffusive;
  // Regularisation weight: the diffusion time in voxels² (regularizers.hpp) of the field's
  // smoothing at every iteration; the same meaning for every regulariser and at every level.
  double alpha = 0.5;
  // The same for the update's smoothing before it is composed (fluid-like). It does not bias
  // where the field settles, so it is stronger than α: on the 128³ phantom 2 gave 0.48 mm
  // against 0.53 mm at 0.5 (docs/registration.md).
  double update_alpha = 2.0;
  int levels = 5;               // pyramid levels, each half the resolution of the one below
  int max_iterations = 500;     // per level; the stopping rule usually ends a level sooner
  int stop_window = 10;         // stop when the metric fell by less than
  double stop_relative = 1e-3;  // this fraction over the last stop_window iterations
  // For Regularizer::sliding: 1 inside the region whose boundary slides, on the fixed image's
  // grid: the lungs, or better the organs of the pleural and abdominal cavity together, closed
  // by closed_region() (docs/registration.md). Required for sliding, else RegistrationError.
  volume::Volume<std::uint8_t> sliding_mask;  // == motion::Mask
  // Where the distance term counts (1), e.g. the body, on the fixed image's grid; empty:
  // everywhere.
  volume::Volume<std::uint8_t> metric_mask;
  unsigned threads = 0;
  std::function<void(const Progress&)> progress;  // after every iteration, if set
};

struct Result {
  volume::DisplacementField field;  // u on the fixed image's grid
  double metric_before = 0;         // D[F, M] and D[F, M∘(id + u)] on the finest grid
  double metric_after = 0;
  int iterations = 0;  // force-and-smoothing steps, over all levels
};

// Registers `moving` to `fixed`; the images may lie on different grids (the moving image is
// sampled in mm, its border continuing past its edge). Throws RegistrationError.
Result register_images(const volume::Image& fixed, const volume::Image& moving,
                       const Options& options = {});

// A region closed by `closing_mm` (dilated, then eroded, by that distance): for a sliding
// mask made of organ labels, the thin layers between the organs that move with them (the
// diaphragm, the mediastinum, which a CT labels as soft tissue) become inside, so that only
// the outer boundary, along the chest and abdominal wall, slides. 0 mm: `region` as it is.
volume::Volume<std::uint8_t> closed_region(const volume::Volume<std::uint8_t>& region,
                                           double closing_mm);

// The distance term between F and an image W on F's grid; with `region` (on F's grid, not
// empty) over its voxels alone.
double metric_value(Metric metric, const volume::Image& fixed, const volume::Image& warped,
                    unsigned threads = 0);
double metric_value(Metric metric, const volume::Image& fixed, const volume::Image& warped,
                    const volume::Volume<std::uint8_t>& region, unsigned threads = 0);

}  // namespace tidal::registration
