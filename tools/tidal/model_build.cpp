// tidal model build: the reference motion model from a 4D study (paper eqs. 1–2): every phase
// registered to the reference phase, the regression model fitted on the fields, its
// leave-one-phase-out error, and the patient package with a JSON report beside it.
#include <fmt/format.h>

#include <chrono>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "model_cli.hpp"
#include "motion/field_algebra.hpp"
#include "motion/model_building.hpp"
#include "motion_cli.hpp"
#include "registration/registration.hpp"
#include "volume/io.hpp"

namespace tidal::cli {
namespace {

namespace fs = std::filesystem;
using volume::DisplacementField;
using volume::Image;

struct BuildArguments {
  std::string study, out, lung_mask;
  int reference = -1;  // -1: the surrogate table's reference
  std::string metric = "ssd";
  // Diffusive until sliding is as fast and folds as little (docs/motion-model.md, measurements).
  std::string regularizer = "diffusive";
  double alpha = registration::Options{}.alpha;
  int levels = registration::Options{}.levels;
  bool warp_lung_mask = false;
};

// The region whose boundary slides: --lung-mask (every voxel ≠ 0), or the organs of the
// reference's pleural and abdominal cavity closed by 20 mm, which docs/registration.md
// measured best on the phantom (the lungs alone also slide along the diaphragm and the
// mediastinum, which move with them). The phases share the reference's grid, so the mask lies
// on every fixed grid.
motion::Mask sliding_region(const BuildArguments& args, const motion::Study& study,
                            const volume::Labels& labels) {
  motion::Mask lungs;
  std::string source;
  if (args.lung_mask.empty()) {
    const std::int32_t cavity[] = {2, 3, 4, 5, 8, 11, 12, 13};
    if (std::ranges::none_of(labels.voxels, [](std::int32_t id) { return id == 2 || id == 3; }))
      throw Failure(
          fmt::format("the lung mask from {} (labels 2 and 3) is empty; the sliding "
                      "regulariser needs the lungs: give --lung-mask MASK, or "
                      "--regularizer diffusive",
                      study.reference_labels.string()));
    lungs = registration::closed_region(motion::label_mask(labels, cavity), 20.0);
    source = fmt::format("{} (labels 2, 3, 4, 5, 8, 11, 12, 13 closed by 20 mm)",
                         study.reference_labels.string());
  } else {
    const volume::Labels mask = volume::read_labels(args.lung_mask);
    if (!mask.geometry.same_grid(labels.geometry))
      throw Failure(
          fmt::format("{} lies on {}, but the study's phases on {}; give the lung mask "
                      "on the reference phase's grid",
                      args.lung_mask, grid_text(mask.geometry), grid_text(labels.geometry)));
    lungs = motion::Mask(mask.geometry);
    for (std::size_t n = 0; n < mask.voxels.size(); ++n) lungs.voxels[n] = mask.voxels[n] != 0;
    source = args.lung_mask;
  }
  if (std::find(lungs.voxels.begin(), lungs.voxels.end(), 1) == lungs.voxels.end())
    throw Failure(
        fmt::format("the lung mask from {} is empty; the sliding regulariser needs the "
                    "lungs: give --lung-mask MASK, or --regularizer diffusive",
                    source));
  return lungs;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

nlohmann::ordered_json leave_one_out_json(const motion::LeaveOneOut& result,
                                          const motion::Study& study) {
  nlohmann::ordered_json phases = nlohmann::ordered_json::array();
  for (const motion::LeftOutPhase& phase : result.phases) {
    nlohmann::ordered_json row = {{"phase", phase.phase}};
    if (phase.error.empty()) row["skipped"] = "the other phases cannot be fitted alone";
    for (std::size_t r = 0; r < phase.error.size(); ++r)
      row[result.regions[r]] = error_json(phase.error[r]);
    phases.push_back(row);
  }
  nlohmann::ordered_json mean;
  for (std::size_t r = 0; r < result.regions.size(); ++r)
    mean[result.regions[r]] = result.mean_mm[r];
  return {{"regions_from", study.reference_labels.string()}, {"mean_mm", mean}, {"phases", phases}};
}

registration::Options registration_options(const BuildArguments& args) {
  registration::Options options;
  try {
    options.metric = registration::parse_metric(args.metric);
    options.regularizer = registration::parse_regularizer(args.regularizer);
  } catch (const std::invalid_argument& error) {
    throw BadUsage(error.what());
  }
  options.alpha = args.alpha;
  options.levels = args.levels;
  return options;
}

// Every image of the study, and its reference labels, checked to lie on one grid: a study
// whose grids differ fails before minutes of work.
std::vector<Image> read_phases(const motion::Study& study, const volume::Labels& labels) {
  std::vector<Image> phases;
  for (const fs::path& path : study.phase_images) {
    phases.push_back(volume::read_image(path));
    if (!phases.back().geometry.same_grid(phases.front().geometry))
      throw Failure(
          fmt::format("{} lies on {}, but {} on {}; every phase of a 4D study must lie on one "
                      "grid (resample the phases onto one)",
                      path.string(), grid_text(phases.back().geometry),
                      study.phase_images.front().string(), grid_text(phases.front().geometry)));
  }
  if (!labels.geometry.same_grid(phases.front().geometry))
    throw Failure(fmt::format(
        "{} lies on {}, but the phases on {}; give the labels of the reference phase {}",
        study.reference_labels.string(), grid_text(labels.geometry),
        grid_text(phases.front().geometry),
        study.phase_images[std::size_t(study.surrogate.reference_phase)].string()));
  return phases;
}

// The sliding regulariser's mask for one phase: the reference's lungs, or with
// --warp-lung-mask the lungs as the phase sees them (carried by a first diffusive estimate).
motion::Mask sliding_mask_for(const Image& phase, const Image& reference_ct,
                              const motion::Mask& lungs, const registration::Options& options,
                              bool warp_lung_mask) {
  if (!warp_lung_mask) return lungs;
  registration::Options first = options;
  first.regularizer = registration::Regularizer::diffusive;
  const DisplacementField estimate =
      registration::register_images(phase, reference_ct, first).field;
  volume::Labels reference_lungs(lungs.geometry);
  std::copy(lungs.voxels.begin(), lungs.voxels.end(), reference_lungs.voxels.begin());
  const volume::Labels seen = motion::warp_labels(reference_lungs, estimate);
  motion::Mask mask(lungs.geometry);
  for (std::size_t n = 0; n < seen.voxels.size(); ++n) mask.voxels[n] = seen.voxels[n] != 0;
  return mask;
}

// Fixed = the phase, moving = the reference: the field lies on the phase's grid and points
// from where tissue is seen in the phase into the reference, as the model expects. Prints a
// line and adds the phase's numbers to `report`.
DisplacementField register_phase(std::size_t j, const motion::Study& study,
                                 const std::vector<Image>& phases, const motion::Mask& lungs,
                                 const registration::Options& options, const BuildArguments& args,
                                 nlohmann::ordered_json& report) {
  const std::size_t count = phases.size();
  const std::string name = study.phase_images[j].filename().string();
  const fs::path& reference_path = study.phase_images[std::size_t(study.surrogate.reference_phase)];
  const Image& reference_ct = phases[std::size_t(study.surrogate.reference_phase)];
  if (int(j) == study.surrogate.reference_phase) {
    report["reference"] = true;
    fmt::print(stderr, "tidal model build: phase {} of {} ({}): the reference, field 0\n", j + 1,
               count, name);
    return DisplacementField(reference_ct.geometry);  // the reference's own field is zero
  }
  const auto start = std::chrono::steady_clock::now();
  registration::Result result;
  try {
    registration::Options phase_options = options;
    if (options.regularizer == registration::Regularizer::sliding)
      phase_options.sliding_mask =
          sliding_mask_for(phases[j], reference_ct, lungs, options, args.warp_lung_mask);
    result = registration::register_images(phases[j], reference_ct, phase_options);
  } catch (const registration::RegistrationError& error) {
    throw Failure(fmt::format("cannot register {} (reference) to {}: {}", reference_path.string(),
                              study.phase_images[j].string(), error.what()));
  }
  const double seconds = seconds_since(start);
  const motion::JacobianDeterminant jacobian = motion::jacobian_determinant(result.field);
  fmt::print(stderr,
             "tidal model build: phase {} of {} ({}): {} {:.6g} → {:.6g} in {:.1f} s, {} "
             "iterations, Jacobian min {:.3f}\n",
             j + 1, count, name, registration::name_of(options.metric), result.metric_before,
             result.metric_after, seconds, result.iterations, jacobian.min);
  report["metric_before"] = result.metric_before;
  report["metric_after"] = result.metric_after;
  report["iterations"] = result.iterations;
  report["seconds"] = seconds;
  report["jacobian"] = {{"min", jacobian.min},
                        {"max", jacobian.max},
                        {"folded_voxels", jacobian.folded_voxels},
                        {"folded_fraction", jacobian.folded_fraction}};
  return std::move(result.field);
}

// What the package says of where it came from.
std::string build_provenance(const motion::Study& study, const registration::Options& options,
                             const BuildArguments& args) {
  const bool sliding = options.regularizer == registration::Regularizer::sliding;
  return fmt::format(
      "tidal model build: {} phases of {} registered to phase {} ({}, {}{}, alpha {:g}, {} "
      "levels); labels {}",
      study.phase_images.size(), study.folder.string(), study.surrogate.reference_phase,
      registration::name_of(options.metric), registration::name_of(options.regularizer),
      sliding ? (args.warp_lung_mask ? " on warped lungs" : " on the reference lungs") : "",
      options.alpha, options.levels, study.reference_labels.string());
}

nlohmann::ordered_json registration_json(const registration::Options& options,
                                         const BuildArguments& args) {
  const bool sliding = options.regularizer == registration::Regularizer::sliding;
  return {{"metric", registration::name_of(options.metric)},
          {"regularizer", registration::name_of(options.regularizer)},
          {"lung_mask", !sliding                 ? "none"
                        : args.warp_lung_mask    ? "reference mask warped to each phase"
                        : args.lung_mask.empty() ? "reference cavity organs closed by 20 mm"
                                                 : args.lung_mask.c_str()},
          {"alpha", options.alpha},
          {"levels", options.levels}};
}

void print_build_summary(const BuildArguments& args, const motion::Study& study,
                         const motion::RegressionModel& model, const motion::FitReport& fit,
                         const motion::LeaveOneOut& leave_one_out, double seconds,
                         double registration_seconds, const fs::path& report_path) {
  const motion::SurrogateRange range = model.training_range();
  fmt::print(
      "{}: model built from {} phases of {} (reference phase {}, condition number {:.3g}), v "
      "{:g} … {:g} ml, v' {:g} … {:g} ml/s, in {:.1f} s ({:.1f} s registering)\n",
      args.out, study.phase_images.size(), study.folder.string(), study.surrogate.reference_phase,
      fit.condition_number, range.volume_min_ml, range.volume_max_ml, range.flow_min_ml_s,
      range.flow_max_ml_s, seconds, registration_seconds);
  std::string errors;
  for (std::size_t r = 0; r < leave_one_out.regions.size(); ++r)
    errors += fmt::format("{}{} {:.3f} mm", r ? ", " : "", leave_one_out.regions[r],
                          leave_one_out.mean_mm[r]);
  fmt::print("leave-one-phase-out error (mean over phases): {}; report {}\n", errors,
             report_path.string());
}

void build(const BuildArguments& args) {
  const registration::Options options = registration_options(args);
  run_reporting_failures([&] {
    const auto start = std::chrono::steady_clock::now();
    const motion::Study study = motion::find_study(
        args.study, args.reference < 0 ? std::nullopt : std::optional<int>(args.reference));
    const int reference = study.surrogate.reference_phase;
    volume::PatientPackage patient;
    patient.labels = volume::read_labels(study.reference_labels);
    std::vector<Image> phases = read_phases(study, patient.labels);
    const motion::Mask lungs = options.regularizer == registration::Regularizer::sliding
                                   ? sliding_region(args, study, patient.labels)
                                   : motion::Mask{};

    std::vector<DisplacementField> fields;
    nlohmann::ordered_json phase_reports = nlohmann::ordered_json::array();
    for (std::size_t j = 0; j < phases.size(); ++j) {
      const motion::SurrogatePhase& row = study.surrogate.phases[j];
      nlohmann::ordered_json report = {{"phase", j},
                                       {"image", study.phase_images[j].string()},
                                       {"volume_ml", row.state.volume_ml},
                                       {"flow_ml_s", row.state.flow_ml_s}};
      fields.push_back(register_phase(j, study, phases, lungs, options, args, report));
      phase_reports.push_back(report);
    }
    const double registration_seconds = seconds_since(start);

    const std::vector<motion::BreathingState> states = study.surrogate.states();
    motion::FitReport fit;
    const motion::RegressionModel model = motion::fit_regression_model(
        states, [&](std::size_t j) { return fields[j]; }, {}, &fit);
    const motion::LeaveOneOut leave_one_out =
        motion::leave_one_phase_out(states, fields, motion::summary_regions(patient.labels));

    patient.ct = std::move(phases[std::size_t(reference)]);
    store_model(patient, model, reference, int(phases.size()));
    patient.meta.provenance = build_provenance(study, options, args);
    volume::write_patient(args.out, patient);

    const fs::path report_path = report_beside(args.out);
    write_report(report_path, {{"package", args.out},
                               {"study", study.folder.string()},
                               {"reference_phase", reference},
                               {"registration", registration_json(options, args)},
                               {"condition_number", fit.condition_number},
                               {"phases", phase_reports},
                               {"leave_one_phase_out", leave_one_out_json(leave_one_out, study)},
                               {"registration_seconds", registration_seconds},
                               {"seconds", seconds_since(start)}});
    write_picture(args.out, model_picture(patient));
    print_build_summary(args, study, model, fit, leave_one_out, seconds_since(start),
                        registration_seconds, report_path);
  });
}

}  // namespace

void add_model_build_command(CLI::App& model) {
  static BuildArguments args;
  auto* cmd = model.add_subcommand(
      "build",
      "Register every phase of a 4D study to its reference, fit the model, write a package");
  cmd->add_option("--study", args.study,
                  "4D study folder: phase-NN.nii.gz, labels-NN.nii.gz of the reference, "
                  "surrogate.csv")
      ->required();
  cmd->add_option("--out", args.out, "Patient package to write (.vdb); its report goes beside it")
      ->required()
      ->check(package_file());
  cmd->add_option("--reference", args.reference,
                  "Reference phase (default: the one surrogate.csv flags)")
      ->check(program::integer_in(0, 999));
  cmd->add_option("--metric", args.metric, "ssd or nssd (default ssd)");
  cmd->add_option("--regularizer", args.regularizer,
                  "diffusive, gaussian or sliding (along the lungs' boundary; default diffusive)");
  cmd->add_option("--lung-mask", args.lung_mask,
                  "For sliding: the region that slides (voxels ≠ 0) on the reference's grid "
                  "(default: the reference's cavity organs, closed by 20 mm)");
  cmd->add_flag("--warp-lung-mask", args.warp_lung_mask,
                "For sliding: move the lung mask to each phase by a first diffusive registration "
                "(twice the time)");
  cmd->add_option("--alpha", args.alpha,
                  "Smoothing per iteration, diffusion time in voxels² (default: tidal register's)")
      ->check(kAlphaRange);
  cmd->add_option("--levels", args.levels, "Pyramid levels, at most (default 5)")
      ->check(program::integer_in(1, 8));
  cmd->callback([] { build(args); });
}

}  // namespace tidal::cli
