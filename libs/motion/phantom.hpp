// A digital thorax–abdomen phantom that breathes by a known law, so that every later step
// (registration, model fit, transfer to a new patient) can be measured in millimetres.
//
// The anatomy is analytic: each organ is a signed distance (mm, negative inside) in the
// reference anatomy, which is the patient at maximum inhalation. Edges are blurred over one
// voxel as a CT's point-spread function would (partial volume), so that trilinear sampling of
// a voxel image is close to the analytic truth.
//
// The motion is a displacement field u(x; v, v') in the convention of ARCHITECTURE §1: x is
// where a point is seen at breathing state (v, v'), x + u(x) is where the same tissue lies in
// the reference. A phase image is therefore I(x) = I_ref(x + u(x)), evaluated analytically
// (no resampling blur). CT noise is a fixed white-noise lattice on the reference voxels, read
// by trilinear interpolation at x + u(x): the phase's noise is the reference's noise carried
// by the same motion, so warping the reference image by the true field reproduces a phase
// image up to the interpolation error of the (partial-volume) anatomy alone.
//
// That ideal scanner (the default) commits the "inverse crime" on purpose: noise becomes
// texture that moves with the ground truth, which favours dense SSD. Scanner::clinical()
// images the same patient as a real 4D CT does: noise drawn anew for every phase, lung
// parenchyma whose density follows its local volume change, a slice profile along z as long
// as the slice, and optionally slabs of slices sorted into the wrong phase.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "motion/breathing_state.hpp"
#include "volume/volume.hpp"

namespace tidal::motion {

// Label ids of every phantom: fixed, written to labels.json. 0 is air outside the body.
enum class Tissue : std::int32_t {
  background = 0,
  body = 1,  // skin, fat, muscle, mediastinum, bowel: soft tissue no other label claims
  lung_left = 2,
  lung_right = 3,
  liver = 4,
  tumour = 5,
  ribs = 6,   // ribs and costal cartilage
  spine = 7,  // vertebrae, discs and the spinal canal
  heart = 8,
  kidney_left = 9,
  kidney_right = 10,
  spleen = 11,
  stomach = 12,
  aorta = 13,
  sternum = 14,
};

struct TissueName {
  Tissue tissue;
  std::string_view name;
};
// Every label with its name, in id order.
std::span<const TissueName> tissue_names();

// The shape of one patient, in mm in the reference anatomy (LPS: +x left, +y posterior,
// +z superior; the body's axis is x = y = 0).
struct Anatomy {
  double body_half_width_mm = 165;  // lateral half-axis of the body's cross-section
  double body_half_depth_mm = 118;  // anterior-posterior half-axis
  double fat_mm = 15;               // subcutaneous fat
  double chest_wall_mm = 14;        // muscle and ribs between the fat and the pleura
  double lung_apex_z_mm = 150;      // top of the pleural cavity: with the domes, the lung volume
  double dome_right_z_mm = 15;      // top of the right diaphragm dome
  double dome_left_below_right_mm = 15;  // the left dome sits lower (the heart rests on it)
  double spine_y_mm = 52;                // centre of the vertebral bodies
  double heart_scale = 1.0;
  double liver_scale = 1.0;
  glm::dvec3 liver_shift_mm{0.0};
  glm::dvec3 tumour_centre_mm{-60, 0, -45};  // inside the right liver lobe
  double tumour_radius_mm = 14;
  double kidney_z_mm = -115;  // centre of the left kidney; the right one sits 12 mm lower
  double noise_hu = 18;       // standard deviation of the CT noise
};

// How one patient breathes: the spirometry signal and how tissue follows it.
struct Breathing {
  double tidal_volume_ml = 650;      // mean depth of a breath
  double period_s = 4.2;             // mean length of a breath
  double amplitude_variation = 0.2;  // breath-to-breath depth, relative (slow, seeded)
  double period_variation = 0.12;    // breath-to-breath length, relative
  double drift_ml_min = 30;          // baseline drift of the spirometer's zero
  double inhale_fraction = 0.4;      // inhalation is shorter than exhalation
  double diaphragm_mm = 22;          // cranio-caudal excursion of the domes per tidal volume
  double nonlinearity = 0.28;        // excursion ∝ s + nonlinearity·s² (s in tidal volumes)
  double hysteresis = 0.15;     // extra excursion per peak flow: inhale and exhale paths differ
  double abdomen_ap_mm = 8;     // anterior motion of the abdomen per tidal volume
  double hysteresis_ap_mm = 3;  // anterior motion per peak flow (opens the loop in AP)
  double chest_wall_mm = 4;     // anterior and lateral motion of the ribs per tidal volume
  double rib_rise_mm = 3;       // cranial motion of the anterior ribs per tidal volume
};

struct Patient {
  std::uint64_t seed = 1;  // also seeds the texture, the noise and the breathing signal
  Anatomy anatomy;
  Breathing breathing;

  // A plausible, different patient for every seed.
  static Patient from_seed(std::uint64_t seed);
};

// The patient's spirometry signal v(t): varying depth and length of breaths, baseline drift.
class SpirometrySignal {
 public:
  explicit SpirometrySignal(const Patient& patient);
  double volume_ml(double time_s) const;
  double flow_ml_s(double time_s) const;  // dv/dt
  BreathingState at(double time_s) const { return {volume_ml(time_s), flow_ml_s(time_s)}; }
  // Breathing cycles since t = 0 (grows by 1 per breath; end of inhalation at n + fraction).
  double cycles(double time_s) const;
  // The time at which cycles() reaches `cycle` (cycles() increases strictly).
  double time_of_cycle(double cycle) const;
  const Breathing& breathing() const { return breathing_; }

 private:
  struct Wave {
    double amplitude, angular_hz, phase;
  };
  static double sum(const std::vector<Wave>& waves, double time_s);
  Breathing breathing_;
  std::vector<Wave> depth_;   // relative depth variation
  std::vector<Wave> length_;  // breath-length variation, integrated into cycles()
  std::vector<Wave> drift_;   // slow wander of the baseline, ml
};

struct PhaseSample {
  int phase = 0;
  double time_s = 0;
  BreathingState state;
};

// A 4D CT acquisition: `phases` states evenly spaced over one breathing cycle starting at end
// of inhalation (phase 0, the 0 % of a 4D CT protocol), and the reference phase: the one of
// maximum volume.
struct Acquisition {
  std::vector<PhaseSample> phases;
  int reference = 0;
};
// The first full cycle that ends of inhalation after `after_s`.
Acquisition acquire_cycle(const SpirometrySignal& signal, int phases, double after_s = 10.0);

// How the phases are imaged (docs/phantom.md, "Realism"). The defaults are the ideal scanner.
struct Scanner {
  // false: the reference's noise carried by the motion; true: every phase image gets noise of
  // its own, white and independent of the motion, as every acquisition of a real scanner does.
  bool noise_per_phase = false;
  double noise_hu = 0;  // standard deviation; 0: the patient's own (Anatomy::noise_hu)
  // Lung parenchyma as dense as its air content makes it: HU + 1000 scales with the local
  // volume change det(I + ∂u/∂x) of the motion, so the lungs are denser at exhalation.
  bool lung_density_follows_volume = false;
  // Width in mm of the slice sensitivity profile along z, a box (partial volume over the
  // slice); 0: partial volume over one voxel alone, the same along every axis.
  double slice_thickness_mm = 0;

  static Scanner ideal() { return {}; }
  // Independent noise of σ 20 HU, lung density following the motion, slices as thick as
  // `grid`'s z spacing (contiguous slices, as DIR-Lab's 2.5 mm).
  static Scanner clinical(const volume::Geometry& grid);
  bool is_ideal() const {
    return !noise_per_phase && !lung_density_follows_volume && slice_thickness_mm == 0;
  }
};

// A 4D CT sorting artefact: slices first_slice … last_slice (k indices, inclusive) of a phase
// image were acquired while the patient breathed at `state`, another phase's. The phase's
// true field and labels in those slices are that state's too: they say what the image shows.
struct MisSortedSlab {
  int first_slice = 0;
  int last_slice = -1;
  int from_phase = 0;  // the phase whose state the slab shows
  BreathingState state;
  bool contains(int k) const { return k >= first_slice && k <= last_slice; }
};

// Sorting artefacts in `count` phases of `acquisition` (never the reference), drawn from the
// patient's seed: in each, one slab of slices `slab_mm` thick (a cine 4D CT's detector
// coverage) placed where the lower lungs and the domes move, showing a neighbouring phase. One
// entry per phase, empty where the phase is sorted right.
std::vector<std::optional<MisSortedSlab>> mis_sorted_slabs(const Patient& patient,
                                                           const Acquisition& acquisition,
                                                           const volume::Geometry& grid, int count,
                                                           double slab_mm = 40);

// A point of distinctive structure, as a reader would mark it on a CT (a vessel branching, a
// vertebra's corner, a kidney's pole), and where it is seen in every phase.
struct Landmark {
  glm::dvec3 reference_xyz{0.0};     // in the reference, mm
  Tissue tissue = Tissue::body;      // what it lies in (lung_left, liver, spine, ...)
  std::string_view kind;             // "vessel branching", "vertebra corner", ...
  std::vector<glm::dvec3> seen_xyz;  // per phase: the x with x + u(x) = reference_xyz
};

class Phantom {
 public:
  // The patient on `grid` (its CT noise lives on that grid), breathing relative to `reference`
  // (the state of the reference image: maximum inhalation), imaged by `scanner`.
  Phantom(const Patient& patient, const volume::Geometry& grid, BreathingState reference,
          const Scanner& scanner = {});

  struct Point {
    float hu = -1000;
    std::int32_t label = 0;
  };
  // The noise-free reference anatomy at a point (partial volume over one voxel of the grid).
  Point anatomy_at(const glm::dvec3& xyz) const;

  // u(x; v, v'): from where tissue is seen at `state` to where it lies in the reference.
  // Exactly zero at the reference state; zero in the spine; discontinuous in its tangential
  // part at the pleura and the abdominal wall, where the organs slide along the body wall.
  glm::dvec3 displacement(const glm::dvec3& xyz, BreathingState state) const;

  struct Frame {
    volume::Image ct;                 // HU, noise included
    volume::Labels labels;            // ids of Tissue
    volume::DisplacementField field;  // the true u into the reference
  };
  // The patient at `state` on the grid; `threads` 0: one per core. With a `slab`, its slices
  // show the slab's state instead (field and labels included).
  Frame frame(BreathingState state, unsigned threads = 0,
              const MisSortedSlab* slab = nullptr) const;
  // Where the tissue at `reference_xyz` is seen at `state`: the x with x + u(x) =
  // reference_xyz, by the fixed-point iteration x ← reference_xyz − u(x) to 1e-6 mm. With a
  // `slab`, u is the field that phase's image shows (the slab's state in its slices). Empty
  // where no single x exists: the iteration does not settle, or the slab hides the point or
  // shows it twice.
  std::optional<glm::dvec3> seen_at(const glm::dvec3& reference_xyz, BreathingState state,
                                    const MisSortedSlab* slab = nullptr) const;

  // About `count` landmarks, two thirds in the lungs and a fifth in the liver (branchings of
  // vessels at least a voxel wide, 4 mm or more inside the organ), the rest in the body
  // (corners of vertebral bodies, kidney poles, the tumour's centre), all farther than a
  // voxel's diagonal from the sliding interface (where no voxel field holds the motion), each
  // spread out from the others (farthest first), and each found by seen_at in every one of
  // `phases` (with
  // `slabs`: one per phase, or none) at least a voxel inside the grid. Fewer where the
  // anatomy has fewer.
  std::vector<Landmark> landmarks(int count, std::span<const BreathingState> phases,
                                  std::span<const std::optional<MisSortedSlab>> slabs = {}) const;

  // Only the true field (cheaper, for patients whose phase images are not needed).
  volume::DisplacementField field(BreathingState state, unsigned threads = 0) const;

  const Patient& patient() const { return patient_; }
  const volume::Geometry& grid() const { return grid_; }
  BreathingState reference() const { return reference_; }
  const Scanner& scanner() const { return scanner_; }
  double noise_hu() const;  // the standard deviation of the CT noise

  // For the clinical scanner: the noise-free HU of the voxel centred at `xyz`, seen at
  // `state` (u its displacement there), averaged over the slice profile, and the label at
  // its centre.
  Point clinical_anatomy_at(const glm::dvec3& xyz, const glm::dvec3& u, BreathingState state) const;
  // det(I + ∂u/∂x) at `xyz`: how much larger the tissue seen there was in the reference.
  double local_volume_change(const glm::dvec3& xyz, BreathingState state) const;

 private:
  struct Shape;  // the organs' placement, derived once from the Anatomy
  Patient patient_;
  volume::Geometry grid_;
  BreathingState reference_;
  Scanner scanner_;
  double edge_mm_;       // width of the partial-volume edge: one voxel
  volume::Image noise_;  // CT noise on the reference voxels, HU (ideal noise only)
  std::shared_ptr<const Shape> shape_;
};

}  // namespace tidal::motion
