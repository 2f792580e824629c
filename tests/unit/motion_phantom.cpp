// The phantom as ground truth: reproducible per seed, plausible anatomy, and a breathing law
// with the properties the rest of Tidal is measured against (sliding, hysteresis, a fixed
// spine, a zero reference field, and phases that are the reference carried by the true field).
#include "motion/phantom.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <string>

#include "motion/field_algebra.hpp"

namespace tidal::motion {
namespace {

using glm::dvec3;

// A cube of n³ voxels of `spacing_mm`, centred on `centre_mm`.
volume::Geometry cube(int n, double spacing_mm, dvec3 centre_mm = dvec3(0.0)) {
  volume::Geometry grid;
  grid.size = glm::ivec3(n);
  grid.spacing_mm = dvec3(spacing_mm);
  grid.origin_mm = centre_mm - dvec3(0.5 * (n - 1) * spacing_mm);
  return grid;
}

// One patient on one grid, breathing relative to its acquisition's reference phase.
struct Breather {
  Patient patient;
  SpirometrySignal signal;
  Acquisition acquisition;
  Phantom phantom;

  Breather(std::uint64_t seed, const volume::Geometry& grid, const Scanner& scanner = {})
      : patient(Patient::from_seed(seed)),
        signal(patient),
        acquisition(acquire_cycle(signal, 14)),
        phantom(patient, grid, acquisition.phases[acquisition.reference].state, scanner) {}

  BreathingState reference() const { return acquisition.phases[acquisition.reference].state; }
  BreathingState deepest_exhale() const {
    return std::min_element(acquisition.phases.begin(), acquisition.phases.end(),
                            [](auto& a, auto& b) { return a.state.volume_ml < b.state.volume_ml; })
        ->state;
  }
};

std::int32_t id(Tissue tissue) {
  return static_cast<std::int32_t>(tissue);
}

std::map<std::int32_t, double> label_volumes_ml(const volume::Labels& labels) {
  const double voxel_ml = labels.geometry.spacing_mm.x * labels.geometry.spacing_mm.y *
                          labels.geometry.spacing_mm.z / 1000.0;
  std::map<std::int32_t, double> volumes;
  for (std::int32_t label : labels.voxels) volumes[label] += voxel_ml;
  return volumes;
}

TEST(Phantom, SameSeedGivesTheSameVolumesBitForBit) {
  const Breather first(7, cube(48, 8.0)), second(7, cube(48, 8.0));
  const BreathingState state = first.acquisition.phases[5].state;
  const Phantom::Frame a = first.phantom.frame(state, 2), b = second.phantom.frame(state, 1);
  EXPECT_EQ(a.ct.voxels, b.ct.voxels);
  EXPECT_EQ(a.labels.voxels, b.labels.voxels);
  EXPECT_TRUE(std::equal(a.field.voxels.begin(), a.field.voxels.end(), b.field.voxels.begin()));
}

// FNV-1a over the bytes of a volume's voxels: a fingerprint of the ideal phantom's output.
template <typename T>
std::uint64_t fingerprint(const volume::Volume<T>& volume) {
  std::uint64_t hash = 0xcbf29ce484222325ull;
  const auto* bytes = reinterpret_cast<const unsigned char*>(volume.voxels.data());
  for (std::size_t n = 0; n < volume.voxels.size() * sizeof(T); ++n)
    hash = (hash ^ bytes[n]) * 0x100000001b3ull;
  return hash;
}

// The ideal phantom (the default) is what the tests, benchmarks and recorded numbers were made
// on: the clinical options must leave it unchanged to the bit. The fingerprints were taken
// before the clinical options existed.
TEST(Phantom, IdealOutputIsUnchangedToTheBit) {
  const Breather breather(5, cube(32, 12.0));
  const Phantom::Frame frame = breather.phantom.frame(breather.acquisition.phases[6].state, 2);
  EXPECT_EQ(fingerprint(frame.ct), 8638831550976568303ull);
  EXPECT_EQ(fingerprint(frame.labels), 18004746141537125923ull);
  EXPECT_EQ(fingerprint(frame.field), 816141316806105598ull);
  EXPECT_EQ(fingerprint(breather.phantom.field(breather.acquisition.phases[9].state)),
            11600224181903290728ull);
}

TEST(Phantom, DifferentSeedsGiveDifferentPatients) {
  const Breather one(1, cube(48, 8.0)), two(2, cube(48, 8.0));
  EXPECT_NE(one.patient.anatomy.body_half_width_mm, two.patient.anatomy.body_half_width_mm);
  EXPECT_NE(one.patient.breathing.period_s, two.patient.breathing.period_s);
  const Phantom::Frame a = one.phantom.frame(one.reference()),
                       b = two.phantom.frame(two.reference());
  std::size_t labels_differ = 0;
  for (std::size_t n = 0; n < a.labels.voxels.size(); ++n)
    labels_differ += a.labels.voxels[n] != b.labels.voxels[n];
  EXPECT_GT(labels_differ, a.labels.voxels.size() / 50);
}

TEST(Phantom, EveryLabelIsPresentWithAPlausibleVolume) {
  // Ranges in ml for an adult at maximum inhalation (the lungs of this short thorax are small).
  const std::map<Tissue, std::pair<double, double>> plausible{
      {Tissue::body, {8000, 40000}},     {Tissue::lung_left, {700, 4000}},
      {Tissue::lung_right, {700, 4500}}, {Tissue::liver, {700, 2500}},
      {Tissue::tumour, {1, 60}},         {Tissue::ribs, {150, 1200}},
      {Tissue::spine, {250, 1500}},      {Tissue::heart, {250, 1200}},
      {Tissue::kidney_left, {40, 300}},  {Tissue::kidney_right, {40, 300}},
      {Tissue::spleen, {50, 450}},       {Tissue::stomach, {80, 800}},
      {Tissue::aorta, {40, 300}},        {Tissue::sternum, {10, 200}},
  };
  for (std::uint64_t seed : {1, 2, 3}) {
    const Breather breather(seed, cube(64, 6.0));
    const auto volumes = label_volumes_ml(breather.phantom.frame(breather.reference()).labels);
    for (const auto& [tissue, range] : plausible) {
      const double ml = volumes.contains(id(tissue)) ? volumes.at(id(tissue)) : 0.0;
      EXPECT_GE(ml, range.first) << "seed " << seed << " label " << id(tissue);
      EXPECT_LE(ml, range.second) << "seed " << seed << " label " << id(tissue);
    }
  }
}

TEST(Phantom, TumourLiesInsideTheLiverForEverySeed) {
  const volume::Geometry grid = cube(16, 24.0);
  for (std::uint64_t seed = 1; seed <= 30; ++seed) {
    const Patient patient = Patient::from_seed(seed);
    const Phantom phantom(patient, grid, {});
    const dvec3 centre = patient.anatomy.tumour_centre_mm;
    EXPECT_EQ(phantom.anatomy_at(centre).label, id(Tissue::tumour)) << "seed " << seed;
    const double beyond = patient.anatomy.tumour_radius_mm + 6.0;  // past the lobulation
    for (const dvec3 direction : {dvec3(1, 0, 0), dvec3(-1, 0, 0), dvec3(0, 1, 0), dvec3(0, -1, 0),
                                  dvec3(0, 0, 1), dvec3(0, 0, -1)})
      EXPECT_EQ(phantom.anatomy_at(centre + beyond * direction).label, id(Tissue::liver))
          << "seed " << seed << " towards " << direction.x << "," << direction.y << ","
          << direction.z;
  }
}

TEST(Phantom, LabelNamesAreUniqueWithFixedIds) {
  std::set<std::string_view> names;
  std::int32_t expected_id = 0;
  for (const auto& [tissue, name] : tissue_names()) {
    EXPECT_EQ(id(tissue), expected_id++);
    EXPECT_TRUE(names.insert(name).second) << name;
  }
  for (const char* required : {"body", "lung_left", "lung_right", "liver", "tumour", "ribs",
                               "spine", "heart", "kidney_left", "kidney_right"})
    EXPECT_TRUE(names.contains(required)) << required;
}

TEST(Spirometry, BreathsVaryInDepthAndLengthAndTheBaselineDrifts) {
  const Patient patient = Patient::from_seed(4);
  const SpirometrySignal signal(patient);
  const double inhale = patient.breathing.inhale_fraction;
  std::vector<double> peaks, troughs, lengths;
  for (int cycle = 1; cycle <= 10; ++cycle) {
    peaks.push_back(signal.volume_ml(signal.time_of_cycle(cycle + inhale)));
    troughs.push_back(signal.volume_ml(signal.time_of_cycle(cycle)));
    lengths.push_back(signal.time_of_cycle(cycle + 1) - signal.time_of_cycle(cycle));
  }
  auto spread = [](const std::vector<double>& values) {
    auto [low, high] = std::minmax_element(values.begin(), values.end());
    return *high - *low;
  };
  EXPECT_GT(spread(peaks), 0.05 * patient.breathing.tidal_volume_ml);
  EXPECT_GT(spread(troughs), 5.0);  // ml: the end-expiratory level wanders
  EXPECT_GT(spread(lengths), 0.03 * patient.breathing.period_s);
}

TEST(Spirometry, AcquisitionCoversOneCycleFromEndOfInhalation) {
  const Patient patient = Patient::from_seed(5);
  const SpirometrySignal signal(patient);
  const Acquisition acquisition = acquire_cycle(signal, 14);
  ASSERT_EQ(acquisition.phases.size(), 14u);
  const auto& phases = acquisition.phases;
  for (std::size_t j = 1; j < phases.size(); ++j) EXPECT_GT(phases[j].time_s, phases[j - 1].time_s);
  for (const auto& p : phases)
    EXPECT_LE(p.state.volume_ml, phases[acquisition.reference].state.volume_ml);
  EXPECT_LT(phases[3].state.flow_ml_s, 0);   // exhaling after end of inhalation
  EXPECT_GT(phases[11].state.flow_ml_s, 0);  // inhaling towards the next one
  const double length = phases.back().time_s - phases.front().time_s;
  EXPECT_NEAR(length, 13.0 / 14.0 * patient.breathing.period_s, 0.25 * patient.breathing.period_s);
}

TEST(PhantomMotion, ReferencePhaseFieldIsExactlyZero) {
  const Breather breather(1, cube(48, 8.0));
  const Phantom::Frame frame = breather.phantom.frame(breather.reference());
  for (const glm::vec3& u : frame.field.voxels) ASSERT_EQ(u, glm::vec3(0.0f));
}

TEST(PhantomMotion, SpineStaysWhileTheDiaphragmMovesCentimetres) {
  const Breather breather(1, cube(64, 6.0));
  const Phantom::Frame frame = breather.phantom.frame(breather.deepest_exhale());
  double spine_max = 0, ribs_max = 0, liver_caudal = 0;
  for (std::size_t n = 0; n < frame.labels.voxels.size(); ++n) {
    const glm::vec3 u = frame.field.voxels[n];
    const std::int32_t label = frame.labels.voxels[n];
    if (label == id(Tissue::spine)) spine_max = std::max(spine_max, double(glm::length(u)));
    if (label == id(Tissue::ribs)) ribs_max = std::max(ribs_max, double(glm::length(u)));
    if (label == id(Tissue::liver)) liver_caudal = std::max(liver_caudal, double(-u.z));
  }
  EXPECT_LT(spine_max, 0.5);
  EXPECT_LT(ribs_max, 10.0);
  EXPECT_GT(liver_caudal, 15.0);  // exhaled liver lies higher: into the reference is down
}

TEST(PhantomMotion, LungsSlideAlongTheChestWall) {
  // Along a line from the lower right lung out through the lateral chest wall, at exhalation,
  // the cranio-caudal (tangential) motion jumps at the pleura; the lateral (normal) one doesn't.
  const Breather breather(1, cube(16, 24.0));
  const BreathingState exhale = breather.deepest_exhale();
  const double z = breather.patient.anatomy.dome_right_z_mm + 60.0;
  double largest_jump = 0, normal_jump_there = 0, x_there = 0;
  dvec3 previous = breather.phantom.displacement(dvec3(-100, 0, z), exhale);
  for (double x = -100.25; x > -190; x -= 0.25) {
    const dvec3 u = breather.phantom.displacement(dvec3(x, 0, z), exhale);
    if (std::abs(u.z - previous.z) > largest_jump) {
      largest_jump = std::abs(u.z - previous.z);
      normal_jump_there = std::abs(u.x - previous.x);
      x_there = x;
    }
    previous = u;
  }
  EXPECT_GT(largest_jump, 5.0);
  EXPECT_LT(normal_jump_there, 0.5);
  const auto inside = breather.phantom.displacement(dvec3(x_there + 2.0, 0, z), exhale);
  EXPECT_EQ(breather.phantom.anatomy_at(dvec3(x_there + 2.0, 0, z) + inside).label,
            id(Tissue::lung_right));
  const auto outside = breather.phantom.displacement(dvec3(x_there - 2.0, 0, z), exhale);
  EXPECT_NE(breather.phantom.anatomy_at(dvec3(x_there - 2.0, 0, z) + outside).label,
            id(Tissue::lung_right));
}

TEST(PhantomMotion, InhaleAndExhaleDifferAtTheSameVolume) {
  const Breather breather(1, cube(16, 24.0));
  const auto& phases = breather.acquisition.phases;
  const double start = phases.front().time_s;
  const double end = breather.signal.time_of_cycle(breather.signal.cycles(start) + 1.0);
  double deepest = start;
  for (const auto& p : phases)
    if (p.state.volume_ml < breather.signal.volume_ml(deepest)) deepest = p.time_s;
  const double middle_ml =
      0.5 * (breather.reference().volume_ml + breather.signal.volume_ml(deepest));
  // The time in (low, high) at which the volume crosses middle_ml.
  auto crossing = [&](double low, double high) {
    const bool falling = breather.signal.volume_ml(low) > middle_ml;
    for (int n = 0; n < 60; ++n) {
      const double t = 0.5 * (low + high);
      ((breather.signal.volume_ml(t) > middle_ml) == falling ? low : high) = t;
    }
    return breather.signal.at(0.5 * (low + high));
  };
  const BreathingState exhaling = crossing(start, deepest), inhaling = crossing(deepest, end);
  ASSERT_NEAR(exhaling.volume_ml, inhaling.volume_ml, 0.01);
  ASSERT_LT(exhaling.flow_ml_s, 0);
  ASSERT_GT(inhaling.flow_ml_s, 0);
  const dvec3 liver = breather.patient.anatomy.tumour_centre_mm;
  const dvec3 difference = breather.phantom.displacement(liver, inhaling) -
                           breather.phantom.displacement(liver, exhaling);
  EXPECT_GT(glm::length(difference), 1.5);
}

TEST(PhantomMotion, MotionIsMildlyNonLinearSoTheLinearModelLeavesAMeasurableError) {
  // Least squares of u = a1·v + a2·v' + a3 (paper eq. 2) over the 14 phases, in the lower
  // right lung, 4 cm above the dome: the liver below moves almost linearly (≈ 0.3 mm error),
  // the lung above the moving dome less so.
  const Breather breather(1, cube(16, 24.0));
  const dvec3 lower_lung(-60.0, 0.0, breather.patient.anatomy.dome_right_z_mm + 40.0);
  ASSERT_EQ(breather.phantom.anatomy_at(lower_lung).label, id(Tissue::lung_right));
  glm::dmat3 normal(0.0);                        // SᵀS
  glm::dmat3 moments(0.0);                       // columns: Sᵀu for x, y, z
  std::vector<std::pair<dvec3, dvec3>> samples;  // (v, v', 1), u
  for (const auto& p : breather.acquisition.phases) {
    const dvec3 row(p.state.volume_ml, p.state.flow_ml_s, 1.0);
    const dvec3 u = breather.phantom.displacement(lower_lung, p.state);
    normal += glm::outerProduct(row, row);
    for (int axis = 0; axis < 3; ++axis) moments[axis] += row * u[axis];
    samples.emplace_back(row, u);
  }
  const glm::dmat3 inverse = glm::inverse(normal);
  double worst_residual = 0, largest_motion = 0;
  for (const auto& [row, u] : samples) {
    dvec3 fitted;
    for (int axis = 0; axis < 3; ++axis) fitted[axis] = glm::dot(row, inverse * moments[axis]);
    worst_residual = std::max(worst_residual, glm::length(u - fitted));
    largest_motion = std::max(largest_motion, glm::length(u));
  }
  EXPECT_GT(worst_residual, 0.5);                   // mm: measurable by a registration
  EXPECT_LT(worst_residual, 0.2 * largest_motion);  // and mild
}

TEST(PhantomMotion, FieldsFoldNowhereExceptAtTheSlidingInterface) {
  const Breather breather(1, cube(48, 8.0));
  const JacobianDeterminant jacobian =
      jacobian_determinant(breather.phantom.field(breather.deepest_exhale()));
  EXPECT_LT(jacobian.folded_fraction, 0.005);
}

// Warping the reference by the true field reproduces every phase, up to what a voxel image
// cannot hold: the trilinear interpolation of partial-volume edges (the noise is carried
// exactly), and for labels the nearest-voxel rounding of organ surfaces. The stated tolerance
// at 3 mm voxels: mean absolute difference inside the body ≤ 20 HU; DICE ≥ 0.98 for the liver,
// the right lung and the body outline. Voxels whose x + u(x) leaves the grid are not compared:
// the reference never saw that tissue.
TEST(PhantomWarp, WarpingTheReferenceByTheTrueFieldReproducesEachPhase) {
  const Patient patient = Patient::from_seed(1);
  // 64³ of 3 mm around the right dome: the liver and right lung, where motion is largest.
  const volume::Geometry grid = cube(64, 3.0, dvec3(-60.0, 0.0, patient.anatomy.dome_right_z_mm));
  const Breather breather(1, grid);
  const Phantom::Frame reference = breather.phantom.frame(breather.reference());
  for (const PhaseSample& phase : breather.acquisition.phases) {
    SCOPED_TRACE(testing::Message() << "phase " << phase.phase);
    const Phantom::Frame truth = breather.phantom.frame(phase.state);
    const volume::Image warped = warp_image(reference.ct, truth.field, -1000.0f);
    const volume::Labels warped_labels = warp_labels(reference.labels, truth.field);
    double difference = 0, unwarped = 0;
    std::size_t compared = 0;
    // Per label: voxels in the truth, in the warped reference, in both. Key -1: the body
    // outline (any label but background).
    std::map<std::int32_t, std::array<std::size_t, 3>> overlap;
    auto count = [&](std::int32_t key, bool in_truth, bool in_warped) {
      overlap[key][0] += in_truth;
      overlap[key][1] += in_warped;
      overlap[key][2] += in_truth && in_warped;
    };
    for (int k = 0; k < grid.size.z; ++k)
      for (int j = 0; j < grid.size.y; ++j)
        for (int i = 0; i < grid.size.x; ++i) {
          const std::size_t n = grid.index(i, j, k);
          const dvec3 seen =
              grid.to_ijk(grid.to_xyz(dvec3(i, j, k)) + dvec3(truth.field.voxels[n]));
          if (glm::any(glm::lessThan(seen, dvec3(0.0))) ||
              glm::any(glm::greaterThan(seen, dvec3(grid.size - 1))))
            continue;
          const std::int32_t label = truth.labels.voxels[n], carried = warped_labels.voxels[n];
          for (Tissue organ : {Tissue::liver, Tissue::lung_right})
            count(id(organ), label == id(organ), carried == id(organ));
          count(-1, label != 0, carried != 0);
          if (label == 0) continue;
          difference += std::abs(warped.voxels[n] - truth.ct.voxels[n]);
          unwarped += std::abs(reference.ct.voxels[n] - truth.ct.voxels[n]);
          ++compared;
        }
    ASSERT_GT(compared, grid.voxel_count() / 2);
    EXPECT_LE(difference / compared, 20.0);
    if (phase.phase != breather.acquisition.reference) {
      EXPECT_LT(difference, unwarped);  // the motion is what the field explains
    }
    auto dice = [&](std::int32_t label) {
      const auto& o = overlap[label];
      return 2.0 * o[2] / double(o[0] + o[1]);
    };
    EXPECT_GE(dice(id(Tissue::liver)), 0.98);
    EXPECT_GE(dice(id(Tissue::lung_right)), 0.98);
    EXPECT_GE(dice(-1), 0.98);
  }
}

// --- The clinical scanner.

// Pearson's correlation of the CT noise of two phases where neither moves (the field is exactly
// 0 in both, behind the front of the spine): there the anatomy is the same, so it cancels.
double noise_correlation(const Breather& breather, BreathingState a, BreathingState b,
                         double* sd_hu) {
  const Phantom::Frame first = breather.phantom.frame(a), second = breather.phantom.frame(b);
  const volume::Geometry& g = first.ct.geometry;
  double sum_a = 0, sum_b = 0, sum_aa = 0, sum_bb = 0, sum_ab = 0;
  std::size_t count = 0;
  for (int k = 0; k < g.size.z; ++k)
    for (int j = 0; j < g.size.y; ++j)
      for (int i = 0; i < g.size.x; ++i) {
        const std::size_t n = g.index(i, j, k);
        if (first.field.voxels[n] != glm::vec3(0.0f) || second.field.voxels[n] != glm::vec3(0.0f) ||
            first.labels.voxels[n] == id(Tissue::background))
          continue;
        const dvec3 xyz = g.to_xyz(dvec3(i, j, k));
        const double anatomy = breather.phantom.clinical_anatomy_at(xyz, dvec3(0.0), a).hu;
        const double na = first.ct.voxels[n] - anatomy, nb = second.ct.voxels[n] - anatomy;
        sum_a += na, sum_b += nb, sum_aa += na * na, sum_bb += nb * nb, sum_ab += na * nb;
        ++count;
      }
  EXPECT_GT(count, 5000u);  // so that an uncorrelated noise's ρ is within ±0.05 (3.5 σ)
  const double mean_a = sum_a / count, mean_b = sum_b / count;
  const double var_a = sum_aa / count - mean_a * mean_a, var_b = sum_bb / count - mean_b * mean_b;
  *sd_hu = std::sqrt(var_a);
  return (sum_ab / count - mean_a * mean_b) / std::sqrt(var_a * var_b);
}

TEST(PhantomClinical, EveryPhaseHasNoiseOfItsOwn) {
  const volume::Geometry grid = cube(40, 10.0);
  const Breather clinical(3, grid, Scanner::clinical(grid));
  const BreathingState reference = clinical.reference(), exhale = clinical.deepest_exhale();
  double sd_hu = 0;
  EXPECT_LT(std::abs(noise_correlation(clinical, reference, exhale, &sd_hu)), 0.05);
  EXPECT_NEAR(sd_hu, 20.0, 1.0);
  // The ideal scanner carries one noise by the motion: where nothing moves, it is the same.
  Scanner ideal_noise = Scanner::clinical(grid);
  ideal_noise.noise_per_phase = false;
  const Breather carried(3, grid, ideal_noise);
  EXPECT_GT(noise_correlation(carried, reference, exhale, &sd_hu), 0.99);
}

// The mean HU of lung parenchyma (lung labels, vessels left out by their HU).
double lung_parenchyma_hu(const Phantom::Frame& frame) {
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t n = 0; n < frame.ct.voxels.size(); ++n) {
    const std::int32_t label = frame.labels.voxels[n];
    if ((label == id(Tissue::lung_left) || label == id(Tissue::lung_right)) &&
        frame.ct.voxels[n] < -600) {
      sum += frame.ct.voxels[n];
      ++count;
    }
  }
  return sum / count;
}

TEST(PhantomClinical, LungsAreDenserAtExhalationByTheirLostAir) {
  const volume::Geometry grid = cube(48, 8.0);
  for (std::uint64_t seed : {1, 4}) {
    SCOPED_TRACE(testing::Message() << "seed " << seed);
    const Breather clinical(seed, grid, Scanner::clinical(grid));
    const double denser = lung_parenchyma_hu(clinical.phantom.frame(clinical.deepest_exhale())) -
                          lung_parenchyma_hu(clinical.phantom.frame(clinical.reference()));
    EXPECT_GT(denser, 12.0);  // HU; measured 17 and 21
    EXPECT_LT(denser, 80.0);
    const Breather ideal(seed, grid);
    const double ideal_denser = lung_parenchyma_hu(ideal.phantom.frame(ideal.deepest_exhale())) -
                                lung_parenchyma_hu(ideal.phantom.frame(ideal.reference()));
    EXPECT_LT(std::abs(ideal_denser), 5.0);
  }
}

// The distance over which HU rises from 10 % to 90 % of the way from `low_hu` to `high_hu`
// along a line (the first crossing of each), sampled every 0.05 mm.
double rise_mm(const std::function<double(double)>& hu_at, double from, double to, double low_hu,
               double high_hu) {
  double at_10 = NAN, at_90 = NAN;
  for (double t = from; t <= to; t += 0.05) {
    const double fraction = (hu_at(t) - low_hu) / (high_hu - low_hu);
    if (std::isnan(at_10) && fraction >= 0.1) at_10 = t;
    if (std::isnan(at_90) && fraction >= 0.9) at_90 = t;
  }
  return at_90 - at_10;
}

TEST(PhantomClinical, SlicesBlurAlongZOverTheirThickness) {
  // 1.5 mm in plane, 5 mm slices: at the top of the right dome, up from the diaphragm muscle
  // (35 HU) into the lung (−850), the edge is as wide as a slice.
  volume::Geometry grid = cube(16, 1.5);
  grid.spacing_mm.z = 5.0;
  const Breather ideal(2, grid), clinical(2, grid, Scanner::clinical(grid));
  const BreathingState reference = ideal.reference();
  const Patient& patient = ideal.patient;
  const double cavity_width = patient.anatomy.body_half_width_mm - 2.0 - patient.anatomy.fat_mm -
                              patient.anatomy.chest_wall_mm;
  const dvec3 top(-0.42 * cavity_width, 0.0, patient.anatomy.dome_right_z_mm);
  auto along_z = [&](const Breather& b) {
    return [&, top](double dz) {
      return double(b.phantom.clinical_anatomy_at(top + dvec3(0, 0, dz), dvec3(0.0), reference).hu);
    };
  };
  const double ideal_rise = rise_mm(along_z(ideal), -2.0, 12.0, 35, -850);
  const double clinical_rise = rise_mm(along_z(clinical), -2.0, 12.0, 35, -850);
  EXPECT_NEAR(ideal_rise, 0.8 * 1.5, 0.3);
  EXPECT_GT(clinical_rise, 3.0);  // about 0.8 of the 5 mm box, widened by the edge
  EXPECT_LT(clinical_rise, 6.0);
}

TEST(PhantomSorting, SlabsGoToDistinctPhasesButTheReferenceAndShowANeighbour) {
  const volume::Geometry grid = cube(64, 6.0);
  const Breather breather(2, grid);
  const auto slabs = mis_sorted_slabs(breather.patient, breather.acquisition, grid, 5);
  ASSERT_EQ(slabs.size(), 14u);
  int count = 0;
  for (int phase = 0; phase < 14; ++phase) {
    if (!slabs[phase]) continue;
    ++count;
    const MisSortedSlab& slab = *slabs[phase];
    EXPECT_NE(phase, breather.acquisition.reference);
    EXPECT_TRUE(slab.from_phase == (phase + 1) % 14 || slab.from_phase == (phase + 13) % 14);
    EXPECT_EQ(slab.state, breather.acquisition.phases[slab.from_phase].state);
    EXPECT_EQ(slab.last_slice - slab.first_slice + 1, 7);  // 40 mm of 6 mm slices
    EXPECT_GE(slab.first_slice, 0);
    EXPECT_LT(slab.last_slice, grid.size.z);
  }
  EXPECT_EQ(count, 5);
  for (const auto& none : mis_sorted_slabs(breather.patient, breather.acquisition, grid, 0))
    EXPECT_FALSE(none);
}

// In the slab's slices a phase is the neighbour's, field and labels included (so the truth
// says what the image shows); elsewhere it is its own.
TEST(PhantomSorting, ASlabShowsItsPhaseInItsSlicesAndNowhereElse) {
  const volume::Geometry grid = cube(32, 12.0);
  const Breather breather(2, grid);
  const BreathingState own = breather.acquisition.phases[4].state;
  const MisSortedSlab slab{12, 15, 5, breather.acquisition.phases[5].state};
  const Phantom::Frame sorted = breather.phantom.frame(own, 2, &slab);
  const Phantom::Frame right = breather.phantom.frame(own),
                       neighbour = breather.phantom.frame(slab.state);
  std::size_t differ = 0;
  for (int k = 0; k < grid.size.z; ++k)
    for (int j = 0; j < grid.size.y; ++j)
      for (int i = 0; i < grid.size.x; ++i) {
        const std::size_t n = grid.index(i, j, k);
        const Phantom::Frame& expected = slab.contains(k) ? neighbour : right;
        ASSERT_EQ(sorted.ct.voxels[n], expected.ct.voxels[n]) << i << " " << j << " " << k;
        ASSERT_EQ(sorted.labels.voxels[n], expected.labels.voxels[n]);
        ASSERT_EQ(sorted.field.voxels[n], expected.field.voxels[n]);
        differ += slab.contains(k) && right.field.voxels[n] != neighbour.field.voxels[n];
      }
  EXPECT_GT(differ, 1000u);  // the neighbour breathes differently there
}

// --- Landmarks.

std::vector<BreathingState> states_of(const Breather& breather) {
  std::vector<BreathingState> states;
  for (const PhaseSample& phase : breather.acquisition.phases) states.push_back(phase.state);
  return states;
}

TEST(PhantomLandmarks, LieAtStructureInTheirOrgansAndAreSeenWhereTheMotionCarriesThem) {
  volume::Geometry grid = cube(128, 3.0);  // the clinical default: 3 × 3 × 5 mm
  grid.spacing_mm.z = 5.0;
  grid.origin_mm.z = -317.5;
  const Breather breather(1, grid, Scanner::clinical(grid));
  const std::vector<BreathingState> states = states_of(breather);
  const std::vector<Landmark> landmarks = breather.phantom.landmarks(300, states);
  std::map<std::string, int> regions;
  double worst_mm = 0, largest_motion_mm = 0;
  for (const Landmark& landmark : landmarks) {
    ASSERT_EQ(landmark.seen_xyz.size(), states.size());
    const std::int32_t label = breather.phantom.anatomy_at(landmark.reference_xyz).label;
    if (landmark.kind == "vessel branching") {
      EXPECT_EQ(label, id(landmark.tissue));
    }
    const bool lung = landmark.tissue == Tissue::lung_left || landmark.tissue == Tissue::lung_right;
    ++regions[lung ? "lungs" : landmark.tissue == Tissue::liver ? "liver" : "body"];
    for (std::size_t phase = 0; phase < states.size(); ++phase) {
      const dvec3 x = landmark.seen_xyz[phase];
      const dvec3 carried = x + breather.phantom.displacement(x, states[phase]);
      worst_mm = std::max(worst_mm, glm::length(carried - landmark.reference_xyz));
      largest_motion_mm = std::max(largest_motion_mm, glm::length(x - landmark.reference_xyz));
      const dvec3 ijk = grid.to_ijk(x);
      EXPECT_TRUE(glm::all(glm::greaterThanEqual(ijk, dvec3(1.0))) &&
                  glm::all(glm::lessThanEqual(ijk, dvec3(grid.size - 2))));
    }
  }
  EXPECT_EQ(landmarks.size(), 300u);
  EXPECT_EQ(regions["lungs"], 200);
  EXPECT_EQ(regions["liver"], 60);
  EXPECT_EQ(regions["body"], 40);
  EXPECT_LT(worst_mm, 1e-3);
  EXPECT_GT(largest_motion_mm, 15.0);  // they move with the lungs and liver, by centimetres
  // Spread out: no two closer than two voxels.
  for (std::size_t a = 0; a < landmarks.size(); ++a)
    for (std::size_t b = a + 1; b < landmarks.size(); ++b)
      ASSERT_GT(glm::length(landmarks[a].reference_xyz - landmarks[b].reference_xyz), 6.0);
}

// In a phase with a mis-sorted slab, a landmark is where that phase's image shows it: in the
// slab by the slab's state, elsewhere by the phase's own.
TEST(PhantomLandmarks, FollowTheSlabThatAPhaseShows) {
  const volume::Geometry grid = cube(48, 8.0);
  const Breather breather(1, grid);
  const std::vector<BreathingState> states = states_of(breather);
  const auto slabs = mis_sorted_slabs(breather.patient, breather.acquisition, grid, 6);
  const std::vector<Landmark> landmarks = breather.phantom.landmarks(300, states, slabs);
  ASSERT_GT(landmarks.size(), 100u);  // fewer vessels are a voxel wide at 8 mm
  int in_slabs = 0;
  for (const Landmark& landmark : landmarks)
    for (std::size_t phase = 0; phase < states.size(); ++phase) {
      const dvec3 x = landmark.seen_xyz[phase];
      const int k = int(std::floor(grid.to_ijk(x).z + 0.5));
      const bool in_slab = slabs[phase] && slabs[phase]->contains(k);
      in_slabs += in_slab;
      const BreathingState shown = in_slab ? slabs[phase]->state : states[phase];
      EXPECT_LT(glm::length(x + breather.phantom.displacement(x, shown) - landmark.reference_xyz),
                1e-3);
    }
  EXPECT_GT(in_slabs, 20);
}

}  // namespace
}  // namespace tidal::motion
