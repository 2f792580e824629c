#include "motion/model_building.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <string_view>

#include "motion/field_algebra.hpp"
#include "motion/phantom.hpp"

namespace tidal::motion {
namespace {

namespace fs = std::filesystem;

// The phase number of a file named phase-NN.EXT in one of the image formats libs/volume reads,
// or nullopt. (By hand: GCC 12's std::regex trips -Wmaybe-uninitialized in sanitizer builds.)
std::optional<int> phase_of(const std::string& name) {
  constexpr std::string_view prefix = "phase-";
  if (!name.starts_with(prefix)) return std::nullopt;
  const std::size_t digits_end = name.find_first_not_of("0123456789", prefix.size());
  if (digits_end == prefix.size() || digits_end == std::string::npos ||
      digits_end - prefix.size() > 6)
    return std::nullopt;
  const std::string_view extension = std::string_view(name).substr(digits_end);
  for (std::string_view known : {".nii.gz", ".nii", ".mha", ".mhd"})
    if (extension == known)
      return std::stoi(name.substr(prefix.size(), digits_end - prefix.size()));
  return std::nullopt;
}

std::string phase_list(const std::map<int, fs::path>& files) {
  std::string names;
  for (const auto& [phase, path] : files)
    names += (names.empty() ? "" : ", ") + path.filename().string();
  return names.empty() ? "none" : names;
}

}  // namespace

Study find_study(const fs::path& folder, std::optional<int> reference_phase) {
  std::error_code error;
  if (!fs::is_directory(folder, error))
    throw StudyError(
        fmt::format("{}: not a folder; give the 4D study folder (phase-NN.nii.gz, "
                    "labels-NN.nii.gz of the reference phase, surrogate.csv)",
                    folder.string()));
  Study study;
  study.folder = folder;
  const fs::path csv = folder / "surrogate.csv";
  if (!fs::exists(csv))
    throw StudyError(
        fmt::format("{}: missing; a 4D study needs one row per phase with the "
                    "columns phase,time_s,volume_ml,flow_ml_s,reference",
                    csv.string()));
  study.surrogate = read_surrogate_table(csv);

  std::map<int, fs::path> files;
  for (const auto& entry : fs::directory_iterator(folder)) {
    const std::string name = entry.path().filename().string();
    const std::optional<int> found = phase_of(name);
    if (!found) continue;
    const int phase = *found;
    if (files.contains(phase))
      throw StudyError(fmt::format("{}: phase {} is in two files, {} and {}; keep one",
                                   folder.string(), phase, files[phase].filename().string(), name));
    files[phase] = entry.path();
  }
  const std::size_t rows = study.surrogate.phases.size();
  for (const SurrogatePhase& row : study.surrogate.phases) {
    if (!files.contains(row.phase))
      throw StudyError(fmt::format(
          "{}: no image of phase {} (phase-{:02}.nii.gz), which {} lists; the study has {}; "
          "give one image per row of surrogate.csv",
          folder.string(), row.phase, row.phase, csv.string(), phase_list(files)));
    study.phase_images.push_back(files[row.phase]);
  }
  if (files.size() != rows) {
    std::map<int, fs::path> extra;
    for (const auto& [phase, path] : files)
      if (phase < 0 || std::size_t(phase) >= rows) extra[phase] = path;
    throw StudyError(fmt::format(
        "{}: {} phase images but {} rows in {}; {} have no row: add their rows or remove them",
        folder.string(), files.size(), rows, csv.string(), phase_list(extra)));
  }
  if (reference_phase) {
    if (*reference_phase < 0 || std::size_t(*reference_phase) >= rows)
      throw StudyError(
          fmt::format("{}: no phase {} to be the reference; the study has phases 0 "
                      "to {}",
                      folder.string(), *reference_phase, rows - 1));
    study.surrogate.reference_phase = *reference_phase;
  }
  const int reference = study.surrogate.reference_phase;
  for (const char* extension : {".nii.gz", ".nii", ".mha", ".mhd"}) {
    const fs::path labels = folder / fmt::format("labels-{:02}{}", reference, extension);
    if (fs::exists(labels)) {
      study.reference_labels = labels;
      return study;
    }
  }
  throw StudyError(fmt::format(
      "{}: no labels of the reference phase {} (labels-{:02}.nii.gz); the model package "
      "carries them and the lung mask comes from them: add the label map of phase {}",
      folder.string(), reference, reference, reference));
}

std::vector<Region> tissue_regions(const volume::Labels& labels) {
  std::vector<Region> regions;
  for (const TissueName& tissue : tissue_names()) {
    const std::vector<std::int32_t> id = {std::int32_t(tissue.tissue)};
    regions.push_back({std::string(tissue.name), id, label_mask(labels, id)});
  }
  const std::vector<std::int32_t> lungs(std::begin(kLungLabels), std::end(kLungLabels));
  regions.push_back({"lungs", lungs, label_mask(labels, lungs)});
  return regions;
}

std::vector<Region> summary_regions(const volume::Labels& labels) {
  std::vector<std::int32_t> whole_body;
  for (const TissueName& tissue : tissue_names())
    if (tissue.tissue != Tissue::background) whole_body.push_back(std::int32_t(tissue.tissue));
  const std::vector<std::int32_t> lungs(std::begin(kLungLabels), std::end(kLungLabels));
  const std::vector<std::int32_t> liver = {std::int32_t(Tissue::liver)};
  return {{"whole_body", whole_body, label_mask(labels, whole_body)},
          {"lungs", lungs, label_mask(labels, lungs)},
          {"liver", liver, label_mask(labels, liver)}};
}

LeaveOneOut leave_one_phase_out(std::span<const BreathingState> states,
                                std::span<const volume::DisplacementField> fields,
                                std::span<const Region> regions, unsigned threads) {
  if (states.size() != fields.size())
    throw ModelError(
        fmt::format("leave-one-phase-out: {} states but {} fields", states.size(), fields.size()));
  LeaveOneOut result;
  for (const Region& region : regions) result.regions.push_back(region.name);
  result.mean_mm.assign(regions.size(), 0.0);
  std::size_t fitted = 0;
  for (std::size_t left_out = 0; left_out < states.size(); ++left_out) {
    LeftOutPhase phase{int(left_out), {}};
    std::vector<BreathingState> others;
    std::vector<std::size_t> index;
    for (std::size_t j = 0; j < states.size(); ++j)
      if (j != left_out) others.push_back(states[j]), index.push_back(j);
    // Fewer than three phases, or a surrogate the others alone cannot separate: no score.
    if (others.size() >= 3 && surrogate_condition_number(others) <= kMaxConditionNumber) {
      const RegressionModel model =
          fit_regression_model(others, [&](std::size_t j) { return fields[index[j]]; },
                               {.threads = threads, .progress = {}});
      const volume::DisplacementField predicted = model.evaluate(states[left_out], threads);
      for (std::size_t r = 0; r < regions.size(); ++r) {
        if (!regions[r].mask.geometry.same_grid(predicted.geometry))
          throw ModelError(fmt::format(
              "leave-one-phase-out: region {} lies on {}, the fields on {}", regions[r].name,
              regions[r].mask.geometry.describe(), predicted.geometry.describe()));
        phase.error.push_back(field_error(predicted, fields[left_out], regions[r].mask));
        result.mean_mm[r] += phase.error.back().mean_mm;
      }
      ++fitted;
    }
    result.phases.push_back(std::move(phase));
  }
  for (double& mean : result.mean_mm) mean = fitted ? mean / double(fitted) : 0.0;
  return result;
}

std::vector<BreathingState> training_grid(const SurrogateRange& range) {
  std::vector<BreathingState> states;
  for (double v :
       {range.volume_min_ml, (range.volume_min_ml + range.volume_max_ml) / 2, range.volume_max_ml})
    for (double flow : {range.flow_min_ml_s, (range.flow_min_ml_s + range.flow_max_ml_s) / 2,
                        range.flow_max_ml_s})
      states.push_back({v, flow});
  return states;
}

RegressionModel transfer_model(const RegressionModel& reference,
                               const volume::DisplacementField& psi,
                               const volume::DisplacementField& psi_inverse,
                               std::span<const BreathingState> states, unsigned threads) {
  if (!psi.geometry.same_grid(psi_inverse.geometry))
    throw ModelError(fmt::format("transfer: ψ lies on {}, its inverse on {}; invert ψ on its grid",
                                 psi.geometry.describe(), psi_inverse.geometry.describe()));
  auto transferred = [&](std::size_t j) {
    // Right to left: ψ, then the reference's motion, then ψ⁻¹ (compose(u, w) is w first).
    const volume::DisplacementField phi = reference.evaluate(states[j], threads);
    return compose(psi_inverse, compose(phi, psi, threads), threads);
  };
  return fit_regression_model(states, transferred, {.threads = threads, .progress = {}});
}

namespace {

// The states of an n × n grid over the range, corners included.
std::vector<BreathingState> state_grid(const SurrogateRange& range, int n) {
  std::vector<BreathingState> states;
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b) {
      const double s = double(a) / (n - 1), t = double(b) / (n - 1);
      states.push_back({range.volume_min_ml + s * (range.volume_max_ml - range.volume_min_ml),
                        range.flow_min_ml_s + t * (range.flow_max_ml_s - range.flow_min_ml_s)});
    }
  return states;
}

// 1 where det < min_determinant at any state; the smallest det and the most folded voxels.
std::vector<std::uint8_t> tearing_voxels(const RegressionModel& model,
                                         std::span<const BreathingState> states,
                                         const UnfoldOptions& options, double& min_det,
                                         std::size_t& folded) {
  std::vector<std::uint8_t> torn(model.voxel_count(), 0);
  min_det = INFINITY;
  folded = 0;
  for (const BreathingState& state : states) {
    const JacobianDeterminant jacobian =
        jacobian_determinant(model.evaluate(state, options.threads), options.threads);
    min_det = std::min(min_det, jacobian.min);
    folded = std::max(folded, jacobian.folded_voxels);
    for (std::size_t v = 0; v < torn.size(); ++v)
      if (jacobian.determinant.voxels[v] < options.min_determinant) torn[v] = 1;
  }
  return torn;
}

// `mask` grown by one voxel along each axis.
std::vector<std::uint8_t> dilated(const std::vector<std::uint8_t>& mask, const glm::ivec3& n) {
  std::vector<std::uint8_t> out(mask);
  const std::size_t step[3] = {1, std::size_t(n.x), std::size_t(n.x) * std::size_t(n.y)};
  for (int k = 0; k < n.z; ++k)
    for (int j = 0; j < n.y; ++j)
      for (int i = 0; i < n.x; ++i) {
        const std::size_t v = step[1] * j + step[2] * k + std::size_t(i);
        if (!mask[v]) continue;
        const int at[3] = {i, j, k};
        for (int axis = 0; axis < 3; ++axis) {
          if (at[axis] > 0) out[v - step[axis]] = 1;
          if (at[axis] + 1 < n[axis]) out[v + step[axis]] = 1;
        }
      }
  return out;
}

// Each masked voxel's value replaced by the mean of itself and its neighbours in the grid.
void smooth_where(std::vector<float>& values, const std::vector<std::uint8_t>& mask,
                  const glm::ivec3& n) {
  const std::vector<float> old(values);
  const std::size_t step[3] = {1, std::size_t(n.x), std::size_t(n.x) * std::size_t(n.y)};
  for (int k = 0; k < n.z; ++k)
    for (int j = 0; j < n.y; ++j)
      for (int i = 0; i < n.x; ++i) {
        const std::size_t v = step[1] * j + step[2] * k + std::size_t(i);
        if (!mask[v]) continue;
        const int at[3] = {i, j, k};
        for (int c = 0; c < 3; ++c) {
          float sum = old[3 * v + c];
          int count = 1;
          for (int axis = 0; axis < 3; ++axis) {
            if (at[axis] > 0) sum += old[3 * (v - step[axis]) + c], ++count;
            if (at[axis] + 1 < n[axis]) sum += old[3 * (v + step[axis]) + c], ++count;
          }
          values[3 * v + c] = sum / float(count);
        }
      }
}

}  // namespace

RegressionModel unfold_model(const RegressionModel& model, Unfolding& report,
                             const UnfoldOptions& options) {
  const std::vector<BreathingState> states =
      state_grid(model.training_range(), std::max(2, options.states_per_axis));
  const glm::ivec3 n = model.grid().size;
  std::vector<float> a[3];
  for (int k = 0; k < 3; ++k) {
    const std::span<const float> values = model.coefficient_values(k + 1);
    a[k].assign(values.begin(), values.end());
  }
  std::vector<std::uint8_t> smoothed(model.voxel_count(), 0);
  RegressionModel current = model;
  report = {};
  for (;; ++report.rounds) {
    double min_det = 0;
    std::size_t folded = 0;
    const std::vector<std::uint8_t> torn =
        tearing_voxels(current, states, options, min_det, folded);
    if (report.rounds == 0) report.min_before = min_det, report.folded_before = folded;
    report.min_after = min_det;
    report.folded_after = folded;
    report.settled = min_det >= options.min_determinant;
    if (report.settled || report.rounds == options.max_rounds) break;
    const std::vector<std::uint8_t> mask = dilated(torn, n);
    for (std::size_t v = 0; v < mask.size(); ++v) smoothed[v] |= mask[v];
    for (std::vector<float>& values : a) smooth_where(values, mask, n);
    current = RegressionModel(model.grid(), a[0], a[1], a[2], model.training_range());
  }
  report.voxels_smoothed = std::size_t(std::count(smoothed.begin(), smoothed.end(), 1));
  return current;
}

SurrogateCalibration calibrate_surrogate(std::span<const BreathingState> own,
                                         const SurrogateRange& training) {
  if (own.empty()) throw ModelError("surrogate calibration: no states");
  const auto [low, high] = std::minmax_element(
      own.begin(), own.end(),
      [](const BreathingState& a, const BreathingState& b) { return a.volume_ml < b.volume_ml; });
  const double own_range_ml = high->volume_ml - low->volume_ml;
  if (!(own_range_ml > 0))
    throw ModelError(
        fmt::format("surrogate calibration: every state has the volume {:g} ml, so "
                    "its range cannot be mapped onto the model's; give a whole "
                    "breathing cycle",
                    low->volume_ml));
  return {(training.volume_max_ml - training.volume_min_ml) / own_range_ml, low->volume_ml,
          training.volume_min_ml};
}

}  // namespace tidal::motion
