// tidal model fit | info: fit the regression motion model (paper eq. 2) to registered phase
// fields and keep it in a patient package; describe a package. The verbs build, transfer and
// eval live in model_build.cpp, model_transfer.cpp and model_eval.cpp.
#include <fmt/format.h>
#include <algorithm>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "model_cli.hpp"
#include "motion/regression_model.hpp"
#include "motion/surrogate_table.hpp"
#include "motion_cli.hpp"
#include "volume/atomic_file.hpp"
#include "volume/io.hpp"
#include "volume/patient.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {

using volume::DisplacementField;

std::string grid_text(const volume::Geometry& g) {
  return fmt::format("{}, origin ({:g}, {:g}, {:g}) mm", g.describe(), g.origin_mm.x, g.origin_mm.y,
                     g.origin_mm.z);
}

void store_model(volume::PatientPackage& patient, const motion::RegressionModel& model,
                 int reference_phase, int phase_count) {
  const motion::SurrogateRange range = model.training_range();
  patient.a1 = model.coefficient(1);
  patient.a2 = model.coefficient(2);
  patient.a3 = model.coefficient(3);
  patient.meta.volume_min_ml = range.volume_min_ml;
  patient.meta.volume_max_ml = range.volume_max_ml;
  patient.meta.flow_min_ml_s = range.flow_min_ml_s;
  patient.meta.flow_max_ml_s = range.flow_max_ml_s;
  patient.meta.reference_phase = reference_phase;
  patient.meta.phase_count = phase_count;
}

motion::RegressionModel model_of(const volume::PatientPackage& patient, const std::string& path) {
  if (!patient.a1 || !patient.a2 || !patient.a3)
    throw Failure(
        fmt::format("{} holds no motion model; build one with `tidal model build` or "
                    "`tidal model fit`",
                    path));
  const volume::PatientMetadata& m = patient.meta;
  return motion::RegressionModel::from_fields(
      *patient.a1, *patient.a2, *patient.a3,
      {m.volume_min_ml, m.volume_max_ml, m.flow_min_ml_s, m.flow_max_ml_s});
}

std::filesystem::path report_beside(const std::filesystem::path& package) {
  return picture_beside(package).replace_extension(".json");
}

void write_report(const std::filesystem::path& path, const nlohmann::ordered_json& report) {
  volume::write_file_atomically(path, report.dump(2) + "\n");
}

nlohmann::ordered_json error_json(const motion::ErrorStats& stats) {
  return {{"mean", stats.mean_mm},
          {"p95", stats.p95_mm},
          {"max", stats.max_mm},
          {"voxels", stats.voxels}};
}

// What the model does over its training range: the reference with its labels, the motion from
// the smallest to the largest volume at zero flow (a1·Δv), and the inhale-exhale difference at
// equal volume (a2·Δv', hysteresis).
volume::Figure model_picture(const volume::PatientPackage& patient) {
  const volume::PatientMetadata& m = patient.meta;
  auto scaled = [](const DisplacementField& a, double by) {
    DisplacementField field = a;
    for (glm::vec3& d : field.voxels) d *= float(by);
    return field;
  };
  const double volume_span = m.volume_max_ml - m.volume_min_ml;
  const double flow_span = m.flow_max_ml_s - m.flow_min_ml_s;
  return {
      .title = fmt::format("Patient package: reference CT (phase {:02}) and its motion model over "
                           "the training range, middle coronal slice",
                           m.reference_phase),
      .panels = {volume::labelled_panel(patient.ct, patient.labels, tissue_label_names(),
                                        "reference CT and labels"),
                 volume::field_panel(
                     scaled(*patient.a1, volume_span),
                     fmt::format("a1·Δv: breathing in {:.0f} ml at zero flow", volume_span), -1, 0,
                     &patient.ct),
                 volume::field_panel(scaled(*patient.a2, flow_span),
                                     fmt::format("a2·Δv': hysteresis over {:.0f} ml/s", flow_span),
                                     -1, 0, &patient.ct)},
      .source = m.provenance};
}

namespace {

// The largest displacement a coefficient field contributes when multiplied by `range`.
double largest_motion_mm(const DisplacementField& a, double range) {
  double largest = 0;
  for (const glm::vec3& d : a.voxels) largest = std::max(largest, double(glm::length(d)));
  return largest * range;
}

struct FitArguments {
  std::vector<std::string> fields;
  std::string surrogate, reference, labels, out, provenance;
  bool residual = false;
};

// The model against every field it was fitted on: what the linear model cannot represent
// (non-linear motion, registration noise). Reads the fields a second time.
void print_residuals(const motion::RegressionModel& model, const FitArguments& args,
                     const std::vector<motion::BreathingState>& states) {
  std::vector<motion::ModelResidual> residuals;
  {
    Progress progress("checking", states.size());
    for (std::size_t phase = 0; phase < states.size(); ++phase) {
      progress.advance(phase, args.fields[phase]);
      residuals.push_back(
          motion::model_residual(model, states[phase], volume::read_field(args.fields[phase])));
    }
    progress.advance(states.size());
  }
  fmt::print("{:>5} {:>10} {:>10} {:>9} {:>9}   |φ − u| in mm\n", "phase", "volume_ml", "flow_ml_s",
             "mean", "max");
  double mean = 0;
  for (std::size_t phase = 0; phase < states.size(); ++phase) {
    fmt::print("{:>5} {:>10.1f} {:>10.1f} {:>9.4f} {:>9.4f}\n", phase, states[phase].volume_ml,
               states[phase].flow_ml_s, residuals[phase].mean_mm, residuals[phase].max_mm);
    mean += residuals[phase].mean_mm / double(states.size());
  }
  fmt::print("mean residual over all phases: {:.4f} mm\n", mean);
}

void fit(const FitArguments& args) {
  run_reporting_failures([&] {
    const motion::SurrogateTable table = motion::read_surrogate_table(args.surrogate);
    if (table.phases.size() != args.fields.size())
      throw BadUsage(
          fmt::format("{} lists {} phases, but --fields names {} files; give one "
                      "field per phase, in phase order (00, 01, …)",
                      args.surrogate, table.phases.size(), args.fields.size()));
    volume::PatientPackage patient;
    patient.ct = volume::read_image(args.reference);
    patient.labels = volume::read_labels(args.labels);
    if (!patient.labels.geometry.same_grid(patient.ct.geometry))
      throw Failure(
          fmt::format("{} lies on {}, but the reference CT {} on {}; the labels must "
                      "be those of the reference CT",
                      args.labels, grid_text(patient.labels.geometry), args.reference,
                      grid_text(patient.ct.geometry)));

    const std::vector<motion::BreathingState> states = table.states();
    Progress progress("fitting", states.size());
    auto load = [&](std::size_t phase) {
      const std::string& path = args.fields[phase];
      progress.advance(phase, path);
      DisplacementField u = volume::read_field(path);
      if (!u.geometry.same_grid(patient.ct.geometry))
        throw Failure(fmt::format(
            "{} lies on {}, but the reference CT {} on {}; register every "
            "phase onto the reference CT's grid",
            path, grid_text(u.geometry), args.reference, grid_text(patient.ct.geometry)));
      return u;
    };
    motion::FitReport report;
    const motion::RegressionModel model = motion::fit_regression_model(
        states, load,
        {.threads = 0, .progress = [&](std::size_t done, std::size_t) { progress.advance(done); }},
        &report);

    const motion::SurrogateRange range = model.training_range();
    store_model(patient, model, table.reference_phase, int(states.size()));
    patient.meta.provenance =
        args.provenance.empty()
            ? fmt::format(
                  "tidal model fit: CT {}, labels {}, surrogate {}, {} phase fields "
                  "from {}",
                  args.reference, args.labels, args.surrogate, args.fields.size(),
                  args.fields.front())
            : args.provenance;
    volume::write_patient(args.out, patient);
    fmt::print(
        "{}: model fitted on {} phases (condition number {:.3g}), v {:g} … {:g} ml, "
        "v' {:g} … {:g} ml/s, reference phase {}\n",
        args.out, states.size(), report.condition_number, range.volume_min_ml, range.volume_max_ml,
        range.flow_min_ml_s, range.flow_max_ml_s, table.reference_phase);
    write_picture(args.out, model_picture(patient));
    if (args.residual) print_residuals(model, args, states);
  });
}

void info(const std::string& path, bool json) {
  run_reporting_failures([&] {
    const volume::PatientPackage patient = volume::read_patient(path);
    const volume::PatientMetadata& m = patient.meta;
    const volume::Geometry& g = patient.ct.geometry;
    const bool has_model = patient.a1 && patient.a2 && patient.a3;
    const double volume_motion =
        has_model ? largest_motion_mm(*patient.a1, m.volume_max_ml - m.volume_min_ml) : 0;
    const double flow_motion =
        has_model ? largest_motion_mm(*patient.a2, m.flow_max_ml_s - m.flow_min_ml_s) : 0;
    const std::size_t labelled = std::size_t(std::count_if(
        patient.labels.voxels.begin(), patient.labels.voxels.end(), [](auto id) { return id; }));
    if (json) {
      nlohmann::ordered_json out = {
          {"patient", path},
          {"size", {g.size.x, g.size.y, g.size.z}},
          {"spacing_mm", {g.spacing_mm.x, g.spacing_mm.y, g.spacing_mm.z}},
          {"origin_mm", {g.origin_mm.x, g.origin_mm.y, g.origin_mm.z}},
          {"direction",
           {g.direction[0][0], g.direction[1][0], g.direction[2][0], g.direction[0][1],
            g.direction[1][1], g.direction[2][1], g.direction[0][2], g.direction[1][2],
            g.direction[2][2]}},
          {"has_model", has_model},
          {"phase_count", m.phase_count},
          {"reference_phase", m.reference_phase},
          {"volume_min_ml", m.volume_min_ml},
          {"volume_max_ml", m.volume_max_ml},
          {"flow_min_ml_s", m.flow_min_ml_s},
          {"flow_max_ml_s", m.flow_max_ml_s},
          {"largest_volume_motion_mm", volume_motion},
          {"largest_flow_motion_mm", flow_motion},
          {"labelled_voxels", labelled},
          {"units", m.units},
          {"provenance", m.provenance},
          {"format_version", m.format_version}};
      fmt::print("{}\n", out.dump());
      return;
    }
    fmt::print("patient      {}\n", path);
    fmt::print("grid         {}\n", grid_text(g));
    fmt::print("labels       {} labelled voxels\n", labelled);
    if (has_model) {
      fmt::print("model        fitted on {} phases; fields point into phase {}\n", m.phase_count,
                 m.reference_phase);
      fmt::print("training     v {:g} … {:g} ml, v' {:g} … {:g} ml/s\n", m.volume_min_ml,
                 m.volume_max_ml, m.flow_min_ml_s, m.flow_max_ml_s);
      fmt::print(
          "motion       up to {:.2f} mm over the volume range (a1), {:.2f} mm over the "
          "flow range (a2)\n",
          volume_motion, flow_motion);
    } else {
      fmt::print("model        none (fit one with `tidal model fit`)\n");
    }
    fmt::print("units        {}\n", m.units);
    fmt::print("provenance   {}\n", m.provenance);
    fmt::print("format       version {}\n", m.format_version);
  });
}

void add_model_commands(CLI::App& app) {
  auto* model = app.add_subcommand("model", "The regression motion model of a patient");
  model->require_subcommand(1);

  auto* fit_cmd = model->add_subcommand(
      "fit", "Fit φ(x,t) = a1·v + a2·v' + a3 to registered phase fields; write a patient package");
  static FitArguments fit_args;
  fit_cmd
      ->add_option("--fields", fit_args.fields,
                   "One displacement field per phase, in phase order, each pointing into "
                   "the reference phase")
      ->required()
      ->expected(1, -1);
  fit_cmd
      ->add_option("--surrogate", fit_args.surrogate,
                   "surrogate.csv: phase, time_s, volume_ml, flow_ml_s, reference")
      ->required();
  fit_cmd->add_option("--reference", fit_args.reference, "The reference phase's CT")->required();
  fit_cmd->add_option("--labels", fit_args.labels, "Labels of the reference CT")->required();
  fit_cmd->add_option("--out", fit_args.out, "Patient package to write (.vdb)")
      ->required()
      ->check(package_file());
  fit_cmd->add_option("--provenance", fit_args.provenance,
                      "Where the data came from (default: the input files)");
  fit_cmd->add_flag("--residual", fit_args.residual,
                    "Then compare the model with every field: mean and max |φ − u| per phase");
  fit_cmd->callback([] { fit(fit_args); });

  auto* info_cmd = model->add_subcommand("info", "Describe a patient package and its model");
  static std::string info_path;
  static bool info_json = false;
  info_cmd->add_option("PATIENT", info_path, "Patient package (.vdb)")->required();
  info_cmd->add_flag("--json", info_json, "As one JSON object");
  info_cmd->callback([] { info(info_path, info_json); });

  add_model_build_command(*model);
  add_model_transfer_command(*model);
  add_model_eval_command(*model);
}

const Verb model_verb{"model", add_model_commands};

}  // namespace
}  // namespace tidal::cli
