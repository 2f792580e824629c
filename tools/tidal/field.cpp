// tidal field compose | invert | jacobian | apply: displacement-field algebra on files, with
// the meanings of plastimatch's compose, xf-invert, jacobian and convert --xf.
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "motion/field_algebra.hpp"
#include "motion_cli.hpp"
#include "volume/io.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {
namespace {

using volume::DisplacementField;

void compose_files(const std::string& first, const std::string& second, const std::string& out) {
  run_reporting_failures([&] {
    const DisplacementField a = volume::read_field(first);
    const DisplacementField b = volume::read_field(second);
    const DisplacementField composed = motion::compose(b, a);
    volume::write_field(out, composed);
    fmt::print("{}: {} applied after {}, on {}\n", out, second, first,
               composed.geometry.describe());
    write_picture(out, {.title = "Composed displacement C = B∘A (A first, then B), middle coronal "
                                 "slice",
                        .panels = {volume::field_panel(composed, "C: in-plane displacement")},
                        .source = fmt::format("A {}, B {}", first, second)});
  });
}

void invert_file(const std::string& input, const std::string& out, int iterations,
                 double tolerance_mm) {
  run_reporting_failures([&] {
    const DisplacementField u = volume::read_field(input);
    const motion::Inverse inverse = motion::invert(
        u, {.max_iterations = iterations, .tolerance_mm = tolerance_mm, .threads = 0});
    volume::write_field(out, inverse.field);
    const std::size_t voxels = inverse.field.voxels.size();
    fmt::print(
        "{}: inverse of {} after {} iterations; inverse-consistency error mean {:.4f} mm, "
        "max {:.4f} mm; {} of {} voxels ({:.3f} %) off by more than {:g} mm\n",
        out, input, inverse.iterations, inverse.error.mean_mm, inverse.error.max_mm,
        inverse.error.inconsistent_voxels, voxels,
        100.0 * double(inverse.error.inconsistent_voxels) / double(voxels),
        motion::kInconsistentMm);
    if (inverse.stalled)
      fmt::print(stderr,
                 "tidal field invert: note: stopped when no further voxel settled to {:g} mm; the "
                 "rest lie where the field folds or tears (sliding organs; see `tidal field "
                 "jacobian {}`), where it has no inverse\n",
                 tolerance_mm, input);
    else if (!inverse.converged)
      fmt::print(stderr,
                 "tidal field invert: warning: not every voxel settled to {:g} mm within {} "
                 "iterations; more --iterations may help\n",
                 tolerance_mm, iterations);
    write_picture(out, {.title = "Inverse displacement V of F (V(x) + F(x + V(x)) = 0), middle "
                                 "coronal slice",
                        .panels = {volume::field_panel(inverse.field, "V: in-plane displacement")},
                        .source = input});
  });
}

void jacobian_file(const std::string& input, const std::string& out, bool json) {
  run_reporting_failures([&] {
    const motion::JacobianDeterminant jacobian =
        motion::jacobian_determinant(volume::read_field(input));
    if (!out.empty()) {
      volume::write_image(out, jacobian.determinant);
      write_picture(out, {.title = "Jacobian determinant of x ↦ x + F(x), middle coronal slice",
                          .panels = {volume::grey_panel(jacobian.determinant,
                                                        "det J: 1 keeps volume, ≤ 0 folds",
                                                        "(volume ratio)", -1, 0.0f, 2.0f)},
                          .source = input});
    }
    if (json) {
      fmt::print("{}\n", nlohmann::ordered_json{{"field", input},
                                                {"min", jacobian.min},
                                                {"max", jacobian.max},
                                                {"folded_voxels", jacobian.folded_voxels},
                                                {"folded_fraction", jacobian.folded_fraction},
                                                {"voxels", jacobian.determinant.voxels.size()}}
                             .dump());
    } else {
      fmt::print(
          "{}: Jacobian determinant min {:.4f}, max {:.4f}; {} of {} voxels ({:.3f} %) "
          "fold (≤ 0)\n",
          input, jacobian.min, jacobian.max, jacobian.folded_voxels,
          jacobian.determinant.voxels.size(), 100 * jacobian.folded_fraction);
    }
  });
}

void apply_file(const std::string& field_path, const std::string& input, const std::string& out,
                bool labels, float outside) {
  run_reporting_failures([&] {
    const DisplacementField u = volume::read_field(field_path);
    if (labels) {
      const volume::Labels warped = motion::warp_labels(volume::read_labels(input), u);
      volume::write_labels(out, warped);
      write_picture(out, {.title = "Labels seen through the field (nearest label), middle "
                                   "coronal slice",
                          .panels = {labels_panel(warped, "warped labels")},
                          .source = fmt::format("labels {}, field {}", input, field_path)});
    } else {
      const volume::Image warped = motion::warp_image(volume::read_image(input), u, outside);
      volume::write_image(out, warped);
      write_picture(out, {.title = "Image seen through the field (trilinear), middle coronal "
                                   "slice",
                          .panels = {volume::grey_panel(warped, "warped image", "HU")},
                          .source = fmt::format("image {}, field {}", input, field_path)});
    }
    fmt::print("{}: {} seen through {} ({}), on {}\n", out, input, field_path,
               labels ? "nearest label" : "trilinear", u.geometry.describe());
  });
}

void add_field_commands(CLI::App& app) {
  auto* field = app.add_subcommand(
      "field", "Displacement fields: compose, invert, Jacobian, apply to an image");
  field->require_subcommand(1);

  auto* compose_cmd = field->add_subcommand(
      "compose", "C = B∘A: A applied first, then B (C(x) = A(x) + B(x + A(x)), on A's grid)");
  static std::string compose_a, compose_b, compose_out;
  compose_cmd->add_option("A", compose_a, "Field applied first")->required();
  compose_cmd->add_option("B", compose_b, "Field applied second")->required();
  compose_cmd->add_option("--out", compose_out, "Composed field (.nii.gz, .mha, …)")
      ->required()
      ->check(volume_file());
  compose_cmd->callback([] { compose_files(compose_a, compose_b, compose_out); });

  auto* invert_cmd = field->add_subcommand(
      "invert", "V with V(x) + F(x + V(x)) = 0, by fixed-point iteration; prints its error");
  static std::string invert_in, invert_out;
  static int invert_iterations = 100;
  static double invert_tolerance = 1e-3;
  invert_cmd->add_option("FIELD", invert_in)->required();
  invert_cmd->add_option("--out", invert_out, "Inverse field")->required()->check(volume_file());
  invert_cmd->add_option("--iterations", invert_iterations, "At most this many (default 100)")
      ->check(program::integer_in(1, 100000));
  invert_cmd
      ->add_option("--tolerance", invert_tolerance,
                   "Stop when no voxel moves by more, mm (default 0.001)")
      ->check(program::number_above(0, 1000));
  invert_cmd->callback(
      [] { invert_file(invert_in, invert_out, invert_iterations, invert_tolerance); });

  auto* jacobian_cmd = field->add_subcommand(
      "jacobian", "Jacobian determinant of x ↦ x + F(x): min, max, folded voxels");
  static std::string jacobian_in, jacobian_out;
  static bool jacobian_json = false;
  jacobian_cmd->add_option("FIELD", jacobian_in)->required();
  jacobian_cmd->add_option("--out", jacobian_out, "Also write the determinant as an image")
      ->check(volume_file());
  jacobian_cmd->add_flag("--json", jacobian_json, "Statistics as one JSON object");
  jacobian_cmd->callback([] { jacobian_file(jacobian_in, jacobian_out, jacobian_json); });

  auto* apply_cmd = field->add_subcommand(
      "apply", "OUT(x) = INPUT(x + F(x)) on the field's grid (plastimatch convert --xf)");
  static std::string apply_field, apply_in, apply_out;
  static bool apply_labels = false;
  static float apply_outside = 0.0f;
  apply_cmd->add_option("--field", apply_field, "Displacement field")->required();
  apply_cmd->add_option("--input", apply_in, "Image or label map to warp")->required();
  apply_cmd->add_option("--output", apply_out, "Warped result")->required()->check(volume_file());
  apply_cmd->add_flag("--labels", apply_labels, "The input is a label map: nearest voxel");
  apply_cmd
      ->add_option("--default-value", apply_outside,
                   "Value where x + F(x) leaves the input (default 0; labels: 0)")
      ->check(program::number_in(-1e9, 1e9));
  apply_cmd->callback(
      [] { apply_file(apply_field, apply_in, apply_out, apply_labels, apply_outside); });
}

const Verb field_verb{"field", add_field_commands};

}  // namespace
}  // namespace tidal::cli
