// tidal register: the dense variational registration of libs/registration on two image files,
// with a JSON report and a picture next to the field it writes.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "base/parallel.hpp"
#include "cli.hpp"
#include "motion/evaluation.hpp"
#include "motion/field_algebra.hpp"
#include "motion_cli.hpp"
#include "registration/registration.hpp"
#include "volume/atomic_file.hpp"
#include "volume/io.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {
namespace {

namespace fs = std::filesystem;
using volume::Image;

struct RegisterArguments {
  std::string fixed, moving, out;
  std::string metric = "ssd";
  std::string regularizer = "diffusive";
  std::string mask, metric_mask;
  std::vector<std::int32_t> mask_labels;  // empty: every label > 0
  double mask_closing_mm = 0;
  double alpha = registration::Options{}.alpha;
  int levels = 5;
  int iterations = 500;
  unsigned threads = 0;  // 0: one per core
};

// |a - b| on a's grid (b already resampled there), for the before/after picture.
Image absolute_difference(const Image& a, const Image& b) {
  Image out(a.geometry);
  for (std::size_t n = 0; n < out.voxels.size(); ++n)
    out.voxels[n] = std::abs(a.voxels[n] - b.voxels[n]);
  return out;
}

// The voxels of a label file with one of `ids` (any label > 0 when `ids` is empty).
motion::Mask read_mask(const std::string& path, const std::vector<std::int32_t>& ids,
                       const char* flag) {
  const volume::Labels labels = volume::read_labels(path);
  motion::Mask mask(labels.geometry);
  if (!ids.empty())
    mask = motion::label_mask(labels, ids);
  else
    for (std::size_t n = 0; n < mask.voxels.size(); ++n) mask.voxels[n] = labels.voxels[n] > 0;
  if (std::find(mask.voxels.begin(), mask.voxels.end(), 1) == mask.voxels.end())
    throw Failure(ids.empty() ? fmt::format("{} {}: no voxel is inside (> 0); give a mask of "
                                            "the region",
                                            flag, path)
                              : fmt::format("{} {}: no voxel carries label {}; check "
                                            "--mask-labels against the file's labels",
                                            flag, path, fmt::join(ids, ",")));
  return mask;
}

void register_files(const RegisterArguments& args) {
  registration::Options options;
  try {
    options.metric = registration::parse_metric(args.metric);
    options.regularizer = registration::parse_regularizer(args.regularizer);
  } catch (const std::invalid_argument& error) {
    throw BadUsage(error.what());
  }
  if (options.regularizer == registration::Regularizer::sliding && args.mask.empty())
    throw BadUsage("--regularizer sliding needs --mask (the lungs, on the fixed image's grid)");
  if (options.regularizer != registration::Regularizer::sliding && !args.mask.empty())
    throw BadUsage("--mask is the sliding regulariser's: add --regularizer sliding");
  if ((!args.mask_labels.empty() || args.mask_closing_mm > 0) && args.mask.empty())
    throw BadUsage("--mask-labels and --mask-closing shape --mask: give --mask too");
  options.alpha = args.alpha;
  options.levels = args.levels;
  options.max_iterations = args.iterations;
  options.threads = args.threads;
  // One line per ten iterations and one at the end of each level: enough to see it converge.
  int last_level = -1;
  options.progress = [&](const registration::Progress& p) {
    if (p.iteration % 10 == 0 || p.level != last_level)
      fmt::print(stderr, "tidal register: level {}/{} ({}×{}×{}) iteration {}: {} {:.6g}\n",
                 p.levels - p.level, p.levels, p.size.x, p.size.y, p.size.z, p.iteration,
                 registration::name_of(options.metric), p.metric);
    last_level = p.level;
  };

  run_reporting_failures([&] {
    const Image fixed = volume::read_image(args.fixed);
    const Image moving = volume::read_image(args.moving);
    if (!args.mask.empty())
      options.sliding_mask = registration::closed_region(
          read_mask(args.mask, args.mask_labels, "--mask"), args.mask_closing_mm);
    if (!args.metric_mask.empty())
      options.metric_mask = read_mask(args.metric_mask, {}, "--metric-mask");
    const auto start = std::chrono::steady_clock::now();
    registration::Result result;
    try {
      result = registration::register_images(fixed, moving, options);
    } catch (const registration::RegistrationError& error) {
      // The library's message says what to give instead; the files say which input it means.
      std::string masks;
      if (!args.mask.empty()) masks += fmt::format(", sliding mask {}", args.mask);
      if (!args.metric_mask.empty()) masks += fmt::format(", metric mask {}", args.metric_mask);
      throw Failure(fmt::format("cannot register {} to {}{}: {}", args.moving, args.fixed, masks,
                                error.what()));
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    volume::write_field(args.out, result.field);

    const motion::JacobianDeterminant jacobian = motion::jacobian_determinant(result.field);
    const fs::path report_path = picture_beside(args.out).replace_extension(".json");
    const unsigned threads = options.threads != 0 ? options.threads : default_threads();
    const nlohmann::ordered_json report{{"fixed", args.fixed},
                                        {"moving", args.moving},
                                        {"field", args.out},
                                        {"metric", registration::name_of(options.metric)},
                                        {"regularizer", registration::name_of(options.regularizer)},
                                        {"mask", args.mask},
                                        {"mask_labels", args.mask_labels},
                                        {"mask_closing_mm", args.mask_closing_mm},
                                        {"metric_mask", args.metric_mask},
                                        {"alpha", options.alpha},
                                        {"update_alpha", options.update_alpha},
                                        {"levels", options.levels},
                                        {"threads", threads},
                                        {"iterations", result.iterations},
                                        {"metric_before", result.metric_before},
                                        {"metric_after", result.metric_after},
                                        {"jacobian",
                                         {{"min", jacobian.min},
                                          {"max", jacobian.max},
                                          {"folded_voxels", jacobian.folded_voxels},
                                          {"folded_fraction", jacobian.folded_fraction}}},
                                        {"seconds", seconds}};
    volume::write_file_atomically(report_path, report.dump(2) + "\n");

    // Left to right: |F - M| before, |F - M∘φ| after (same grey scale), the Jacobian (0..2).
    const Image before = absolute_difference(
        fixed, motion::warp_image_extending(moving, volume::DisplacementField(fixed.geometry)));
    const Image after =
        absolute_difference(fixed, motion::warp_image_extending(moving, result.field));
    const float range =
        std::max(1.0f, *std::max_element(before.voxels.begin(), before.voxels.end()) / 2);
    write_picture(
        args.out,
        {.title = fmt::format("Registration of the moving image onto the fixed one ({}, {}), "
                              "middle coronal slice",
                              registration::name_of(options.metric),
                              registration::name_of(options.regularizer)),
         .panels = {volume::grey_panel(before, "before: |F − M|", "HU", -1, 0.0f, range),
                    volume::grey_panel(after, "after: |F − M∘(id + u)|", "HU", -1, 0.0f, range),
                    volume::grey_panel(jacobian.determinant, "Jacobian determinant of id + u",
                                       "(volume ratio)", -1, 0.0f, 2.0f)},
         .source = fmt::format("fixed F {}, moving M {}", args.fixed, args.moving)});
    fmt::print(
        "{}: {} registered to {} in {:.1f} s ({} iterations); {} {:.6g} → {:.6g}; Jacobian "
        "min {:.3f}, max {:.3f}, {} voxels fold; report {}\n",
        args.out, args.moving, args.fixed, seconds, result.iterations,
        registration::name_of(options.metric), result.metric_before, result.metric_after,
        jacobian.min, jacobian.max, jacobian.folded_voxels, report_path.string());
    if (jacobian.folded_voxels > 0)
      fmt::print(stderr,
                 "tidal register: warning: the field folds in {} voxels; a larger --alpha "
                 "smooths it more\n",
                 jacobian.folded_voxels);
  });
}

void add_register_command(CLI::App& app) {
  static RegisterArguments args;
  auto* cmd = app.add_subcommand(
      "register", "Dense variational registration: the field u with MOVING(x + u(x)) ≈ FIXED(x)");
  cmd->add_option("--fixed", args.fixed, "Image the result is on (the phase)")->required();
  cmd->add_option("--moving", args.moving, "Image that is warped (the reference)")->required();
  cmd->add_option("--out", args.out, "Displacement field to write (.nii.gz, .mha)")
      ->required()
      ->check(volume_file());
  cmd->add_option("--metric", args.metric, "ssd (demons force) or nssd (default ssd)");
  cmd->add_option("--regularizer", args.regularizer,
                  "diffusive, gaussian or sliding (default diffusive)");
  cmd->add_option("--mask", args.mask,
                  "For sliding: label image on the fixed grid; the boundary of its region "
                  "slides (lungs, or the cavity's organs: docs/registration.md)");
  cmd->add_option("--mask-labels", args.mask_labels,
                  "Labels of --mask that are inside, e.g. 2,3 (default: every label > 0)")
      ->delimiter(',');
  cmd->add_option("--mask-closing", args.mask_closing_mm,
                  "Close the mask by this many mm first, so that layers between its organs "
                  "(diaphragm, mediastinum) slide with them (default 0)")
      ->check(program::number_in(0, 1000));
  cmd->add_option("--metric-mask", args.metric_mask,
                  "Label image on the fixed grid; the metric counts where it is > 0 (the body)");
  cmd->add_option("--alpha", args.alpha,
                  "Smoothing of the field per iteration, a diffusion time in voxels² (default "
                  "0.5; the update's own smoothing stays at its default, 2)")
      ->check(kAlphaRange);
  cmd->add_option("--levels", args.levels, "Pyramid levels, at most (default 5)")
      ->check(program::integer_in(1, 8));
  cmd->add_option("--iterations", args.iterations, "At most this many per level (default 500)")
      ->check(program::integer_in(0, 100000));
  cmd->add_option("--threads", args.threads, "Worker threads (default: one per core)")
      ->check(program::integer_in(1, 64));
  cmd->callback([] { register_files(args); });
}

const Verb register_verb{"register", add_register_command};

}  // namespace
}  // namespace tidal::cli
