#include "motion/phantom.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <numbers>

#include "base/parallel.hpp"
#include "volume/sampling.hpp"

namespace tidal::motion {

namespace {

using glm::dvec3;
constexpr double kPi = std::numbers::pi;

// --- Seeded randomness: pure functions of (seed, position), so that any voxel, in any
// thread, in any order, gets the same value.

std::uint64_t mix(std::uint64_t x) {  // the SplitMix64 finaliser
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

std::uint64_t hash3(std::uint64_t seed, std::int64_t i, std::int64_t j, std::int64_t k) {
  return mix(seed ^ mix(static_cast<std::uint64_t>(i) ^
                        mix(static_cast<std::uint64_t>(j) ^ mix(static_cast<std::uint64_t>(k)))));
}

double unit_interval(std::uint64_t h) {  // [0, 1)
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

// Draws one value after another from a seed (for parameters, not per voxel).
class Draw {
 public:
  explicit Draw(std::uint64_t seed) : state_(mix(seed)) {}
  double uniform(double low, double high) {
    state_ = mix(state_);
    return low + (high - low) * unit_interval(state_);
  }

 private:
  std::uint64_t state_;
};

// Smooth gradient noise in about [-1, 1] with features one lattice unit across.
double gradient_noise(const dvec3& p, std::uint64_t seed) {
  const dvec3 cell = glm::floor(p);
  const dvec3 f = p - cell;
  const dvec3 fade = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
  const auto i0 = static_cast<std::int64_t>(cell.x);
  const auto j0 = static_cast<std::int64_t>(cell.y);
  const auto k0 = static_cast<std::int64_t>(cell.z);
  double corner[2][2][2];
  for (int dk = 0; dk < 2; ++dk)
    for (int dj = 0; dj < 2; ++dj)
      for (int di = 0; di < 2; ++di) {
        const std::uint64_t h = hash3(seed, i0 + di, j0 + dj, k0 + dk);
        // One of the 12 cube-edge directions, as in improved Perlin noise.
        const dvec3 d = f - dvec3(di, dj, dk);
        double g;
        switch (h % 12) {
          case 0:
            g = d.x + d.y;
            break;
          case 1:
            g = -d.x + d.y;
            break;
          case 2:
            g = d.x - d.y;
            break;
          case 3:
            g = -d.x - d.y;
            break;
          case 4:
            g = d.x + d.z;
            break;
          case 5:
            g = -d.x + d.z;
            break;
          case 6:
            g = d.x - d.z;
            break;
          case 7:
            g = -d.x - d.z;
            break;
          case 8:
            g = d.y + d.z;
            break;
          case 9:
            g = -d.y + d.z;
            break;
          case 10:
            g = d.y - d.z;
            break;
          default:
            g = -d.y - d.z;
            break;
        }
        corner[dk][dj][di] = g;
      }
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double x00 = lerp(corner[0][0][0], corner[0][0][1], fade.x);
  const double x10 = lerp(corner[0][1][0], corner[0][1][1], fade.x);
  const double x01 = lerp(corner[1][0][0], corner[1][0][1], fade.x);
  const double x11 = lerp(corner[1][1][0], corner[1][1][1], fade.x);
  return lerp(lerp(x00, x10, fade.y), lerp(x01, x11, fade.y), fade.z);
}

// A standard normal value per lattice point (Box–Muller on two hashed uniforms).
double gaussian(std::uint64_t seed, std::int64_t i, std::int64_t j, std::int64_t k) {
  const std::uint64_t h = hash3(seed, i, j, k);
  const double u1 = (static_cast<double>(h >> 40) + 0.5) * 0x1.0p-24;  // (0, 1)
  const double u2 = static_cast<double>(h & 0xffffff) * 0x1.0p-24;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

// --- Signed distances (mm, negative inside). The ellipse and ellipsoid ones are the usual
// first-order approximations: exact on the surface, close to it nearby, which is where they
// are used (edges and the sliding band).

double ellipse_distance(double x, double y, double a, double b) {
  const double k0 = std::hypot(x / a, y / b);
  const double k1 = std::hypot(x / (a * a), y / (b * b));
  if (k1 < 1e-12) return -std::min(a, b);
  return k0 * (k0 - 1.0) / k1;
}

double ellipsoid_distance(const dvec3& q, const dvec3& radii) {
  const double k0 = glm::length(q / radii);
  const double k1 = glm::length(q / (radii * radii));
  if (k1 < 1e-12) return -std::min({radii.x, radii.y, radii.z});
  return k0 * (k0 - 1.0) / k1;
}

double smooth_min(double a, double b, double k) {
  const double h = std::clamp(0.5 + 0.5 * (b - a) / k, 0.0, 1.0);
  return b + (a - b) * h - k * h * (1.0 - h);
}

double smooth_max(double a, double b, double k) {
  return -smooth_min(-a, -b, k);
}

double smoothstep(double edge0, double edge1, double x) {
  const double t = std::clamp((x - edge0) / (edge1 - edge0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

glm::dmat3 rotation_z(double radians) {
  const double c = std::cos(radians), s = std::sin(radians);
  return glm::dmat3(c, s, 0, -s, c, 0, 0, 0, 1);  // columns
}

glm::dmat3 rotation_y(double radians) {
  const double c = std::cos(radians), s = std::sin(radians);
  return glm::dmat3(c, 0, -s, 0, 1, 0, s, 0, c);
}

struct Ellipsoid {
  dvec3 centre{0.0};
  dvec3 radii{1.0};
  glm::dmat3 to_local{1.0};  // rotation from LPS into the ellipsoid's axes
  double distance(const dvec3& p) const {
    return ellipsoid_distance(to_local * (p - centre), radii);
  }
};

// Cross-section of the pleural and abdominal cavity: the body's, less skin, fat and wall.
double cavity_half_width(const Anatomy& a) {
  return a.body_half_width_mm - 2.0 - a.fat_mm - a.chest_wall_mm;
}

Ellipsoid liver_right_lobe(const Anatomy& a) {
  const double width = cavity_half_width(a);
  return {
      dvec3(-0.45 * width, -4.0, a.dome_right_z_mm - 55.0) + a.liver_shift_mm,
      dvec3(0.56 * width, 0.78 * (a.body_half_depth_mm - 2.0 - a.fat_mm - a.chest_wall_mm), 88.0) *
          a.liver_scale,
      glm::dmat3(1.0)};
}

// Vessels as a tree of straight segments grown from a root (a hilum, the porta): each branch
// splits in two thinner, shorter ones turned by 20–40° and bent away from the root, until the
// branches are thinner than `thinnest_mm` or would leave the organ. Distances are looked up
// through a grid of cells listing the segments near them.
class VesselTree {
 public:
  struct Sprout {
    dvec3 start, direction;
    double length_mm, radius_mm;
    int parent = -1;  // the segment it grows from; -1: a root
  };
  struct Branching {
    dvec3 at;
    double radius_mm;  // of the vessel that splits
  };

  VesselTree() = default;
  template <typename OrganDistance>
  VesselTree(const std::vector<Sprout>& roots, OrganDistance organ_distance, std::uint64_t seed,
             double thinnest_mm) {
    Draw draw(seed);
    std::vector<Sprout> growing(roots.rbegin(), roots.rend());
    while (!growing.empty() && segments_.size() < kMaxSegments) {
      Sprout sprout = growing.back();
      growing.pop_back();
      // A branch that would leave the organ turns back along its surface, or grows shorter.
      auto fits = [&](const Sprout& branch) {
        return organ_distance(branch.start + branch.direction * branch.length_mm) <
               -branch.radius_mm;
      };
      if (!fits(sprout)) {
        constexpr double h = 1.0;
        const dvec3 p = sprout.start;
        const dvec3 gradient(
            organ_distance(p + dvec3(h, 0, 0)) - organ_distance(p - dvec3(h, 0, 0)),
            organ_distance(p + dvec3(0, h, 0)) - organ_distance(p - dvec3(0, h, 0)),
            organ_distance(p + dvec3(0, 0, h)) - organ_distance(p - dvec3(0, 0, h)));
        if (glm::length(gradient) > 1e-9) {
          const dvec3 outward = glm::normalize(gradient);
          const double out = std::max(0.0, glm::dot(sprout.direction, outward));
          sprout.direction = glm::normalize(sprout.direction - 1.5 * out * outward + dvec3(1e-9));
        }
      }
      if (!fits(sprout)) sprout.length_mm *= 0.5;
      if (!fits(sprout)) continue;
      const dvec3 end = sprout.start + sprout.direction * sprout.length_mm;
      segments_.push_back({sprout.start, end, sprout.radius_mm});
      children_.push_back(0);
      if (sprout.parent >= 0) ++children_[sprout.parent];
      if (sprout.radius_mm * 0.85 < thinnest_mm) continue;
      // A random axis perpendicular to the branch; the children turn either way about it.
      const dvec3 helper = std::abs(sprout.direction.z) < 0.9 ? dvec3(0, 0, 1) : dvec3(1, 0, 0);
      const dvec3 e1 = glm::normalize(glm::cross(sprout.direction, helper));
      const dvec3 e2 = glm::cross(sprout.direction, e1);
      const double around = draw.uniform(0, 2 * kPi);
      const dvec3 axis = std::cos(around) * e1 + std::sin(around) * e2;
      const dvec3 outward = glm::normalize(end - roots.front().start + dvec3(1e-9));
      for (int side : {1, -1}) {
        const double turn = draw.uniform(20, 40) * kPi / 180.0;
        const dvec3 direction = glm::normalize(std::cos(turn) * sprout.direction +
                                               side * std::sin(turn) * axis + 0.25 * outward);
        growing.push_back({end, direction, sprout.length_mm * draw.uniform(0.78, 0.92),
                           sprout.radius_mm * (side > 0 ? 0.85 : 0.75), int(segments_.size()) - 1});
      }
    }
    index_segments();
  }

  // Where a vessel splits into two that both grew: the Y junctions a landmark sits on.
  std::vector<Branching> branchings() const {
    std::vector<Branching> found;
    for (std::size_t n = 0; n < segments_.size(); ++n)
      if (children_[n] >= 2) found.push_back({segments_[n].b, segments_[n].radius_mm});
    return found;
  }

  // Distance to the nearest vessel wall in mm (negative inside); beyond kReachMm of every
  // vessel, some value larger than kReachMm.
  double distance(const dvec3& p) const {
    const glm::ivec3 cell = glm::ivec3(glm::floor((p - low_) / kCellMm));
    if (segments_.empty() || glm::any(glm::lessThan(cell, glm::ivec3(0))) ||
        glm::any(glm::greaterThanEqual(cell, cells_)))
      return 2 * kReachMm;
    double nearest = 2 * kReachMm;
    for (std::uint32_t n : near_[(std::size_t(cell.z) * cells_.y + cell.y) * cells_.x + cell.x]) {
      const Segment& s = segments_[n];
      const dvec3 along = s.b - s.a;
      const double t = std::clamp(glm::dot(p - s.a, along) / glm::dot(along, along), 0.0, 1.0);
      nearest = std::min(nearest, glm::length(p - (s.a + t * along)) - s.radius_mm);
    }
    return nearest;
  }

 private:
  struct Segment {
    dvec3 a, b;
    double radius_mm;
  };
  static constexpr double kCellMm = 12;
  static constexpr double kReachMm = 8;  // past half the widest partial-volume edge used
  static constexpr std::size_t kMaxSegments = 20000;

  void index_segments() {
    if (segments_.empty()) return;
    dvec3 low(1e300), high(-1e300);
    for (const Segment& s : segments_) {
      low = glm::min(low, glm::min(s.a, s.b) - s.radius_mm - kReachMm);
      high = glm::max(high, glm::max(s.a, s.b) + s.radius_mm + kReachMm);
    }
    low_ = low;
    cells_ = glm::ivec3(glm::ceil((high - low) / kCellMm));
    near_.assign(std::size_t(cells_.x) * cells_.y * cells_.z, {});
    for (std::uint32_t n = 0; n < segments_.size(); ++n) {
      const Segment& s = segments_[n];
      const double reach = s.radius_mm + kReachMm;
      const glm::ivec3 first =
          glm::ivec3(glm::floor((glm::min(s.a, s.b) - reach - low_) / kCellMm));
      const glm::ivec3 last = glm::ivec3(glm::floor((glm::max(s.a, s.b) + reach - low_) / kCellMm));
      for (int k = std::max(first.z, 0); k <= std::min(last.z, cells_.z - 1); ++k)
        for (int j = std::max(first.y, 0); j <= std::min(last.y, cells_.y - 1); ++j)
          for (int i = std::max(first.x, 0); i <= std::min(last.x, cells_.x - 1); ++i)
            near_[(std::size_t(k) * cells_.y + j) * cells_.x + i].push_back(n);
    }
  }

  std::vector<Segment> segments_;
  std::vector<int> children_;  // per segment, how many grew from its end
  dvec3 low_{0.0};
  glm::ivec3 cells_{0};
  std::vector<std::vector<std::uint32_t>> near_;  // per cell, the segments within reach
};

// Painter's composition with partial volume: each layer covers the voxel by the fraction of
// an edge one voxel wide that lies inside it; the label is that of the last layer the point
// is inside of.
struct Paint {
  double edge_mm;
  double hu = -1000;
  Tissue label = Tissue::background;

  void layer(double distance_mm, double layer_hu, Tissue layer_label) {
    const double cover = std::clamp(0.5 - distance_mm / edge_mm, 0.0, 1.0);
    hu += (layer_hu - hu) * cover;
    if (distance_mm < 0) label = layer_label;
  }
};

// Seeds of the independent textures, mixed with the patient's seed.
enum TextureSeed : std::uint64_t {  // explicit, so that patients stay the same when one goes
  kLungVessels = 11,
  kLiverVessels = 13,
  kAbdominalFat = 15,
  kBowelGas = 16,
  kTumourShape = 17,
  kCtNoise = 18,
  kSignalWaves = 19,
  kPhaseNoise = 20,
  kSortingArtefacts = 21,
};

}  // namespace

std::span<const TissueName> tissue_names() {
  static constexpr std::array<TissueName, 15> names{{
      {Tissue::background, "background"},
      {Tissue::body, "body"},
      {Tissue::lung_left, "lung_left"},
      {Tissue::lung_right, "lung_right"},
      {Tissue::liver, "liver"},
      {Tissue::tumour, "tumour"},
      {Tissue::ribs, "ribs"},
      {Tissue::spine, "spine"},
      {Tissue::heart, "heart"},
      {Tissue::kidney_left, "kidney_left"},
      {Tissue::kidney_right, "kidney_right"},
      {Tissue::spleen, "spleen"},
      {Tissue::stomach, "stomach"},
      {Tissue::aorta, "aorta"},
      {Tissue::sternum, "sternum"},
  }};
  return names;
}

Patient Patient::from_seed(std::uint64_t seed) {
  Patient patient;
  patient.seed = seed;
  Draw draw(seed);
  Anatomy& a = patient.anatomy;
  a.body_half_width_mm = draw.uniform(150, 178);
  a.body_half_depth_mm = draw.uniform(105, 128);
  a.fat_mm = draw.uniform(8, 24);
  a.chest_wall_mm = draw.uniform(12, 16);
  a.lung_apex_z_mm = draw.uniform(138, 162);
  a.dome_right_z_mm = draw.uniform(0, 25);
  a.dome_left_below_right_mm = draw.uniform(10, 20);
  a.spine_y_mm = 0.44 * a.body_half_depth_mm;
  a.heart_scale = draw.uniform(0.9, 1.1);
  a.liver_scale = draw.uniform(0.92, 1.1);
  a.liver_shift_mm = dvec3(draw.uniform(-8, 8), draw.uniform(-6, 6), draw.uniform(-10, 10));
  // The tumour sits well inside the right lobe, below the dome where a needle reaches it.
  const Ellipsoid lobe = liver_right_lobe(a);
  a.tumour_centre_mm =
      lobe.centre + lobe.radii * dvec3(draw.uniform(-0.3, 0.3), draw.uniform(-0.35, 0.35),
                                       draw.uniform(-0.45, 0.05));
  a.tumour_radius_mm = draw.uniform(10, 18);
  a.kidney_z_mm = a.dome_right_z_mm - draw.uniform(120, 140);
  a.noise_hu = draw.uniform(14, 22);

  Breathing& b = patient.breathing;
  b.tidal_volume_ml = draw.uniform(500, 900);
  b.period_s = draw.uniform(3.6, 5.0);
  b.amplitude_variation = draw.uniform(0.12, 0.25);
  b.period_variation = draw.uniform(0.08, 0.16);
  b.drift_ml_min = draw.uniform(-40, 40);
  b.inhale_fraction = draw.uniform(0.36, 0.45);
  b.diaphragm_mm = draw.uniform(18, 28);
  b.nonlinearity = draw.uniform(0.22, 0.35);
  b.hysteresis = draw.uniform(0.10, 0.20);
  b.abdomen_ap_mm = draw.uniform(5, 10);
  b.hysteresis_ap_mm = draw.uniform(2, 4);
  b.chest_wall_mm = draw.uniform(3, 6);
  b.rib_rise_mm = draw.uniform(2, 4);
  return patient;
}

// --- The breathing signal.

SpirometrySignal::SpirometrySignal(const Patient& patient) : breathing_(patient.breathing) {
  Draw draw(mix(patient.seed ^ kSignalWaves));
  const double period = breathing_.period_s;
  for (int n = 0; n < 3; ++n) {
    // Depth wanders over tens of seconds; sqrt(2/3) makes three waves about unit variance.
    depth_.push_back(
        {std::sqrt(2.0 / 3.0), 2 * kPi / draw.uniform(15, 60), draw.uniform(0, 2 * kPi)});
    // cycles() = t/T + Σ c sin(ωt + φ): its rate (1/T)(1 + variation·Σ cos/3) stays positive.
    const double angular = 2 * kPi / draw.uniform(12, 40);
    length_.push_back({breathing_.period_variation / (3.0 * period * angular), angular,
                       draw.uniform(0, 2 * kPi)});
    drift_.push_back({25.0 / 3.0, 2 * kPi / draw.uniform(40, 90), draw.uniform(0, 2 * kPi)});
  }
}

double SpirometrySignal::sum(const std::vector<Wave>& waves, double time_s) {
  double total = 0;
  for (const Wave& w : waves) total += w.amplitude * std::sin(w.angular_hz * time_s + w.phase);
  return total;
}

double SpirometrySignal::cycles(double time_s) const {
  return time_s / breathing_.period_s + sum(length_, time_s) - sum(length_, 0.0);
}

double SpirometrySignal::time_of_cycle(double cycle) const {
  double low = 0, high = breathing_.period_s;
  while (cycles(high) < cycle) high *= 2;
  for (int n = 0; n < 64; ++n) {
    const double middle = 0.5 * (low + high);
    (cycles(middle) < cycle ? low : high) = middle;
  }
  return 0.5 * (low + high);
}

double SpirometrySignal::volume_ml(double time_s) const {
  const double phase = cycles(time_s) - std::floor(cycles(time_s));
  const double inhale = breathing_.inhale_fraction;
  // 0 → ½ while inhaling, ½ → 1 while exhaling; sin² is 0 at end of exhalation, 1 at end of
  // inhalation, and the power flattens the end-expiratory pause (Lujan's cos^2n shape).
  const double half =
      phase < inhale ? 0.5 * phase / inhale : 0.5 + 0.5 * (phase - inhale) / (1.0 - inhale);
  const double shape = std::pow(std::sin(kPi * half) * std::sin(kPi * half), 1.3);
  const double depth = breathing_.tidal_volume_ml *
                       std::max(0.3, 1.0 + breathing_.amplitude_variation * sum(depth_, time_s));
  const double baseline = breathing_.drift_ml_min * time_s / 60.0 + sum(drift_, time_s);
  return baseline + depth * shape;
}

double SpirometrySignal::flow_ml_s(double time_s) const {
  constexpr double step_s = 1e-4;
  return (volume_ml(time_s + step_s) - volume_ml(time_s - step_s)) / (2 * step_s);
}

Acquisition acquire_cycle(const SpirometrySignal& signal, int phases, double after_s) {
  const double inhale = signal.breathing().inhale_fraction;
  const double first_peak = std::ceil(signal.cycles(after_s) - inhale) + inhale;
  Acquisition acquisition;
  for (int j = 0; j < phases; ++j) {
    const double time_s = signal.time_of_cycle(first_peak + double(j) / phases);
    acquisition.phases.push_back({j, time_s, signal.at(time_s)});
    if (signal.volume_ml(time_s) > acquisition.phases[acquisition.reference].state.volume_ml)
      acquisition.reference = j;
  }
  return acquisition;
}

std::vector<std::optional<MisSortedSlab>> mis_sorted_slabs(const Patient& patient,
                                                           const Acquisition& acquisition,
                                                           const volume::Geometry& grid, int count,
                                                           double slab_mm) {
  const int phases = int(acquisition.phases.size());
  std::vector<std::optional<MisSortedSlab>> slabs(phases);
  Draw draw(mix(patient.seed ^ kSortingArtefacts));
  std::vector<int> candidates;
  for (int phase = 0; phase < phases; ++phase)
    if (phase != acquisition.reference) candidates.push_back(phase);
  const int slices = std::max(1, int(std::lround(slab_mm / grid.spacing_mm.z)));
  for (int n = 0; n < std::min(count, int(candidates.size())); ++n) {
    // A partial Fisher–Yates shuffle: distinct phases.
    const int pick =
        n + std::min(int(draw.uniform(0, candidates.size() - n)), int(candidates.size()) - n - 1);
    std::swap(candidates[n], candidates[pick]);
    const int phase = candidates[n];
    const int from = (phase + (draw.uniform(0, 1) < 0.5 ? phases - 1 : 1)) % phases;
    const double centre_z = patient.anatomy.dome_right_z_mm + draw.uniform(-40, 80);
    const int centre_k = int(std::lround(grid.to_ijk(glm::dvec3(0, 0, centre_z)).z));
    const int first = std::clamp(centre_k - slices / 2, 0, std::max(0, grid.size.z - slices));
    slabs[phase] = MisSortedSlab{first, std::min(first + slices, grid.size.z) - 1, from,
                                 acquisition.phases[from].state};
  }
  return slabs;
}

// --- The anatomy's placement, derived once.

struct Phantom::Shape {
  Anatomy a;
  std::uint64_t seed;
  double cavity_width, cavity_depth, cavity_y;  // pleural/abdominal cavity cross-section
  double cap_start_z;                           // where the lung apices start to round off
  dvec3 dome_right, dome_left;                  // top points of the diaphragm domes
  double dome_radius;                           // radius of curvature of the domes
  Ellipsoid heart, liver_right, liver_left, stomach, spleen, kidney_left, kidney_right;
  Ellipsoid kidney_sinus_left, kidney_sinus_right;
  dvec3 block_centre, block_radii;  // spine, aorta and back muscles: fixed while breathing
  dvec3 aorta;                      // x, y and radius
  dvec3 trachea;                    // x, y and radius
  dvec3 hilum_left, hilum_right, porta;
  VesselTree lung_vessels_left, lung_vessels_right, liver_vessels;
  static constexpr double kRibPitch = 22, kRibDrop = 42;
  static constexpr int kRibPairs = 12;

  explicit Shape(const Patient& patient) : a(patient.anatomy), seed(patient.seed) {
    cavity_width = cavity_half_width(a);
    cavity_depth = a.body_half_depth_mm - 2.0 - a.fat_mm - a.chest_wall_mm;
    cavity_y = -4.0;  // the back muscles are thicker than the front wall
    cap_start_z = a.lung_apex_z_mm - 100.0;
    dome_right = dvec3(-0.42 * cavity_width, 0.0, a.dome_right_z_mm);
    dome_left = dvec3(0.42 * cavity_width, 8.0, a.dome_right_z_mm - a.dome_left_below_right_mm);
    dome_radius = 0.5 * cavity_width;
    const double dome_left_z = dome_left.z;
    heart = {dvec3(0.16 * cavity_width, cavity_y - 0.42 * cavity_depth, dome_left_z + 30.0),
             dvec3(64, 48, 56) * a.heart_scale, rotation_y(0.35) * rotation_z(-0.5)};
    liver_right = liver_right_lobe(a);
    liver_left = {
        dvec3(0.08 * cavity_width, cavity_y - 0.45 * cavity_depth, a.dome_right_z_mm - 38.0) +
            a.liver_shift_mm,
        dvec3(0.42 * cavity_width, 0.36 * cavity_depth, 34.0) * a.liver_scale, glm::dmat3(1.0)};
    stomach = {dvec3(0.36 * cavity_width, cavity_y - 0.2 * cavity_depth, dome_left_z - 48.0),
               dvec3(44, 36, 48), rotation_y(-0.4)};
    spleen = {dvec3(0.64 * cavity_width, cavity_y + 0.5 * cavity_depth, dome_left_z - 45.0),
              dvec3(24, 42, 50), rotation_z(0.6)};
    const double kidney_y = a.spine_y_mm + 6.0;
    kidney_left = {dvec3(0.43 * cavity_width, kidney_y, a.kidney_z_mm), dvec3(26, 21, 52),
                   rotation_y(-0.25)};
    kidney_right = {dvec3(-0.43 * cavity_width, kidney_y, a.kidney_z_mm - 12.0), dvec3(26, 21, 52),
                    rotation_y(0.25)};
    kidney_sinus_left = {kidney_left.centre + dvec3(-10, 0, 0), dvec3(9, 9, 28),
                         kidney_left.to_local};
    kidney_sinus_right = {kidney_right.centre + dvec3(10, 0, 0), dvec3(9, 9, 28),
                          kidney_right.to_local};
    block_centre = dvec3(0.0, a.spine_y_mm + 10.0, 0.0);
    block_radii = dvec3(42.0, 52.0, 1.0);
    aorta = dvec3(20.0, a.spine_y_mm - 26.0, 11.0);
    trachea = dvec3(0.0, a.spine_y_mm - 40.0, 9.0);
    hilum_left = dvec3(0.3 * cavity_width, cavity_y, dome_left_z + 60.0);
    hilum_right = dvec3(-0.3 * cavity_width, cavity_y, a.dome_right_z_mm + 55.0);
    porta = liver_right.centre + dvec3(0.5 * liver_right.radii.x, 0.0, 0.2 * liver_right.radii.z);
    for (int side : {1, -1}) {
      const dvec3 hilum = side > 0 ? hilum_left : hilum_right;
      std::vector<VesselTree::Sprout> roots;
      for (const dvec3 towards :
           {dvec3(side, 0, 0), dvec3(0, 0, 1), dvec3(0.5 * side, 0, 0.85), dvec3(0, 0, -1),
            dvec3(0.6 * side, 0, -0.8), dvec3(0.3 * side, -1, 0), dvec3(0.3 * side, 1, -0.2),
            dvec3(0, 0.7, 0.7), dvec3(0, -0.7, -0.7)})
        roots.push_back({hilum, glm::normalize(towards), 30.0, 6.5});
      VesselTree tree(
          roots, [&](const dvec3& p) { return lung_distance(p); },
          mix(seed ^ kLungVessels ^ std::uint64_t(side + 2)), 1.3);
      (side > 0 ? lung_vessels_left : lung_vessels_right) = std::move(tree);
    }
    std::vector<VesselTree::Sprout> liver_roots;
    for (const dvec3 towards : {dvec3(-1, 0, 0), dvec3(-0.7, 0, 0.7), dvec3(-0.7, 0, -0.7),
                                dvec3(0, -1, 0.3), dvec3(0, 1, 0.2), dvec3(0.8, -0.3, 0.2)})
      liver_roots.push_back({porta, glm::normalize(towards), 32.0, 6.0});
    liver_vessels = VesselTree(
        liver_roots, [&](const dvec3& p) { return liver_distance(p); }, mix(seed ^ kLiverVessels),
        0.8);
  }

  double body(const dvec3& p) const {
    // Slightly narrower towards the shoulders, slightly deeper at the belly.
    const double width = a.body_half_width_mm * (1.0 - 0.07 * smoothstep(60, 190, p.z));
    const double depth = a.body_half_depth_mm * (1.0 + 0.05 * smoothstep(0, -190, p.z));
    return ellipse_distance(p.x, p.y, width, depth);
  }

  // The cavity inside the ribs and abdominal wall, rounded off at the lung apices.
  double cavity(const dvec3& p) const {
    const double y = p.y - cavity_y;
    if (p.z <= cap_start_z) return ellipse_distance(p.x, y, cavity_width, cavity_depth);
    return ellipsoid_distance(dvec3(p.x, y, p.z - cap_start_z),
                              dvec3(cavity_width, cavity_depth, a.lung_apex_z_mm - cap_start_z));
  }

  double spine_block(const dvec3& p) const {
    return ellipse_distance(p.x - block_centre.x, p.y - block_centre.y, block_radii.x,
                            block_radii.y);
  }

  // The compartment that slides: lungs, heart and mediastinum, and the abdominal organs.
  double inner(const dvec3& p) const { return std::max(cavity(p), -spine_block(p)); }

  dvec3 inner_normal(const dvec3& p) const {
    constexpr double h = 1.0;
    const dvec3 g(inner(p + dvec3(h, 0, 0)) - inner(p - dvec3(h, 0, 0)),
                  inner(p + dvec3(0, h, 0)) - inner(p - dvec3(0, h, 0)),
                  inner(p + dvec3(0, 0, h)) - inner(p - dvec3(0, 0, h)));
    const double length = glm::length(g);
    return length > 1e-9 ? g / length : dvec3(0.0);
  }

  // Height of the diaphragm's upper surface over (x, y), and its slope.
  double dome_z(double x, double y, double* slope = nullptr) const {
    auto dome = [&](const dvec3& top, double& gx, double& gy) {
      gx = -(x - top.x) / dome_radius;
      gy = -(y - top.y) / dome_radius;
      return top.z - ((x - top.x) * (x - top.x) + (y - top.y) * (y - top.y)) / (2 * dome_radius);
    };
    double rx, ry, lx, ly;
    const double right = dome(dome_right, rx, ry), left = dome(dome_left, lx, ly);
    if (slope) *slope = right > left ? std::hypot(rx, ry) : std::hypot(lx, ly);
    return smooth_max(right, left, 20.0);
  }

  // Signed distance above the diaphragm's upper surface (positive: in the thorax).
  double above_diaphragm(const dvec3& p) const {
    double slope;
    const double z = dome_z(p.x, p.y, &slope);
    return (p.z - z) / std::sqrt(1.0 + slope * slope);
  }

  double heart_distance(const dvec3& p, double above) const {
    return std::max(heart.distance(p), 3.0 - above);  // resting on the diaphragm
  }

  // The lungs fill the cavity above the diaphragm, less the mediastinum and the heart.
  double lung_distance(const dvec3& p, double inner_d, double above, double heart_d) const {
    return std::max({inner_d + 1.0, 4.0 - above, 18.0 - std::abs(p.x), 3.0 - heart_d});
  }
  double lung_distance(const dvec3& p) const {
    const double above = above_diaphragm(p);
    return lung_distance(p, inner(p), above, heart_distance(p, above));
  }

  // Below the diaphragm muscle (about 4 mm thick), inside the cavity.
  double liver_distance(const dvec3& p, double inner_d, double above) const {
    return std::max({smooth_min(liver_right.distance(p), liver_left.distance(p), 12.0), above + 4.0,
                     inner_d + 1.0});
  }
  double liver_distance(const dvec3& p) const {
    return liver_distance(p, inner(p), above_diaphragm(p));
  }

  // Distance to the nearest rib; `cartilage` tells whether that part is costal cartilage.
  double rib_distance(const dvec3& p, bool& cartilage) const {
    const double y = p.y - cavity_y;
    const double ring = ellipse_distance(p.x, y, cavity_width, cavity_depth);
    const double radial = std::abs(ring - 6.0) - 4.5;  // ribs lie 1.5 to 10.5 mm outside
    if (radial > 6.0) return radial;
    const double around = std::hypot(p.x / cavity_width, y / cavity_depth);
    const double posterior = around > 1e-9 ? (y / cavity_depth) / around : 0.0;  // sin θ
    // Ribs run downwards from the spine to the front.
    const double lifted = p.z + kRibDrop * (1.0 - posterior) / 2.0;
    const double top = a.lung_apex_z_mm - 5.0;
    const double index = std::round((top - lifted) / kRibPitch);
    if (index < 0 || index >= kRibPairs) return 20.0;
    const double height = std::abs(lifted - (top - index * kRibPitch)) - 4.5;
    double d = std::max(radial, height);
    d = std::max(d, 3.0 - spine_block(p));  // ribs end at the transverse processes
    // The lower ribs end earlier towards the front; the upper ones join the sternum by
    // cartilage.
    const double front_end = index < 7 ? -1.0 : -0.75 + 0.2 * (index - 7);
    d = std::max(d, (front_end - posterior) * 60.0);
    cartilage = posterior < -0.82;
    return d;
  }

  double sternum(const dvec3& p) const {
    const double y = p.y - cavity_y;
    if (y > 0) return 50.0;
    const double ring = ellipse_distance(p.x, y, cavity_width, cavity_depth);
    const double z_low = a.dome_right_z_mm + 5.0, z_high = a.lung_apex_z_mm - 30.0;
    const double along = std::max(z_low - p.z, p.z - z_high);
    return std::max({std::abs(p.x) - 15.0, std::abs(ring - 6.0) - 5.5, along});
  }

  struct Candidate {
    dvec3 at;
    Tissue tissue;
    std::string_view kind;
  };
  // Landmark candidates in the reference: vessel branchings at least `visible_mm` in radius
  // and 4 mm inside their organ, the anterior and lateral corners of the vertebral bodies at
  // every disc, the kidneys' poles, the tumour's centre.
  std::vector<Candidate> landmark_candidates(double visible_mm) const {
    std::vector<Candidate> found;
    for (const VesselTree* tree : {&lung_vessels_right, &lung_vessels_left})
      for (const auto& branching : tree->branchings())
        if (branching.radius_mm >= visible_mm && lung_distance(branching.at) < -4.0)
          found.push_back({branching.at,
                           branching.at.x > 0 ? Tissue::lung_left : Tissue::lung_right,
                           "vessel branching"});
    for (const auto& branching : liver_vessels.branchings())
      if (branching.radius_mm >= visible_mm && liver_distance(branching.at) < -4.0 &&
          glm::length(branching.at - a.tumour_centre_mm) > a.tumour_radius_mm + 8.0)
        found.push_back({branching.at, Tissue::liver, "vessel branching"});
    constexpr double pitch = 30.0, disc = 6.0;  // as paint_spine_block's
    for (int level = -12; level <= 8; ++level)
      for (double z : {level * pitch, level * pitch + disc})
        for (const dvec3 corner : {dvec3(0, a.spine_y_mm - 16.0, z), dvec3(19, a.spine_y_mm, z),
                                   dvec3(-19, a.spine_y_mm, z)})
          found.push_back({corner, Tissue::spine, "vertebra corner"});
    for (int side = 0; side < 2; ++side) {
      const Ellipsoid& kidney = side ? kidney_left : kidney_right;
      const dvec3 axis = glm::transpose(kidney.to_local) * dvec3(0, 0, kidney.radii.z);
      for (int end : {1, -1})
        found.push_back({kidney.centre + double(end) * axis,
                         side ? Tissue::kidney_left : Tissue::kidney_right, "kidney pole"});
    }
    found.push_back({a.tumour_centre_mm, Tissue::tumour, "tumour centre"});
    return found;
  }

  // `lung_density()`: the factor on the parenchyma's HU + 1000 (1: the reference's), asked
  // for only where a lung is painted.
  template <typename LungDensity>
  Point evaluate(const dvec3& p, double edge_mm, LungDensity&& lung_density) const {
    const double body_d = body(p);
    if (body_d > edge_mm) return {};
    Paint paint{edge_mm};
    paint.layer(body_d, 20, Tissue::body);                   // skin
    paint.layer(body_d + 2.0, -100, Tissue::body);           // subcutaneous fat
    paint.layer(body_d + 2.0 + a.fat_mm, 45, Tissue::body);  // muscle
    const double inner_d = inner(p);
    if (inner_d < edge_mm) paint_cavity(p, inner_d, paint, lung_density);
    paint_spine_block(p, paint);
    bool cartilage = false;
    const double rib_d = rib_distance(p, cartilage);
    if (rib_d < edge_mm) {
      if (cartilage) {
        paint.layer(rib_d, 130, Tissue::ribs);
      } else {
        paint.layer(rib_d, 700, Tissue::ribs);
        paint.layer(rib_d + 1.5, 260, Tissue::ribs);  // marrow inside the cortex
      }
    }
    const double sternum_d = sternum(p);
    if (sternum_d < edge_mm) {
      paint.layer(sternum_d, 600, Tissue::sternum);
      paint.layer(sternum_d + 1.5, 250, Tissue::sternum);
    }
    return {static_cast<float>(paint.hu), static_cast<std::int32_t>(paint.label)};
  }

  template <typename LungDensity>
  void paint_cavity(const dvec3& p, double inner_d, Paint& paint,
                    LungDensity&& lung_density) const {
    const double edge = paint.edge_mm;
    const double above = above_diaphragm(p);
    paint.layer(inner_d, 35, Tissue::body);  // mediastinum, diaphragm, bowel wall
    if (above < edge) {
      const double abdomen = std::max(inner_d + 2.0, above + 4.0);
      const double fat = (0.04 - gradient_noise(p / 38.0, mix(seed ^ kAbdominalFat))) * 38.0 / 1.3;
      paint.layer(std::max(abdomen, fat), -90, Tissue::body);
      if (p.z < a.dome_right_z_mm - 100.0) {
        const double gas = (0.5 - gradient_noise(p / 22.0, mix(seed ^ kBowelGas))) * 22.0 / 1.3;
        paint.layer(std::max(abdomen, gas), -900, Tissue::body);
      }
    }
    const double heart_d = heart_distance(p, above);
    if (above > -edge) {
      const double lung_d = lung_distance(p, inner_d, above, heart_d);
      if (lung_d < edge) {
        const Tissue lung = p.x > 0 ? Tissue::lung_left : Tissue::lung_right;
        // Dependent (posterior) lung is denser in a supine patient.
        const double gravity = 40.0 * std::clamp((p.y - cavity_y) / cavity_depth, -1.0, 1.0);
        const double parenchyma = -850 + gravity, density = lung_density();
        paint.layer(lung_d, density == 1.0 ? parenchyma : -1000 + (parenchyma + 1000) * density,
                    lung);
        const VesselTree& vessels = p.x > 0 ? lung_vessels_left : lung_vessels_right;
        paint.layer(std::max(lung_d, vessels.distance(p)), 40, lung);
      }
      const double airway = std::max(std::hypot(p.x - trachea.x, p.y - trachea.y) - trachea.z,
                                     a.dome_right_z_mm + 70.0 - p.z);
      if (airway < edge + 2.0) {
        paint.layer(airway - 2.0, 50, Tissue::body);
        paint.layer(airway, -1000, Tissue::body);
      }
      if (heart_d < edge) {
        paint.layer(heart_d, 70, Tissue::heart);  // myocardium
        paint.layer(heart_d + 9.0, 140, Tissue::heart);
      }
    }
    if (above > edge) return;
    const double below = above + 4.0;  // the diaphragm muscle is about 4 mm thick
    auto organ = [&](double d) { return std::max({d, below, inner_d + 1.0}); };
    const double liver_d = liver_distance(p, inner_d, above);
    if (liver_d < edge) {
      paint.layer(liver_d, 105, Tissue::liver);
      paint.layer(std::max(liver_d, liver_vessels.distance(p)), 175, Tissue::liver);
    }
    const double stomach_d = organ(stomach.distance(p));
    if (stomach_d < edge) {
      paint.layer(stomach_d, 55, Tissue::stomach);
      paint.layer(stomach_d + 5.0, 15, Tissue::stomach);
      // Gas rises to the front of a supine patient.
      const double gas =
          std::max(stomach_d + 5.0, p.y - (stomach.centre.y - 0.3 * stomach.radii.y));
      paint.layer(gas, -950, Tissue::stomach);
    }
    const double spleen_d = organ(spleen.distance(p));
    paint.layer(spleen_d, 120, Tissue::spleen);
    for (int side = 0; side < 2; ++side) {
      const Ellipsoid& kidney = side ? kidney_left : kidney_right;
      const Ellipsoid& sinus = side ? kidney_sinus_left : kidney_sinus_right;
      const Tissue label = side ? Tissue::kidney_left : Tissue::kidney_right;
      const double kidney_d = std::max(kidney.distance(p), inner_d + 1.0);
      if (kidney_d < edge) {
        paint.layer(kidney_d, 165, label);
        paint.layer(std::max(kidney_d, sinus.distance(p)), -40, label);
      }
    }
    // Last, so that no neighbouring organ covers any of it.
    const double tumour_d = glm::length(p - a.tumour_centre_mm) - a.tumour_radius_mm +
                            2.0 * gradient_noise(p / 9.0, mix(seed ^ kTumourShape));
    if (tumour_d < edge) {
      paint.layer(tumour_d, 80, Tissue::tumour);        // enhancing rim
      paint.layer(tumour_d + 3.0, 45, Tissue::tumour);  // hypodense core
    }
  }

  void paint_spine_block(const dvec3& p, Paint& paint) const {
    const double edge = paint.edge_mm;
    const double aorta_d = std::max(std::hypot(p.x - aorta.x, p.y - aorta.y) - aorta.z,
                                    p.z - (a.lung_apex_z_mm - 20.0));
    paint.layer(aorta_d, 150, Tissue::aorta);
    const double spine_y = a.spine_y_mm;
    if (std::abs(p.x) > 40.0 || p.y < spine_y - 25.0 || p.y > spine_y + 70.0) return;
    // Vertebrae 24 mm high with 6 mm discs between them.
    constexpr double pitch = 30.0, disc = 6.0;
    const double level = p.z - pitch * std::floor(p.z / pitch);  // [0, pitch)
    const double disc_d = std::abs(level - disc / 2.0) - disc / 2.0;
    const double body_d = ellipse_distance(p.x, p.y - spine_y, 19.0, 16.0);
    if (body_d < edge) {
      paint.layer(body_d, 650, Tissue::spine);
      paint.layer(body_d + 2.5, 230, Tissue::spine);
      paint.layer(std::max(body_d + 0.5, disc_d), 90, Tissue::spine);
    }
    const double canal_y = spine_y + 27.0;
    const double arch_d = std::hypot(p.x, p.y - canal_y) - 15.0;
    const double process_d =
        std::max({std::abs(p.x) - 4.5, std::abs(p.y - (spine_y + 50.0)) - 14.0, -disc_d - 1.0});
    const double bone_d = std::min(arch_d, process_d);
    if (bone_d < edge) paint.layer(bone_d, 500, Tissue::spine);
    paint.layer(std::hypot(p.x, p.y - canal_y) - 8.0, 15, Tissue::spine);  // spinal canal
  }

  // The breathing law. See displacement() in the header for the convention.
  dvec3 displacement(const dvec3& x, const Breathing& b, BreathingState reference,
                     BreathingState state) const {
    // Depth below the reference in tidal volumes (s), and flow relative to it in peak flows.
    const double s = (reference.volume_ml - state.volume_ml) / b.tidal_volume_ml;
    const double peak_flow_ml_s = kPi * b.tidal_volume_ml / b.period_s;
    const double q = (state.flow_ml_s - reference.flow_ml_s) / peak_flow_ml_s;
    const double cranio_caudal = s + b.nonlinearity * s * std::abs(s) + b.hysteresis * q;

    // Body wall: the ribs swing up and out, the belly forward; nothing moves behind the front
    // of the vertebrae, where the patient lies on the table.
    const double thorax = smoothstep(a.dome_right_z_mm - 80.0, a.dome_right_z_mm - 20.0, x.z);
    const double front = a.spine_y_mm - 18.0, skin = -a.body_half_depth_mm;
    const double ramp = std::clamp((front - x.y) / (front - skin), 0.0, 1.0);
    const double forward = b.chest_wall_mm * thorax + b.abdomen_ap_mm * (1.0 - thorax);
    const dvec3 wall(b.chest_wall_mm * thorax * s * x.x / a.body_half_width_mm * ramp,
                     -forward * s * ramp, b.rib_rise_mm * thorax * s * ramp);

    // Which side of the pleura x is on is decided where the wall would carry it.
    const dvec3 at_reference = x + wall;
    const double inner_d = inner(at_reference);
    if (inner_d >= 0) return wall;

    // Inside: the domes move the most, lung motion fades towards the apex, abdominal motion
    // fades slowly below the diaphragm; the back of the diaphragm moves more than the front.
    const double back = 1.0 + 0.25 * std::clamp((x.y - cavity_y) / cavity_depth, -1.0, 1.0);
    const double dome_shift = b.diaphragm_mm * cranio_caudal * back;
    const double dome = dome_z(x.x, x.y);
    const double height = x.z - (dome + dome_shift);  // above the diaphragm as seen now
    const double lung_height = std::max(a.lung_apex_z_mm - dome, 60.0);
    const double profile = height >= 0
                               ? std::pow(std::clamp(1.0 - height / lung_height, 0.0, 1.0), 1.5)
                               : std::exp(height / 220.0);
    const double anterior = std::clamp(0.75 - 0.5 * (x.y - cavity_y) / cavity_depth, 0.25, 1.0);
    const double ap_profile =
        (height < 0 ? std::exp(height / 300.0) : std::exp(-height / 50.0)) * anterior;
    dvec3 u(wall.x, -(b.abdomen_ap_mm * s + b.hysteresis_ap_mm * q) * ap_profile,
            -dome_shift * profile);

    // Sliding: near the wall the organs move along it, not through it. Blending the normal
    // part towards the wall's over 25 mm keeps the normal motion continuous at the pleura while
    // the tangential part jumps.
    constexpr double band_mm = 25.0;
    if (inner_d > -band_mm) {
      const dvec3 normal = inner_normal(at_reference);
      const double weight = 1.0 + inner_d / band_mm;  // 1 at the wall, 0 at the band's depth
      u -= weight * glm::dot(u - wall, normal) * normal;
    }
    return u;
  }
};

// --- The phantom.

Scanner Scanner::clinical(const volume::Geometry& grid) {
  return {.noise_per_phase = true,
          .noise_hu = 20,
          .lung_density_follows_volume = true,
          .slice_thickness_mm = grid.spacing_mm.z};
}

Phantom::Phantom(const Patient& patient, const volume::Geometry& grid, BreathingState reference,
                 const Scanner& scanner)
    : patient_(patient),
      grid_(grid),
      reference_(reference),
      scanner_(scanner),
      edge_mm_(std::min({grid.spacing_mm.x, grid.spacing_mm.y, grid.spacing_mm.z})),
      noise_(scanner.noise_per_phase ? volume::Geometry{} : grid),
      shape_(std::make_shared<const Shape>(patient)) {
  if (scanner.noise_per_phase) return;
  const std::uint64_t seed = mix(patient.seed ^ kCtNoise);
  const float sigma = static_cast<float>(noise_hu());
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i)
        noise_.at(i, j, k) = sigma * static_cast<float>(gaussian(seed, i, j, k));
}

Phantom::Point Phantom::anatomy_at(const glm::dvec3& xyz) const {
  return shape_->evaluate(xyz, edge_mm_, [] { return 1.0; });
}

double Phantom::noise_hu() const {
  return scanner_.noise_hu > 0 ? scanner_.noise_hu : patient_.anatomy.noise_hu;
}

double Phantom::local_volume_change(const glm::dvec3& xyz, BreathingState state) const {
  constexpr double h = 0.25;  // mm: straddles the sliding interface only within h of it
  glm::dmat3 jacobian(1.0);
  for (int axis = 0; axis < 3; ++axis) {
    dvec3 step(0.0);
    step[axis] = h;
    jacobian[axis] += (displacement(xyz + step, state) - displacement(xyz - step, state)) / (2 * h);
  }
  return glm::determinant(jacobian);
}

Phantom::Point Phantom::clinical_anatomy_at(const glm::dvec3& xyz, const glm::dvec3& u,
                                            BreathingState state) const {
  double density = 0;  // computed once, where a lung is painted first
  auto lung_density = [&] {
    if (!scanner_.lung_density_follows_volume) return 1.0;
    // Beyond these, the differences straddle the pleura, where the field jumps.
    if (density == 0) density = std::clamp(local_volume_change(xyz, state), 0.5, 2.0);
    return density;
  };
  Point centre = shape_->evaluate(xyz + u, edge_mm_, lung_density);
  // The slice profile: a box as wide as the slice along k, sampled by the midpoint rule at
  // an odd number of points (the centre among them) about one edge width apart.
  const double thickness = scanner_.slice_thickness_mm;
  const int samples =
      thickness > edge_mm_ ? 2 * int(std::ceil(0.5 * (thickness / edge_mm_ - 1))) + 1 : 1;
  if (samples == 1) return centre;
  const dvec3 along = grid_.direction[2];
  double hu = centre.hu;
  for (int m = -(samples / 2); m <= samples / 2; ++m) {
    if (m == 0) continue;
    const dvec3 at = xyz + along * (thickness * m / samples);
    hu += shape_->evaluate(at + displacement(at, state), edge_mm_, lung_density).hu;
  }
  centre.hu = static_cast<float>(hu / samples);
  return centre;
}

std::optional<glm::dvec3> Phantom::seen_at(const glm::dvec3& reference_xyz, BreathingState state,
                                           const MisSortedSlab* slab) const {
  auto solve = [&](BreathingState by) -> std::optional<dvec3> {
    dvec3 x = reference_xyz;
    for (int iteration = 0; iteration < 200; ++iteration) {
      const dvec3 next = reference_xyz - displacement(x, by);
      if (glm::length(next - x) < 1e-7) return next;
      x = next;
    }
    return std::nullopt;
  };
  const std::optional<dvec3> own = solve(state);
  if (!slab) return own;
  auto in_slab = [&](const std::optional<dvec3>& x) {
    return x && slab->contains(int(std::floor(grid_.to_ijk(*x).z + 0.5)));
  };
  const std::optional<dvec3> from_slab = solve(slab->state);
  const bool own_shown = own && !in_slab(own), slab_shown = in_slab(from_slab);
  if (own_shown == slab_shown) return std::nullopt;  // hidden, or seen twice
  return own_shown ? own : from_slab;
}

std::vector<Landmark> Phantom::landmarks(
    int count, std::span<const BreathingState> phases,
    std::span<const std::optional<MisSortedSlab>> slabs) const {
  const double visible_mm = 0.5 * std::min(grid_.spacing_mm.x, grid_.spacing_mm.y);
  auto inside = [&](const dvec3& xyz) {
    const dvec3 ijk = grid_.to_ijk(xyz);
    return glm::all(glm::greaterThanEqual(ijk, dvec3(1.0))) &&
           glm::all(glm::lessThanEqual(ijk, dvec3(grid_.size - 2)));
  };
  // Per region (lungs, liver, the rest), the candidates found in every phase.
  std::array<std::vector<Landmark>, 3> regions;
  for (const auto& candidate : shape_->landmark_candidates(visible_mm)) {
    // A branching where another organ covers the vessel's (the stomach the left lobe) is none.
    if (candidate.kind == "vessel branching" &&
        anatomy_at(candidate.at).label != std::int32_t(candidate.tissue))
      continue;
    // Farther from the sliding interface than a voxel's diagonal, so that no voxel of the
    // trilinear stencil around it lies across the jump of the field: there a voxel field,
    // the true one included, cannot hold the motion.
    if (std::abs(shape_->inner(candidate.at)) < std::max(4.0, glm::length(grid_.spacing_mm)))
      continue;
    Landmark landmark{candidate.at, candidate.tissue, candidate.kind, {}};
    for (std::size_t phase = 0; phase < phases.size(); ++phase) {
      const MisSortedSlab* slab = phase < slabs.size() && slabs[phase] ? &*slabs[phase] : nullptr;
      const std::optional<dvec3> seen = seen_at(candidate.at, phases[phase], slab);
      if (!seen || !inside(*seen)) break;
      landmark.seen_xyz.push_back(*seen);
    }
    if (landmark.seen_xyz.size() != phases.size() || !inside(candidate.at)) continue;
    const bool lung =
        candidate.tissue == Tissue::lung_left || candidate.tissue == Tissue::lung_right;
    regions[lung ? 0 : candidate.tissue == Tissue::liver ? 1 : 2].push_back(std::move(landmark));
  }
  const int lungs = int(std::lround(count * 2.0 / 3.0)), liver = int(std::lround(count / 5.0));
  const std::array<int, 3> quotas{lungs, liver, count - lungs - liver};
  std::vector<Landmark> chosen;
  for (int region = 0; region < 3; ++region) {
    // Farthest-point sampling: each next one is the candidate farthest from those chosen.
    std::vector<Landmark>& pool = regions[region];
    std::vector<double> nearest(pool.size(), 1e300);
    for (int n = 0; n < std::min<int>(quotas[region], int(pool.size())); ++n) {
      const std::size_t pick =
          n == 0 ? 0
                 : std::size_t(std::max_element(nearest.begin(), nearest.end()) - nearest.begin());
      for (std::size_t m = 0; m < pool.size(); ++m)
        nearest[m] =
            std::min(nearest[m], glm::length(pool[m].reference_xyz - pool[pick].reference_xyz));
      chosen.push_back(pool[pick]);
    }
  }
  return chosen;
}

glm::dvec3 Phantom::displacement(const glm::dvec3& xyz, BreathingState state) const {
  if (state == reference_) return dvec3(0.0);
  return shape_->displacement(xyz, patient_.breathing, reference_, state);
}

namespace {

// Fills field (and, when given, ct and labels) voxel by voxel on `threads` threads.
void render(const Phantom& phantom, const volume::Image& noise, BreathingState state,
            const MisSortedSlab* slab, unsigned threads, volume::DisplacementField& field,
            volume::Image* ct, volume::Labels* labels) {
  const volume::Geometry& g = phantom.grid();
  const glm::dmat3 to_ijk = glm::transpose(g.direction);
  const bool ideal = phantom.scanner().is_ideal();
  // A phase's own noise: seeded by the patient and the phase's breathing state.
  const std::uint64_t phase_seed = mix(mix(phantom.patient().seed ^ kPhaseNoise) ^
                                       mix(std::bit_cast<std::uint64_t>(state.volume_ml)) ^
                                       std::bit_cast<std::uint64_t>(state.flow_ml_s));
  const double sigma = phantom.noise_hu();
  parallel_for(
      static_cast<std::size_t>(g.size.z), threads, [&](std::size_t begin, std::size_t end) {
        for (int k = int(begin); k < int(end); ++k) {
          const BreathingState seen = slab && slab->contains(k) ? slab->state : state;
          for (int j = 0; j < g.size.y; ++j)
            for (int i = 0; i < g.size.x; ++i) {
              const dvec3 ijk(i, j, k);
              const dvec3 xyz = g.to_xyz(ijk);
              const dvec3 u = phantom.displacement(xyz, seen);
              const std::size_t n = g.index(i, j, k);
              field.voxels[n] = glm::vec3(u);
              if (!ct) continue;
              if (ideal) {
                const Phantom::Point tissue = phantom.anatomy_at(xyz + u);
                // The reference's noise, carried by the same motion (trilinear, like
                // a warp).
                const dvec3 noise_ijk = ijk + (to_ijk * u) / g.spacing_mm;
                ct->voxels[n] = tissue.hu + volume::sample_linear_ijk(noise, noise_ijk);
                labels->voxels[n] = tissue.label;
                continue;
              }
              const Phantom::Point tissue = phantom.clinical_anatomy_at(xyz, u, seen);
              const double own_noise =
                  phantom.scanner().noise_per_phase
                      ? sigma * gaussian(phase_seed, i, j, k)
                      : volume::sample_linear_ijk(noise, ijk + (to_ijk * u) / g.spacing_mm);
              ct->voxels[n] = static_cast<float>(tissue.hu + own_noise);
              labels->voxels[n] = tissue.label;
            }
        }
      });
}

}  // namespace

Phantom::Frame Phantom::frame(BreathingState state, unsigned threads,
                              const MisSortedSlab* slab) const {
  Frame frame{volume::Image(grid_), volume::Labels(grid_),
              volume::DisplacementField(grid_, glm::vec3(0.0f))};
  render(*this, noise_, state, slab, threads, frame.field, &frame.ct, &frame.labels);
  return frame;
}

volume::DisplacementField Phantom::field(BreathingState state, unsigned threads) const {
  volume::DisplacementField field(grid_, glm::vec3(0.0f));
  render(*this, noise_, state, nullptr, threads, field, nullptr, nullptr);
  return field;
}

}  // namespace tidal::motion
