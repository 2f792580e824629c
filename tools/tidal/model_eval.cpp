// tidal model eval: how good a patient package's model is, against what is known: true
// fields at their surrogate values (the phantom's), true labels, landmark pairs, the model's
// own folding over its training range and its leave-one-phase-out error from the build.
// Every number comes from libs/motion/evaluation.
#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

#include "cli.hpp"
#include "model_cli.hpp"
#include "motion/field_algebra.hpp"
#include "motion/landmarks.hpp"
#include "motion/model_building.hpp"
#include "motion/surrogate_table.hpp"
#include "motion_cli.hpp"
#include "volume/io.hpp"

namespace tidal::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;
using volume::DisplacementField;

struct EvalArguments {
  std::string model, truth, truth_labels, picture;
  std::vector<std::string> landmarks;
  std::optional<double> landmark_volume_ml;  // required with --landmarks
  double landmark_flow_ml_s = 0;
  bool json = false;
  bool calibrate = false;
};

volume::Image magnitude(const DisplacementField& u) {
  volume::Image out(u.geometry);
  for (std::size_t n = 0; n < u.voxels.size(); ++n) out.voxels[n] = glm::length(u.voxels[n]);
  return out;
}

// What `tidal model eval` prints: the JSON object, or its lines of text. Each part of the
// evaluation adds its own.
struct Report {
  ordered_json json;
  std::vector<std::string> lines;
};

// --- --truth: the model against the true fields at each surrogate row's (v, v').

// The prediction's error in one region, over the phases of --truth.
struct RegionScore {
  double mean_mm = 0, p95_mm = 0, max_mm = 0, motion_mm = 0;
  std::size_t voxels = 0;
};

ordered_json score_json(const RegionScore& s) {
  return {{"mean", s.mean_mm},
          {"p95", s.p95_mm},
          {"max", s.max_mm},
          {"true_motion_mean", s.motion_mm},
          {"voxels", s.voxels}};
}

struct TruthScore {
  std::size_t phase_count = 0;
  std::vector<RegionScore> regions;  // as tissue_regions lists them
  ordered_json phases = ordered_json::array();
  motion::SurrogateCalibration calibration;  // the identity without --calibrate-surrogate
  // The phase of largest true lung motion, for the picture.
  int shown_phase = 0;
  std::optional<DisplacementField> shown_truth, shown_prediction;
};

// The true field of one row of --truth's surrogate.csv, on the model's grid.
DisplacementField read_true_field(const EvalArguments& args, int phase,
                                  const motion::RegressionModel& model) {
  const fs::path path = fs::path(args.truth) / fmt::format("true-field-{:02}.nii.gz", phase);
  if (!fs::exists(path))
    throw Failure(
        fmt::format("{}: missing; --truth takes a patient folder as `tidal phantom` writes it, "
                    "with a true field per row of surrogate.csv",
                    path.string()));
  DisplacementField truth = volume::read_field(path);
  if (!truth.geometry.same_grid(model.grid()))
    throw Failure(
        fmt::format("{} lies on {}, but the model of {} on {}; give the true fields of the "
                    "patient the package is of",
                    path.string(), grid_text(truth.geometry), args.model, grid_text(model.grid())));
  return truth;
}

TruthScore score_against_truth(const EvalArguments& args, const motion::RegressionModel& model,
                               const std::vector<motion::Region>& regions) {
  const motion::SurrogateTable table =
      motion::read_surrogate_table(fs::path(args.truth) / "surrogate.csv");
  TruthScore result;
  result.phase_count = table.phases.size();
  result.regions.resize(regions.size());
  if (args.calibrate)
    result.calibration = motion::calibrate_surrogate(table.states(), model.training_range());
  const double count = double(table.phases.size());
  double shown_motion = -1;
  for (const motion::SurrogatePhase& row : table.phases) {
    const DisplacementField truth = read_true_field(args, row.phase, model);
    const motion::BreathingState state = result.calibration(row.state);
    const DisplacementField prediction = model.evaluate(state);
    ordered_json phase = {{"phase", row.phase},
                          {"volume_ml", state.volume_ml},
                          {"flow_ml_s", state.flow_ml_s},
                          {"extrapolated", model.extrapolates(state)}};
    for (std::size_t r = 0; r < regions.size(); ++r) {
      const motion::ErrorStats error = motion::field_error(prediction, truth, regions[r].mask);
      const motion::ErrorStats motion = motion::field_magnitude(truth, regions[r].mask);
      // Every phase is scored in the same regions, so the mean of the means is the mean over
      // all phases' voxels; p95 is the mean of the phases' p95.
      RegionScore& score = result.regions[r];
      score.mean_mm += error.mean_mm / count;
      score.p95_mm += error.p95_mm / count;
      score.max_mm = std::max(score.max_mm, error.max_mm);
      score.motion_mm += motion.mean_mm / count;
      score.voxels = error.voxels;
      if (regions[r].name == "liver" || regions[r].name == "lungs")
        phase[regions[r].name] = error_json(error);
      if (regions[r].name == "lungs" && motion.mean_mm > shown_motion) {
        shown_motion = motion.mean_mm;
        result.shown_phase = row.phase;
        result.shown_truth = truth;
        result.shown_prediction = prediction;
      }
    }
    result.phases.push_back(phase);
  }
  return result;
}

void add_truth(Report& report, const TruthScore& truth, const EvalArguments& args,
               const std::vector<motion::Region>& regions) {
  ordered_json field_error;
  for (std::size_t r = 0; r < regions.size(); ++r)
    field_error[regions[r].name] = score_json(truth.regions[r]);
  report.json["truth"] = args.truth;
  if (args.calibrate)
    report.json["surrogate_calibration"] = {{"scale", truth.calibration.scale},
                                            {"own_min_ml", truth.calibration.own_min_ml},
                                            {"model_min_ml", truth.calibration.model_min_ml}};
  report.json["field_error_mm"] = field_error;
  report.json["phases"] = truth.phases;
  report.lines.push_back(
      fmt::format("{:<14} {:>9} {:>9} {:>9} {:>12}   |φ − u_true| in mm over {} phases of {}",
                  "region", "mean", "p95", "max", "true motion", truth.phase_count, args.truth));
  for (std::size_t r = 0; r < regions.size(); ++r) {
    const RegionScore& s = truth.regions[r];
    if (s.voxels > 0)
      report.lines.push_back(fmt::format("{:<14} {:>9.3f} {:>9.3f} {:>9.3f} {:>12.3f}",
                                         regions[r].name, s.mean_mm, s.p95_mm, s.max_mm,
                                         s.motion_mm));
  }
}

// --- --truth-labels: DICE of the package's labels against true ones, per region.

void add_dice(Report& report, const EvalArguments& args, const volume::PatientPackage& patient,
              const std::vector<motion::Region>& regions) {
  const volume::Labels truth = volume::read_labels(args.truth_labels);
  if (!truth.geometry.same_grid(patient.labels.geometry))
    throw Failure(
        fmt::format("{} lies on {}, but the labels of {} on {}; give labels of the package's CT",
                    args.truth_labels, grid_text(truth.geometry), args.model,
                    grid_text(patient.labels.geometry)));
  ordered_json dice;
  std::string text;
  for (const motion::Region& region : regions) {
    dice[region.name] = motion::dice(patient.labels, truth, region.ids);
    text += fmt::format("{}{} {:.3f}", text.empty() ? "" : ", ", region.name,
                        dice[region.name].get<double>());
  }
  report.json["truth_labels"] = args.truth_labels;
  report.json["dice"] = dice;
  report.lines.push_back(fmt::format("DICE against {}: {}", args.truth_labels, text));
}

// --- --landmarks: TRE = |p_A + φ(p_A; v, v') − p_B|, A the points seen at the state (v, v'),
// B the same points in the reference CT, where φ should carry them.

struct LandmarkScore {
  std::size_t points = 0;
  motion::BreathingState state;
  motion::ErrorStats tre, before;
};

LandmarkScore score_landmarks(const EvalArguments& args, const motion::RegressionModel& model) {
  const DisplacementField phi =
      model.evaluate(motion::BreathingState{*args.landmark_volume_ml, args.landmark_flow_ml_s});
  auto read = [&](const std::string& path) {
    return motion::read_points(path, motion::PointFormat::millimetres, phi.geometry);
  };
  const motion::PointFile seen = read(args.landmarks[0]), reference = read(args.landmarks[1]);
  // In the shape of every other error Tidal prints (evaluation.hpp).
  auto stats = [](const motion::TargetRegistrationError& e) {
    return motion::ErrorStats{e.mean_mm, e.p95_mm, e.max_mm, e.per_point_mm.size()};
  };
  return {seen.xyz_mm.size(),
          {*args.landmark_volume_ml, args.landmark_flow_ml_s},
          stats(motion::target_registration_error(seen, reference, &phi)),
          stats(motion::target_registration_error(seen, reference, nullptr))};
}

void add_landmarks(Report& report, const LandmarkScore& s) {
  report.json["landmarks"] = {{"points", s.points},
                              {"volume_ml", s.state.volume_ml},
                              {"flow_ml_s", s.state.flow_ml_s},
                              {"tre_mm", error_json(s.tre)},
                              {"before_mm", error_json(s.before)}};
  report.lines.push_back(fmt::format(
      "landmark TRE at v {:g} ml, v' {:g} ml/s: mean {:.3f} mm, max {:.3f} mm over {} points "
      "(before: mean {:.3f} mm)",
      s.state.volume_ml, s.state.flow_ml_s, s.tre.mean_mm, s.tre.max_mm, s.points,
      s.before.mean_mm));
}

// --- Folding over the training range: the model on the grid of states the transfer uses.

struct Folding {
  double jacobian_min = INFINITY;
  std::size_t folded_voxels = 0;  // the most of any state
};

Folding folding_over_training_range(const motion::RegressionModel& model) {
  Folding folding;
  for (const motion::BreathingState& state : motion::training_grid(model.training_range())) {
    const motion::JacobianDeterminant jacobian =
        motion::jacobian_determinant(model.evaluate(state));
    folding.jacobian_min = std::min(folding.jacobian_min, jacobian.min);
    folding.folded_voxels = std::max(folding.folded_voxels, jacobian.folded_voxels);
  }
  return folding;
}

void add_folding(Report& report, const Folding& f, const motion::RegressionModel& model) {
  report.json["jacobian"] = {
      {"min", f.jacobian_min},
      {"folded_voxels", f.folded_voxels},
      {"folded_fraction", double(f.folded_voxels) / double(model.voxel_count())}};
  report.lines.push_back(
      fmt::format("Jacobian over the training range: min {:.3f}, at most {} voxels fold",
                  f.jacobian_min, f.folded_voxels));
}

// --- What the build (or transfer) report beside the package measured, if it is there.

void add_build_report(Report& report, const std::string& package) {
  const fs::path path = report_beside(package);
  if (!fs::exists(path)) return;
  std::ifstream in(path);
  const ordered_json build = ordered_json::parse(in, nullptr, false);
  if (build.is_discarded()) return;
  if (build.contains("leave_one_phase_out")) {
    report.json["leave_one_phase_out_mm"] = build["leave_one_phase_out"]["mean_mm"];
    std::string text;
    for (const auto& [region, mean] : build["leave_one_phase_out"]["mean_mm"].items())
      text += fmt::format("{}{} {:.3f} mm", text.empty() ? "" : ", ", region, mean.get<double>());
    report.lines.push_back(fmt::format("leave-one-phase-out (from {}): {}", path.string(), text));
  }
  if (build.contains("inverse_consistency_mm"))
    report.json["inverse_consistency_mm"] = build["inverse_consistency_mm"];
}

// --- The picture, coronal: the CT with the package's labels; with --truth, |φ| and |u_true|
// on one scale and |φ − u_true| (scale ÷ 4) of the phase of largest lung motion.

volume::Figure evaluation_picture(const volume::PatientPackage& patient, const EvalArguments& args,
                                  const std::optional<TruthScore>& score) {
  const bool with_truth = score && score->shown_truth;
  volume::Figure figure{
      .title = fmt::format("Evaluation of the package's motion model{}, middle coronal slice",
                           with_truth ? fmt::format(" against the true motion of phase {:02} "
                                                    "(largest lung motion)",
                                                    score->shown_phase)
                                      : ""),
      .panels = {volume::labelled_panel(patient.ct, patient.labels, tissue_label_names(),
                                        "CT and the package's labels")},
      .source = args.model};
  if (!with_truth) return figure;
  const DisplacementField& truth = *score->shown_truth;
  const DisplacementField& prediction = *score->shown_prediction;
  const volume::Image truth_mm = magnitude(truth);
  const float largest =
      std::max(1.0f, *std::max_element(truth_mm.voxels.begin(), truth_mm.voxels.end()));
  DisplacementField error = prediction;
  for (std::size_t n = 0; n < error.voxels.size(); ++n) error.voxels[n] -= truth.voxels[n];
  figure.panels.push_back(
      volume::grey_panel(magnitude(prediction), "model motion |φ|", "mm", -1, 0.0f, largest));
  figure.panels.push_back(
      volume::grey_panel(truth_mm, "true motion |u_true|", "mm", -1, 0.0f, largest));
  figure.panels.push_back(volume::grey_panel(magnitude(error), "error |φ − u_true| (scale ÷ 4)",
                                             "mm", -1, 0.0f, largest / 4));
  figure.source = fmt::format(
      "model {}, truth {}", args.model,
      (fs::path(args.truth) / fmt::format("true-field-{:02}.nii.gz", score->shown_phase)).string());
  return figure;
}

void evaluate(const EvalArguments& args) {
  if (!args.landmarks.empty() && !args.landmark_volume_ml)
    throw BadUsage(
        "--landmarks needs --landmark-volume (and --landmark-flow, default 0): the breathing "
        "state the first file's points were seen at");
  run_reporting_failures([&] {
    const volume::PatientPackage patient = volume::read_patient(args.model);
    const motion::RegressionModel model = model_of(patient, args.model);
    const std::vector<motion::Region> regions = motion::tissue_regions(patient.labels);
    // The two keys every caller can rely on, empty when nothing was compared.
    Report report{{{"model", args.model},
                   {"dice", ordered_json::object()},
                   {"field_error_mm", ordered_json::object()}},
                  {}};
    std::optional<TruthScore> truth;
    if (!args.truth.empty()) {
      truth = score_against_truth(args, model, regions);
      add_truth(report, *truth, args, regions);
    }
    if (!args.truth_labels.empty()) add_dice(report, args, patient, regions);
    if (!args.landmarks.empty()) add_landmarks(report, score_landmarks(args, model));
    add_folding(report, folding_over_training_range(model), model);
    add_build_report(report, args.model);

    const fs::path picture_path =
        args.picture.empty()
            ? fs::path(picture_beside(args.model)).replace_extension().concat("-eval.png")
            : fs::path(args.picture);
    volume::write_png(picture_path, volume::draw(evaluation_picture(patient, args, truth)));
    fmt::print(stderr, "picture: {}\n", picture_path.string());
    report.json["picture"] = picture_path.string();

    if (args.json) {
      fmt::print("{}\n", report.json.dump());
      return;
    }
    fmt::print("{}\n", args.model);
    for (const std::string& line : report.lines) fmt::print("{}\n", line);
  });
}

}  // namespace

void add_model_eval_command(CLI::App& model) {
  static EvalArguments args;
  auto* cmd = model.add_subcommand(
      "eval", "Score a package's model: true fields, true labels, landmarks, folding");
  cmd->add_option("--model", args.model, "Patient package (.vdb)")->required();
  cmd->add_option("--truth", args.truth,
                  "Patient folder as `tidal phantom` writes it: surrogate.csv and "
                  "true-field-NN.nii.gz, compared with the model at each row's v and v'");
  cmd->add_flag("--calibrate-surrogate", args.calibrate,
                "With --truth: map the truth's own volume range onto the model's training range "
                "(v' by the same factor) before evaluating, for a model of another patient");
  cmd->add_option("--truth-labels", args.truth_labels,
                  "Labels to compare with the package's by DICE");
  cmd->add_option("--landmarks", args.landmarks,
                  "A.txt B.txt: points seen at --landmark-volume/--landmark-flow, and the same "
                  "points in the reference CT; one \"x y z\" (mm, LPS) per line")
      ->expected(2);
  cmd->add_option("--landmark-volume", args.landmark_volume_ml,
                  "Breathing volume v (ml) the first landmark file was seen at")
      ->check(kBreathingRange);
  cmd->add_option("--landmark-flow", args.landmark_flow_ml_s, "Its flow v' (ml/s, default 0)")
      ->check(kBreathingRange);
  cmd->add_option("--picture", args.picture, "PNG report to write (default: MODEL-eval.png)")
      ->check(program::file_ending({".png"}));
  cmd->add_flag("--json", args.json, "As one JSON object");
  cmd->callback([] { evaluate(args); });
}

}  // namespace tidal::cli
