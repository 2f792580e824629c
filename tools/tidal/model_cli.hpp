// What the `tidal model` verbs share (fit and info in model.cpp; build, transfer and eval in
// model_build.cpp, model_transfer.cpp, model_eval.cpp): grids in words, a model kept in a
// package, the JSON report beside a package, and the package's picture.
#pragma once

#include <CLI/CLI.hpp>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "motion/evaluation.hpp"
#include "motion/regression_model.hpp"
#include "volume/patient.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {

std::string grid_text(const volume::Geometry& g);

// Puts the model's coefficients and training range into the package's grids and metadata.
void store_model(volume::PatientPackage& patient, const motion::RegressionModel& model,
                 int reference_phase, int phase_count);

// The model of a package; a Failure naming the file if it has none.
motion::RegressionModel model_of(const volume::PatientPackage& patient, const std::string& path);

// The report beside a package: patient.vdb → patient.json.
std::filesystem::path report_beside(const std::filesystem::path& package);
void write_report(const std::filesystem::path& path, const nlohmann::ordered_json& report);

// {"mean", "p95", "max", "voxels"}, in mm.
nlohmann::ordered_json error_json(const motion::ErrorStats& stats);

// The reference with its labels and the model's motion over its training range.
volume::Figure model_picture(const volume::PatientPackage& patient);

void add_model_build_command(CLI::App& model);
void add_model_transfer_command(CLI::App& model);
void add_model_eval_command(CLI::App& model);

}  // namespace tidal::cli
