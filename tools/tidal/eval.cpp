// tidal eval landmarks: the target registration error of a displacement field at landmark
// pairs given in DIR-Lab or elastix point files (docs/registration.md, "Scoring with
// landmarks").
#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "motion/landmarks.hpp"
#include "motion_cli.hpp"
#include "volume/io.hpp"

namespace tidal::cli {
namespace {

struct LandmarkArguments {
  std::string fixed_points, moving_points, field, fixed_image, moving_image;
  std::string format = "auto";
  bool json = false;
};

motion::PointFormat point_format(const std::string& name) {
  if (name == "dirlab") return motion::PointFormat::dirlab;
  if (name == "elastix") return motion::PointFormat::elastix;
  if (name == "mm") return motion::PointFormat::millimetres;
  return motion::PointFormat::automatic;
}

nlohmann::ordered_json statistics_json(const motion::TargetRegistrationError& e) {
  return {{"mean", e.mean_mm}, {"sd", e.sd_mm}, {"p95", e.p95_mm}, {"max", e.max_mm}};
}

void evaluate_landmarks(const LandmarkArguments& args) {
  run_reporting_failures([&] {
    const volume::DisplacementField field = volume::read_field(args.field);
    // Voxel indices are on the image the points were marked on: by default the field's grid,
    // which is the fixed image's; the moving image's is the fixed one's unless given.
    const volume::Geometry fixed_grid =
        args.fixed_image.empty() ? field.geometry : volume::read_image(args.fixed_image).geometry;
    const volume::Geometry moving_grid =
        args.moving_image.empty() ? fixed_grid : volume::read_image(args.moving_image).geometry;
    const motion::PointFormat format = point_format(args.format);
    const motion::PointFile fixed = motion::read_points(args.fixed_points, format, fixed_grid);
    const motion::PointFile moving = motion::read_points(args.moving_points, format, moving_grid);
    const motion::TargetRegistrationError tre =
        motion::target_registration_error(fixed, moving, &field);
    const motion::TargetRegistrationError before =
        motion::target_registration_error(fixed, moving, nullptr);
    if (args.json) {
      nlohmann::ordered_json out;
      out["fixed_points"] = {{"file", args.fixed_points}, {"format", fixed.format}};
      out["moving_points"] = {{"file", args.moving_points}, {"format", moving.format}};
      out["field"] = args.field;
      out["points"] = tre.per_point_mm.size();
      out["tre_mm"] = statistics_json(tre);
      out["before_mm"] = statistics_json(before);
      out["per_point_mm"] = tre.per_point_mm;
      fmt::print("{}\n", out.dump(2));
      return;
    }
    fmt::print(
        "TRE over {} landmark pairs ({}, {}): mean {:.3f} mm, sd {:.3f}, p95 {:.3f}, max {:.3f}\n"
        "before registration (|p_fixed − p_moving|): mean {:.3f} mm, sd {:.3f}, p95 {:.3f}, "
        "max {:.3f}\n",
        tre.per_point_mm.size(), fixed.format, moving.format, tre.mean_mm, tre.sd_mm, tre.p95_mm,
        tre.max_mm, before.mean_mm, before.sd_mm, before.p95_mm, before.max_mm);
  });
}

void add_eval_commands(CLI::App& app) {
  auto* eval = app.add_subcommand("eval", "Score results against a truth");
  eval->require_subcommand(1);
  static LandmarkArguments args;
  auto* landmarks = eval->add_subcommand(
      "landmarks",
      "Target registration error of a field at landmark pairs: |p_fixed + u(p_fixed) − "
      "p_moving| (mm), DIR-Lab or elastix point files");
  landmarks
      ->add_option("--fixed-points", args.fixed_points,
                   "Landmarks in the fixed image (the field's grid: the image registered "
                   "as --fixed)")
      ->required();
  landmarks
      ->add_option("--moving-points", args.moving_points,
                   "The same landmarks, in the same order, in the moving image")
      ->required();
  landmarks
      ->add_option("--field", args.field,
                   "Displacement field u on the fixed image's grid (x + u(x) lies in the "
                   "moving image), as `tidal register` writes it")
      ->required();
  landmarks
      ->add_option("--format", args.format,
                   "auto (elastix when the file starts with point or index, else DIR-Lab), "
                   "dirlab (voxel indices from 1), elastix, or mm (x y z in mm, LPS) "
                   "(default auto)")
      ->check(CLI::IsMember({"auto", "dirlab", "elastix", "mm"}));
  landmarks->add_option("--fixed-image", args.fixed_image,
                        "Image whose voxel indices the fixed points count (default: the field's "
                        "grid)");
  landmarks->add_option("--moving-image", args.moving_image,
                        "Image whose voxel indices the moving points count (default: the fixed "
                        "points' grid)");
  landmarks->add_flag("--json", args.json, "As one JSON object, with every point's error");
  landmarks->callback([] { evaluate_landmarks(args); });
}

const Verb eval_verb{"eval", add_eval_commands};

}  // namespace
}  // namespace tidal::cli
