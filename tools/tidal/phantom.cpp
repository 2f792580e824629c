// tidal phantom --out DIR: a breathing 4D CT patient and a breath-hold 3D CT patient, both
// with their true motion, as ground truth for registration and the motion model (docs/phantom.md).
#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "cli.hpp"
#include "motion/landmarks.hpp"
#include "motion/phantom.hpp"
#include "motion_cli.hpp"
#include "program/flags.hpp"
#include "volume/atomic_file.hpp"
#include "volume/io.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string out;
  std::uint64_t seed = 1;
  std::vector<int> size{128};      // one for every axis, or X,Y,Z
  std::vector<double> spacing_mm;  // empty: the realism's default; one, or X,Y,Z
  int phases = 14;
  unsigned threads = 2;
  std::string realism = "ideal";
  int sorting_artefacts = 0;  // phases with a slab of slices from a neighbouring phase
  int landmarks = 300;
};

constexpr double kFieldOfViewMm = 384;
// Clinical slices are this much thicker than the in-plane voxel: 3 × 3 × 5 mm at 128 voxels
// (the 2.7 × 2.7 × 5 mm of a clinical 4D CT), 1.5 × 1.5 × 2.5 mm at 256 (DIR-Lab's slices).
constexpr double kClinicalSliceRatio = 5.0 / 3.0;

// One value for every axis, or one for each; anything else is bad usage naming the flag.
template <typename T>
glm::vec<3, T, glm::defaultp> per_axis(const std::vector<T>& values, const char* flag) {
  if (values.size() == 1) return glm::vec<3, T, glm::defaultp>(values[0]);
  if (values.size() == 3) return {values[0], values[1], values[2]};
  throw BadUsage(fmt::format("{}: give one value or three (X,Y,Z), not {}", flag, values.size()));
}

// Voxels centred on the body's axis, LPS axes. By default the field of view is 384 mm along
// every axis (ideal), or across the body with slices kClinicalSliceRatio thicker (clinical).
volume::Geometry phantom_grid(const Options& options) {
  volume::Geometry grid;
  grid.size = per_axis(options.size, "--size");
  if (!options.spacing_mm.empty()) {
    grid.spacing_mm = per_axis(options.spacing_mm, "--spacing");
  } else {
    grid.spacing_mm = kFieldOfViewMm / glm::dvec3(grid.size);
    if (options.realism == "clinical") grid.spacing_mm.z = kClinicalSliceRatio * grid.spacing_mm.x;
  }
  grid.origin_mm = -0.5 * glm::dvec3(grid.size - 1) * grid.spacing_mm;
  return grid;
}

motion::Scanner phantom_scanner(const Options& options, const volume::Geometry& grid) {
  return options.realism == "clinical" ? motion::Scanner::clinical(grid) : motion::Scanner::ideal();
}

std::string numbered(const char* stem, int phase, const char* extension) {
  return fmt::format("{}-{:02}{}", stem, phase, extension);
}

// Serialised progress lines on stderr, with the time since the start.
class Progress {
 public:
  explicit Progress(int total) : total_(total), start_(Clock::now()) {}
  void done(const std::string& what) {
    std::lock_guard lock(mutex_);
    ++finished_;
    fmt::print(stderr, "[{:3}/{}] {:5.1f} s  {}\n", finished_, total_, seconds(), what);
  }
  double seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  std::mutex mutex_;
  int total_;
  int finished_ = 0;
  Clock::time_point start_;
};

// Runs jobs on `threads` threads, each job on one; stops at the first failure or interrupt
// and rethrows it.
void run_jobs(const std::vector<std::function<void()>>& jobs, unsigned threads) {
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto work = [&] {
    for (std::size_t n; !failed && !interrupted && (n = next++) < jobs.size();) {
      try {
        jobs[n]();
      } catch (...) {
        std::lock_guard lock(failure_mutex);
        if (!failure) failure = std::current_exception();
        failed = true;
      }
    }
  };
  std::vector<std::thread> helpers;
  for (unsigned t = 1; t < threads; ++t) helpers.emplace_back(work);
  work();
  for (auto& helper : helpers) helper.join();
  if (failure) std::rethrow_exception(failure);
  if (interrupted) throw Failure("interrupted; the output folder is incomplete");
}

void write_labels_json(const fs::path& path) {
  nlohmann::ordered_json names;
  for (const auto& [tissue, name] : motion::tissue_names())
    names[std::to_string(static_cast<int>(tissue))] = std::string(name);
  volume::write_file_atomically(path, names.dump(2) + "\n");
}

// How the folder was made: what a benchmark reads to name the phantom it ran on.
void write_phantom_json(const fs::path& path, const Options& options, const volume::Geometry& grid,
                        const motion::Scanner& scanner) {
  auto triple = [](const auto& v) { return nlohmann::json::array({v.x, v.y, v.z}); };
  nlohmann::ordered_json about;
  about["realism"] = options.realism;
  about["seed"] = options.seed;
  about["phases"] = options.phases;
  about["size"] = triple(grid.size);
  about["spacing_mm"] = triple(grid.spacing_mm);
  about["origin_mm"] = triple(grid.origin_mm);
  about["noise"] = scanner.noise_per_phase ? "per phase" : "carried by the motion";
  about["noise_hu"] = scanner.noise_hu > 0 ? nlohmann::json(scanner.noise_hu)
                                           : nlohmann::json("the patient's (14-22)");
  about["lung_density_follows_volume"] = scanner.lung_density_follows_volume;
  about["slice_thickness_mm"] = scanner.slice_thickness_mm;
  about["sorting_artefacts"] = options.sorting_artefacts;
  about["landmarks"] = options.landmarks;
  volume::write_file_atomically(path, about.dump(2) + "\n");
}

// Which slices of which phase show another phase (k indices from 0, inclusive).
void write_sorting_csv(const fs::path& path,
                       const std::vector<std::optional<motion::MisSortedSlab>>& slabs) {
  std::string text = "phase,first_slice,last_slice,from_phase\n";
  for (std::size_t phase = 0; phase < slabs.size(); ++phase)
    if (const auto& slab = slabs[phase])
      text += fmt::format("{},{},{},{}\n", phase, slab->first_slice, slab->last_slice,
                          slab->from_phase);
  volume::write_file_atomically(path, text);
}

// landmarks.csv (what each is, where in the reference), and for every phase where it is seen:
// landmarks-NN.txt (DIR-Lab: voxel indices from 1) and landmarks-NN.pts (elastix: mm).
void write_landmarks(const fs::path& folder, const std::vector<motion::Landmark>& landmarks,
                     const volume::Geometry& grid, int phases) {
  std::string table = "landmark,tissue,kind,x_mm,y_mm,z_mm\n";
  for (std::size_t n = 0; n < landmarks.size(); ++n) {
    const motion::Landmark& landmark = landmarks[n];
    table +=
        fmt::format("{},{},{},{:.4f},{:.4f},{:.4f}\n", n + 1,
                    motion::tissue_names()[std::size_t(landmark.tissue)].name, landmark.kind,
                    landmark.reference_xyz.x, landmark.reference_xyz.y, landmark.reference_xyz.z);
  }
  volume::write_file_atomically(folder / "landmarks.csv", table);
  for (int phase = 0; phase < phases; ++phase) {
    std::vector<glm::dvec3> seen;
    for (const motion::Landmark& landmark : landmarks) seen.push_back(landmark.seen_xyz[phase]);
    volume::write_file_atomically(folder / fmt::format("landmarks-{:02}.txt", phase),
                                  motion::dirlab_points(seen, grid));
    volume::write_file_atomically(folder / fmt::format("landmarks-{:02}.pts", phase),
                                  motion::elastix_points(seen));
  }
}

void write_surrogate_csv(const fs::path& path, const motion::Acquisition& acquisition) {
  std::string text = "phase,time_s,volume_ml,flow_ml_s,reference\n";
  for (const auto& p : acquisition.phases)
    text += fmt::format("{},{:.4f},{:.3f},{:.3f},{}\n", p.phase, p.time_s, p.state.volume_ml,
                        p.state.flow_ml_s, p.phase == acquisition.reference ? 1 : 0);
  volume::write_file_atomically(path, text);
}

// The whole spirometer trace at 25 Hz: what a simulated spirometer replays.
void write_spirometry_csv(const fs::path& path, const motion::SpirometrySignal& signal) {
  std::string text = "time_s,volume_ml,flow_ml_s\n";
  for (int n = 0; n <= 60 * 25; ++n) {
    const double t = n / 25.0;
    text += fmt::format("{:.2f},{:.3f},{:.3f}\n", t, signal.volume_ml(t), signal.flow_ml_s(t));
  }
  volume::write_file_atomically(path, text);
}

// The phase of deepest exhalation: the largest motion, the one the pictures show.
int exhale_phase(const motion::Acquisition& acquisition) {
  int deepest = 0;
  for (const auto& p : acquisition.phases)
    if (p.state.volume_ml < acquisition.phases[deepest].state.volume_ml) deepest = p.phase;
  return deepest;
}

// The coronal plane through the tumour, where lungs, liver, heart and the domes all show.
int picture_plane(const motion::Phantom& phantom) {
  const glm::dvec3 ijk = phantom.grid().to_ijk(phantom.patient().anatomy.tumour_centre_mm);
  return std::clamp(static_cast<int>(std::lround(ijk.y)), 0, phantom.grid().size.y - 1);
}

// --- A plot drawn with the Picture type: curves and dots in a box, ticks and axis titles.

class Plot {
 public:
  Plot(double x_low, double x_high, double y_low, double y_high)
      : x_low_(x_low), x_high_(x_high), y_low_(y_low), y_high_(y_high) {}

  void dot(double x, double y, int radius, volume::Rgb colour) {
    disc(to_pixel(x, y), radius, colour);
  }
  void line(double x0, double y0, double x1, double y1, volume::Rgb colour, int radius = 0) {
    const glm::dvec2 a = to_pixel(x0, y0), b = to_pixel(x1, y1);
    const int steps = std::max(1, static_cast<int>(glm::length(b - a)));
    for (int n = 0; n <= steps; ++n) disc(a + (b - a) * (double(n) / steps), radius, colour);
  }
  // The box, the zero line when zero is in range, ticks with their values, the axis titles.
  void axes(const std::string& x_title, const std::string& y_title) {
    const volume::Rgb grey{160, 160, 160};
    line(x_low_, y_low_, x_high_, y_low_, grey);
    line(x_low_, y_high_, x_high_, y_high_, grey);
    line(x_low_, y_low_, x_low_, y_high_, grey);
    line(x_high_, y_low_, x_high_, y_high_, grey);
    if (y_low_ < 0 && y_high_ > 0) line(x_low_, 0, x_high_, 0, grey);
    const volume::TextStyle ticks{11, {40, 40, 40}, false, false};
    for (double x : tick_values(x_low_, x_high_)) {
      const glm::dvec2 at = to_pixel(x, y_low_);
      for (int d = 1; d <= 4; ++d) put(at + glm::dvec2(0, d), grey);
      const std::string text = fmt::format("{:g}", x);
      volume::draw_text(picture_, int(at.x) - volume::text_width(text, ticks) / 2, int(at.y) + 17,
                        text, ticks);
    }
    for (double y : tick_values(y_low_, y_high_)) {
      const glm::dvec2 at = to_pixel(x_low_, y);
      for (int d = 1; d <= 4; ++d) put(at - glm::dvec2(d, 0), grey);
      const std::string text = fmt::format("{:g}", y);
      volume::draw_text(picture_, int(at.x) - 7 - volume::text_width(text, ticks), int(at.y) + 4,
                        text, ticks);
    }
    const volume::TextStyle title{13, {0, 0, 0}, false, false};
    volume::draw_text(picture_, kLeft + (plot_width() - volume::text_width(x_title, title)) / 2,
                      picture_.height - 8, x_title, title);
    volume::TextStyle vertical = title;
    vertical.vertical = true;
    volume::draw_text(picture_, 16, kTop + (plot_height() + volume::text_width(y_title, title)) / 2,
                      y_title, vertical);
  }
  const volume::Picture& picture() const { return picture_; }

 private:
  static constexpr int kLeft = 64, kRight = 16, kTop = 12, kBottom = 46;
  int plot_width() const { return picture_.width - kLeft - kRight; }
  int plot_height() const { return picture_.height - kTop - kBottom; }
  // Round values 1, 2 or 5 × 10^n apart, about five of them, inside [low, high].
  static std::vector<double> tick_values(double low, double high) {
    const double rough = (high - low) / 5;
    const double power = std::pow(10.0, std::floor(std::log10(rough)));
    double step = power;
    for (double factor : {2.0, 5.0, 10.0})
      if (step < rough) step = factor * power;
    std::vector<double> values;
    for (double v = std::ceil(low / step) * step; v <= high; v += step)
      values.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
    return values;
  }
  glm::dvec2 to_pixel(double x, double y) const {
    return {kLeft + (x - x_low_) / (x_high_ - x_low_) * plot_width(),
            kTop + plot_height() - (y - y_low_) / (y_high_ - y_low_) * plot_height()};
  }
  void put(glm::dvec2 at, volume::Rgb colour) {
    const int x = static_cast<int>(std::lround(at.x)), y = static_cast<int>(std::lround(at.y));
    if (x >= 0 && y >= 0 && x < picture_.width && y < picture_.height) picture_.at(x, y) = colour;
  }
  void disc(glm::dvec2 centre, int radius, volume::Rgb colour) {
    for (int dy = -radius; dy <= radius; ++dy)
      for (int dx = -radius; dx <= radius; ++dx)
        if (dx * dx + dy * dy <= radius * radius) put(centre + glm::dvec2(dx, dy), colour);
  }
  volume::Picture picture_{520, 390, {255, 255, 255}};
  double x_low_, x_high_, y_low_, y_high_;
};

constexpr volume::Rgb kInhale{214, 39, 40}, kExhale{31, 119, 180}, kInk{0, 0, 0};
constexpr volume::Rgb kSignal{150, 150, 150};

// Left: flow v' against volume v over the acquired cycle, the phases as dots (red inhaling,
// blue exhaling), the reference ringed. Right: the true cranio-caudal displacement at the
// tumour against v: two branches at the same volume, the motion's hysteresis.
volume::Figure breathing_picture(const std::string& name, const motion::Phantom& phantom,
                                 const motion::SpirometrySignal& signal,
                                 const motion::Acquisition& acquisition, const fs::path& folder) {
  const double start = acquisition.phases.front().time_s;
  const double length = signal.time_of_cycle(signal.cycles(start) + 1.0) - start;
  const glm::dvec3 tumour = phantom.patient().anatomy.tumour_centre_mm;
  struct Sample {
    double volume, flow, shift;
  };
  std::vector<Sample> samples;
  for (int n = 0; n <= 400; ++n) {
    const motion::BreathingState state = signal.at(start + length * n / 400.0);
    samples.push_back({state.volume_ml, state.flow_ml_s, phantom.displacement(tumour, state).z});
  }
  auto range = [&](auto member, double pad) {
    auto [low, high] = std::minmax_element(samples.begin(), samples.end(),
                                           [&](auto& a, auto& b) { return a.*member < b.*member; });
    const double span = std::max(1e-6, (*high).*member - (*low).*member);
    return std::pair{(*low).*member - pad * span, (*high).*member + pad * span};
  };
  const auto [v_low, v_high] = range(&Sample::volume, 0.08);
  const auto [f_low, f_high] = range(&Sample::flow, 0.08);
  const auto [s_low, s_high] = range(&Sample::shift, 0.08);
  Plot loop(v_low, v_high, f_low, f_high);
  Plot motion(v_low, v_high, s_low, s_high);
  loop.axes("volume v (ml)", "flow v' (ml/s)");
  motion.axes("volume v (ml)", "u_z at the tumour (mm, + superior)");
  for (std::size_t n = 1; n < samples.size(); ++n) {
    const Sample &a = samples[n - 1], &b = samples[n];
    const volume::Rgb colour = b.flow >= 0 ? kInhale : kExhale;
    loop.line(a.volume, a.flow, b.volume, b.flow, kSignal, 1);
    motion.line(a.volume, a.shift, b.volume, b.shift, colour, 1);
  }
  for (const auto& p : acquisition.phases) {
    const double shift = phantom.displacement(tumour, p.state).z;
    if (p.phase == acquisition.reference) {
      loop.dot(p.state.volume_ml, p.state.flow_ml_s, 8, kInk);
      motion.dot(p.state.volume_ml, shift, 8, kInk);
    }
    const volume::Rgb colour = p.state.flow_ml_s >= 0 ? kInhale : kExhale;
    loop.dot(p.state.volume_ml, p.state.flow_ml_s, 5, colour);
    motion.dot(p.state.volume_ml, shift, 5, colour);
  }
  volume::Figure figure{
      .title = fmt::format("{}: one breathing cycle as the spirometer reads it, and the true "
                           "motion of the tumour centre",
                           name),
      .panels = {{loop.picture(), "breathing loop: flow against volume", {}},
                 {motion.picture(), "tumour motion against volume: hysteresis", {}}},
      .source = (folder / "spirometry.csv").string() + ", surrogate.csv (the phases)"};
  figure.panels[0].key.swatches = {{kSignal, "the signal over the cycle"},
                                   {kInhale, "phase while inhaling (v' > 0)"},
                                   {kExhale, "phase while exhaling"},
                                   {kInk, "reference phase (ringed)"}};
  figure.panels[1].key.swatches = {{kInhale, "inhaling branch"}, {kExhale, "exhaling branch"}};
  return figure;
}

struct PatientRun {
  std::uint64_t seed;
  motion::Patient patient;
  motion::SpirometrySignal signal;
  motion::Acquisition acquisition;
  motion::Phantom phantom;
  fs::path folder;

  PatientRun(std::uint64_t seed, const Options& options, const volume::Geometry& grid,
             fs::path where)
      : seed(seed),
        patient(motion::Patient::from_seed(seed)),
        signal(patient),
        acquisition(motion::acquire_cycle(signal, options.phases)),
        phantom(patient, grid, acquisition.phases[acquisition.reference].state,
                phantom_scanner(options, grid)),
        folder(std::move(where)) {}
  motion::BreathingState state(int phase) const { return acquisition.phases[phase].state; }
};

// What the pictures need, kept from the jobs that compute it.
struct Shown {
  int exhale_a = 0, exhale_b = 0;  // the phases of deepest exhalation
  motion::Phantom::Frame reference_a, exhale_frame_a, reference_b;
  volume::DisplacementField exhale_field_b;
};

// patient-a: phases.png, true-field-NN.png of the deepest exhalation, breathing.png.
void write_pictures_a(const PatientRun& a, const Shown& shown) {
  const volume::LabelNames names = tissue_label_names();
  const int plane_a = picture_plane(a.phantom);
  const int reference = a.acquisition.reference, exhale = shown.exhale_a;
  auto volume_text = [](const PatientRun& run, int phase) {
    return fmt::format("v = {:.0f} ml", run.state(phase).volume_ml);
  };
  volume::write_png(
      a.folder / "phases.png",
      volume::draw(
          {.title = fmt::format("patient-a (seed {}): the reference phase {:02} and the deepest "
                                "exhalation, phase {:02}; coronal slice {} through the tumour",
                                a.seed, reference, exhale, plane_a),
           .panels =
               {volume::grey_panel(shown.reference_a.ct,
                                   fmt::format("phase {:02}, reference ({})", reference,
                                               volume_text(a, reference)),
                                   "HU", plane_a),
                volume::grey_panel(
                    shown.exhale_frame_a.ct,
                    fmt::format("phase {:02}, deepest exhale ({})", exhale, volume_text(a, exhale)),
                    "HU", plane_a),
                volume::labelled_panel(shown.reference_a.ct, shown.reference_a.labels, names,
                                       fmt::format("phase {:02} with labels", reference), plane_a),
                volume::labelled_panel(shown.exhale_frame_a.ct, shown.exhale_frame_a.labels, names,
                                       fmt::format("phase {:02} with labels", exhale), plane_a)},
           .source = fmt::format("{}, {} and their {}, {}",
                                 (a.folder / numbered("phase", reference, ".nii.gz")).string(),
                                 numbered("phase", exhale, ".nii.gz"),
                                 numbered("labels", reference, ".nii.gz"),
                                 numbered("labels", exhale, ".nii.gz"))}));
  volume::write_png(
      a.folder / numbered("true-field", exhale, ".png"),
      volume::draw({.title = fmt::format("patient-a: the true displacement of phase {:02} into "
                                         "the reference phase {:02}; coronal slice {}",
                                         exhale, reference, plane_a),
                    .panels = {volume::field_panel(
                        shown.exhale_frame_a.field,
                        fmt::format("u_{:02} over phase {:02}", exhale, reference), plane_a, 0,
                        &shown.reference_a.ct)},
                    .source = (a.folder / numbered("true-field", exhale, ".nii.gz")).string()}));
  volume::write_png(a.folder / "breathing.png",
                    volume::draw(breathing_picture(fmt::format("patient-a (seed {})", a.seed),
                                                   a.phantom, a.signal, a.acquisition, a.folder)));
}

// patient-b: ct.png, true-field-NN.png of the deepest exhalation, breathing.png.
void write_pictures_b(const PatientRun& b, const Shown& shown) {
  const volume::LabelNames names = tissue_label_names();
  const int plane_b = picture_plane(b.phantom);
  volume::write_png(
      b.folder / "ct.png",
      volume::draw(
          {.title = fmt::format("patient-b (seed {}): the breath-hold CT at maximum inhalation; "
                                "coronal slice {} through the tumour",
                                b.seed, plane_b),
           .panels = {volume::grey_panel(shown.reference_b.ct, "breath-hold CT", "HU", plane_b),
                      volume::labelled_panel(shown.reference_b.ct, shown.reference_b.labels, names,
                                             "with labels", plane_b)},
           .source = fmt::format("{}, labels.nii.gz", (b.folder / "ct.nii.gz").string())}));
  volume::write_png(
      b.folder / numbered("true-field", shown.exhale_b, ".png"),
      volume::draw(
          {.title = fmt::format("patient-b: the true displacement of its phase {:02} "
                                "(deepest exhalation) into the breath-hold CT; coronal "
                                "slice {}",
                                shown.exhale_b, plane_b),
           .panels = {volume::field_panel(
               shown.exhale_field_b, fmt::format("u_{:02} over the breath-hold CT", shown.exhale_b),
               plane_b, 0, &shown.reference_b.ct)},
           .source = (b.folder / numbered("true-field", shown.exhale_b, ".nii.gz")).string()}));
  volume::write_png(b.folder / "breathing.png",
                    volume::draw(breathing_picture(fmt::format("patient-b (seed {})", b.seed),
                                                   b.phantom, b.signal, b.acquisition, b.folder)));
}

void phantom(const Options& options) {
  if (options.out.empty()) throw BadUsage("--out DIR is required");
  const volume::Geometry grid = phantom_grid(options);
  const fs::path out = options.out;
  std::error_code error;
  fs::create_directories(out / "patient-a", error);
  if (!error) fs::create_directories(out / "patient-b", error);
  if (error)
    throw Failure(fmt::format("cannot create {}: {}. Choose a folder you can write to.",
                              out.string(), error.message()));

  fmt::print(stderr, "tidal phantom: {}, {}, in {} (seed {}, patient-b seed {})\n", grid.describe(),
             options.realism, out.string(), options.seed, options.seed + 1);
  const PatientRun a(options.seed, options, grid, out / "patient-a");
  const PatientRun b(options.seed + 1, options, grid, out / "patient-b");
  const int exhale_a = exhale_phase(a.acquisition), exhale_b = exhale_phase(b.acquisition);
  const auto slabs =
      motion::mis_sorted_slabs(a.patient, a.acquisition, grid, options.sorting_artefacts);

  Shown shown;
  shown.exhale_a = exhale_a;
  shown.exhale_b = exhale_b;

  std::vector<std::function<void()>> jobs;
  Progress progress(2 * options.phases + 1);
  for (int phase = 0; phase < options.phases; ++phase) {
    jobs.push_back([&, phase] {
      const auto& slab = slabs[phase];
      motion::Phantom::Frame frame = a.phantom.frame(a.state(phase), 1, slab ? &*slab : nullptr);
      volume::write_image(a.folder / numbered("phase", phase, ".nii.gz"), frame.ct);
      volume::write_labels(a.folder / numbered("labels", phase, ".nii.gz"), frame.labels);
      volume::write_field(a.folder / numbered("true-field", phase, ".nii.gz"), frame.field);
      progress.done(fmt::format("patient-a phase {:02}", phase));
      if (phase == a.acquisition.reference)
        shown.reference_a = std::move(frame);
      else if (phase == exhale_a)
        shown.exhale_frame_a = std::move(frame);
    });
  }
  jobs.push_back([&] {
    motion::Phantom::Frame frame = b.phantom.frame(b.state(b.acquisition.reference), 1);
    volume::write_image(b.folder / "ct.nii.gz", frame.ct);
    volume::write_labels(b.folder / "labels.nii.gz", frame.labels);
    progress.done("patient-b breath-hold CT");
    shown.reference_b = std::move(frame);
  });
  for (int phase = 0; phase < options.phases; ++phase) {
    jobs.push_back([&, phase] {
      volume::DisplacementField field = b.phantom.field(b.state(phase), 1);
      volume::write_field(b.folder / numbered("true-field", phase, ".nii.gz"), field);
      progress.done(fmt::format("patient-b true field {:02}", phase));
      if (phase == exhale_b) shown.exhale_field_b = std::move(field);
    });
  }
  try {
    write_labels_json(out / "labels.json");
    write_phantom_json(out / "phantom.json", options, grid, a.phantom.scanner());
    for (const PatientRun* run : {&a, &b}) {
      write_surrogate_csv(run->folder / "surrogate.csv", run->acquisition);
      write_spirometry_csv(run->folder / "spirometry.csv", run->signal);
    }
    if (options.sorting_artefacts > 0) write_sorting_csv(a.folder / "sorting-artefacts.csv", slabs);
    if (options.landmarks > 0) {
      std::vector<motion::BreathingState> states;
      for (int phase = 0; phase < options.phases; ++phase) states.push_back(a.state(phase));
      write_landmarks(a.folder, a.phantom.landmarks(options.landmarks, states, slabs), grid,
                      options.phases);
    }
    run_jobs(jobs, options.threads);

    write_pictures_a(a, shown);
    write_pictures_b(b, shown);
  } catch (const volume::IoError& e) {
    throw Failure(e.what());
  } catch (const std::runtime_error& e) {  // write_png
    throw Failure(e.what());
  }
  fmt::print(
      "{}: patient-a {} phases (reference {:02}, deepest exhale {:02}), patient-b "
      "breath-hold CT and {} true fields, in {:.1f} s\n",
      out.string(), options.phases, a.acquisition.reference, exhale_a, options.phases,
      progress.seconds());
}

void add_phantom_command(CLI::App& app) {
  static Options options;
  auto* cmd = app.add_subcommand(
      "phantom",
      "Write a breathing 4D CT phantom and a breath-hold 3D CT phantom with their true "
      "motion (docs/phantom.md)");
  cmd->add_option("--out", options.out, "Folder to write (created if missing)")->required();
  cmd->add_option("--seed", options.seed, "Patient-a's seed; patient-b gets seed + 1 (default 1)")
      ->check(program::integer_in(0, program::kNoLimit));
  cmd->add_option("--size", options.size, "Voxels along each axis, or along X,Y,Z (default 128)")
      ->check(program::integer_in(16, 512))
      ->delimiter(',')
      ->expected(1, 3);
  cmd->add_option("--spacing", options.spacing_mm,
                  "Voxel size in mm, or X,Y,Z (default: a 384 mm field of view; clinical: "
                  "slices 5/3 as thick, 3 × 3 × 5 mm at 128)")
      ->check(program::number_above(0, 100))
      ->delimiter(',')
      ->expected(1, 3);
  cmd->add_option("--realism", options.realism,
                  "ideal (noise carried by the motion, no slice profile) or clinical (noise of "
                  "its own per phase, lung density following the motion, slice profile; "
                  "docs/phantom.md) (default ideal)")
      ->check(CLI::IsMember({"ideal", "clinical"}));
  cmd->add_option("--sorting-artefacts", options.sorting_artefacts,
                  "Phases (never the reference) in which a 40 mm slab of slices shows a "
                  "neighbouring phase, as a 4D CT's sorting does; their true fields and labels "
                  "show it too (default 0)")
      ->check(program::integer_in(0, 99));
  cmd->add_option("--landmarks", options.landmarks,
                  "About this many landmarks of patient-a, with their true position in every "
                  "phase, in DIR-Lab and elastix files (default 300; 0: none)")
      ->check(program::integer_in(0, 10000));
  cmd->add_option("--phases", options.phases,
                  "Phases of the 4D CT (default 14, as in the paper; a model needs at least 3)")
      ->check(program::integer_in(3, 100));
  cmd->add_option("--threads", options.threads, "Threads (default 2)")
      ->check(program::integer_in(1, 64));
  cmd->callback([] { phantom(options); });
}

const Verb phantom_verb{"phantom", add_phantom_command};

}  // namespace
}  // namespace tidal::cli
