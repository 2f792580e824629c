// tidal warp: the patient at one breathing state, I(x) = I_ref(x + φ(x; v, v')).
#include <fmt/format.h>

#include "cli.hpp"
#include "motion/field_algebra.hpp"
#include "motion/regression_model.hpp"
#include "motion_cli.hpp"
#include "volume/io.hpp"
#include "volume/patient.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {
namespace {

struct WarpArguments {
  std::string model, out, labels_out, field_out;
  double volume_ml = 0;
  double flow_ml_s = 0;
};

void warp(const WarpArguments& args) {
  run_reporting_failures([&] {
    const volume::PatientPackage patient = volume::read_patient(args.model);
    if (!patient.a1 || !patient.a2 || !patient.a3)
      throw Failure(
          fmt::format("{} holds no motion model; fit one with `tidal model fit`", args.model));
    const volume::PatientMetadata& m = patient.meta;
    const motion::RegressionModel model = motion::RegressionModel::from_fields(
        *patient.a1, *patient.a2, *patient.a3,
        {m.volume_min_ml, m.volume_max_ml, m.flow_min_ml_s, m.flow_max_ml_s});
    const motion::BreathingState state{args.volume_ml, args.flow_ml_s};
    if (model.extrapolates(state))
      fmt::print(stderr,
                 "tidal warp: warning: v = {:g} ml, v' = {:g} ml/s lies outside the training "
                 "range (v {:g} … {:g} ml, v' {:g} … {:g} ml/s); the model extrapolates\n",
                 state.volume_ml, state.flow_ml_s, m.volume_min_ml, m.volume_max_ml,
                 m.flow_min_ml_s, m.flow_max_ml_s);
    const volume::DisplacementField field = model.evaluate(state);
    // The patient goes on beyond the scan: where breathing pulls tissue into view, show the
    // scan's edge rather than a band of air.
    const volume::Image ct = motion::warp_image_extending(patient.ct, field);
    volume::write_image(args.out, ct);
    if (!args.labels_out.empty())
      volume::write_labels(args.labels_out, motion::warp_labels_extending(patient.labels, field));
    if (!args.field_out.empty()) volume::write_field(args.field_out, field);
    fmt::print("{}: {} at v = {:g} ml, v' = {:g} ml/s\n", args.out, args.model, state.volume_ml,
               state.flow_ml_s);
    write_picture(
        args.out,
        {.title = fmt::format("The patient at v = {:g} ml, v' = {:g} ml/s{}, middle coronal slice",
                              state.volume_ml, state.flow_ml_s,
                              model.extrapolates(state) ? " (extrapolated)" : ""),
         .panels = {volume::grey_panel(patient.ct, "reference CT", "HU"),
                    volume::grey_panel(ct, "warped CT: I_ref(x + φ(x))", "HU"),
                    volume::field_panel(field, "φ(x; v, v') over the warped CT", -1, 0, &ct)},
         .source = args.model});
  });
}

void add_warp_command(CLI::App& app) {
  auto* cmd =
      app.add_subcommand("warp", "The patient's CT at one breathing state, from its motion model");
  static WarpArguments args;
  cmd->add_option("--model", args.model, "Patient package with a fitted model (.vdb)")->required();
  cmd->add_option("--volume", args.volume_ml, "Breathing volume v, ml")
      ->required()
      ->check(kBreathingRange);
  cmd->add_option("--flow", args.flow_ml_s, "Flow v', ml/s (positive: inhaling; default 0)")
      ->check(kBreathingRange);
  cmd->add_option("--out", args.out, "CT at that state (.nii.gz, .mha, …)")
      ->required()
      ->check(volume_file());
  cmd->add_option("--labels-out", args.labels_out, "Also the labels at that state")
      ->check(volume_file());
  cmd->add_option("--field-out", args.field_out, "Also the displacement field φ used")
      ->check(volume_file());
  cmd->callback([] { warp(args); });
}

const Verb warp_verb{"warp", add_warp_command};

}  // namespace
}  // namespace tidal::cli
