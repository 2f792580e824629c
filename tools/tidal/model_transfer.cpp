// tidal model transfer: a reference model carried to a new patient who has only a 3D CT
// (paper eqs. 3–4): the target registered to the reference, ψ inverted, ψ⁻¹ ∘ φ ∘ ψ refitted
// on the target's grid, and the reference's labels carried along.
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

struct TransferArguments {
  std::string model, target, target_labels, out;
  double alpha = 1.0;
  int levels = 5;
};

void transfer(const TransferArguments& args) {
  run_reporting_failures([&] {
    const auto start = std::chrono::steady_clock::now();
    const volume::PatientPackage reference = volume::read_patient(args.model);
    const motion::RegressionModel reference_model = model_of(reference, args.model);
    volume::PatientPackage patient;
    patient.ct = volume::read_image(args.target);

    // Inter-patient: SSD, diffusive (ARCHITECTURE §1.3).
    registration::Options options;
    options.alpha = args.alpha;
    options.levels = args.levels;
    int last_level = -1;
    options.progress = [&](const registration::Progress& p) {
      if (p.level != last_level)
        fmt::print(stderr, "tidal model transfer: registering, level {}/{} ({}×{}×{})\n",
                   p.levels - p.level, p.levels, p.size.x, p.size.y, p.size.z);
      last_level = p.level;
    };
    registration::Result psi;
    try {
      psi = registration::register_images(patient.ct, reference.ct, options);
    } catch (const registration::RegistrationError& error) {
      throw Failure(fmt::format("cannot register the CT of {} to {}: {}", args.model, args.target,
                                error.what()));
    }
    const double registration_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const motion::Inverse inverse = motion::invert(psi.field);
    const motion::JacobianDeterminant jacobian = motion::jacobian_determinant(psi.field);
    fmt::print(stderr,
               "tidal model transfer: ψ in {:.1f} s, ssd {:.6g} → {:.6g}; inverse after {} "
               "iterations, inverse consistency mean {:.4f} mm, max {:.4f} mm\n",
               registration_seconds, psi.metric_before, psi.metric_after, inverse.iterations,
               inverse.error.mean_mm, inverse.error.max_mm);

    const std::vector<motion::BreathingState> states =
        motion::training_grid(reference_model.training_range());
    motion::Unfolding unfolding;
    const motion::RegressionModel model = motion::unfold_model(
        motion::transfer_model(reference_model, psi.field, inverse.field, states), unfolding);
    fmt::print(stderr,
               "tidal model transfer: folding over the training range: {} voxels (det min "
               "{:.3f}) → {} (det min {:.3f}) after {} smoothing rounds on {} voxels\n",
               unfolding.folded_before, unfolding.min_before, unfolding.folded_after,
               unfolding.min_after, unfolding.rounds, unfolding.voxels_smoothed);
    patient.labels = motion::warp_labels(reference.labels, psi.field);
    store_model(patient, model, reference.meta.reference_phase, int(states.size()));
    patient.meta.provenance = fmt::format(
        "tidal model transfer: the model of {} ({}) carried to {} by ψ⁻¹∘φ∘ψ on {} states of "
        "its training range; labels warped from the reference",
        args.model, reference.meta.provenance, args.target, states.size());

    nlohmann::ordered_json dice;
    if (!args.target_labels.empty()) {
      const volume::Labels truth = volume::read_labels(args.target_labels);
      if (!truth.geometry.same_grid(patient.ct.geometry))
        throw Failure(
            fmt::format("{} lies on {}, but the target CT {} on {}; give the labels of "
                        "the target CT",
                        args.target_labels, grid_text(truth.geometry), args.target,
                        grid_text(patient.ct.geometry)));
      for (const motion::Region& region : motion::tissue_regions(truth))
        dice[region.name] = motion::dice(patient.labels, truth, region.ids);
    }
    volume::write_patient(args.out, patient);

    const nlohmann::ordered_json report = {
        {"package", args.out},
        {"reference", args.model},
        {"target", args.target},
        {"registration",
         {{"metric", "ssd"},
          {"regularizer", "diffusive"},
          {"alpha", options.alpha},
          {"levels", options.levels},
          {"iterations", psi.iterations},
          {"metric_before", psi.metric_before},
          {"metric_after", psi.metric_after},
          {"seconds", registration_seconds},
          {"jacobian",
           {{"min", jacobian.min},
            {"max", jacobian.max},
            {"folded_voxels", jacobian.folded_voxels},
            {"folded_fraction", jacobian.folded_fraction}}}}},
        {"psi_magnitude_mm",
         error_json(motion::field_magnitude(psi.field, motion::Mask(psi.field.geometry, 1)))},
        {"inverse_consistency_mm",
         {{"mean", inverse.error.mean_mm},
          {"max", inverse.error.max_mm},
          {"inconsistent_voxels", inverse.error.inconsistent_voxels},
          {"iterations", inverse.iterations},
          {"converged", inverse.converged}}},
        {"refit_states", states.size()},
        {"unfolding",
         {{"rounds", unfolding.rounds},
          {"settled", unfolding.settled},
          {"folded_voxels_before", unfolding.folded_before},
          {"folded_voxels_after", unfolding.folded_after},
          {"jacobian_min_before", unfolding.min_before},
          {"jacobian_min_after", unfolding.min_after},
          {"voxels_smoothed", unfolding.voxels_smoothed}}},
        {"dice", dice},
        {"seconds",
         std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
    const fs::path report_path = report_beside(args.out);
    write_report(report_path, report);
    write_picture(args.out, model_picture(patient));

    fmt::print(
        "{}: the model of {} transferred to {}; ψ inverse consistency mean {:.4f} mm; "
        "report {}\n",
        args.out, args.model, args.target, inverse.error.mean_mm, report_path.string());
    if (!dice.empty())
      fmt::print("DICE against {}: liver {:.3f}, lungs {:.3f}, body {:.3f}\n", args.target_labels,
                 dice["liver"].get<double>(), dice["lungs"].get<double>(),
                 dice["body"].get<double>());
  });
}

}  // namespace

void add_model_transfer_command(CLI::App& model) {
  static TransferArguments args;
  auto* cmd = model.add_subcommand(
      "transfer", "Carry a reference model to a new patient's 3D CT: ψ⁻¹∘φ∘ψ, refitted");
  cmd->add_option("--model", args.model, "The reference's patient package (.vdb)")->required();
  cmd->add_option("--target", args.target, "The new patient's CT (breath-hold, max inhalation)")
      ->required();
  cmd->add_option("--target-labels", args.target_labels,
                  "The new patient's own labels, to score the carried ones by DICE");
  cmd->add_option("--out", args.out, "Patient package to write (.vdb); its report goes beside it")
      ->required()
      ->check(package_file());
  cmd->add_option("--alpha", args.alpha,
                  "Smoothing per iteration of the registration, in voxels² (default 1)")
      ->check(kAlphaRange);
  cmd->add_option("--levels", args.levels, "Pyramid levels, at most (default 5)")
      ->check(program::integer_in(1, 8));
  cmd->callback([] { transfer(args); });
}

}  // namespace tidal::cli
