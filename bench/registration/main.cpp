// registration_bench: Tidal's registration side by side with elastix and plastimatch on the
// phantom's intra-patient pair (issue 4, ARCHITECTURE §5: mean error ≤ 0.5 mm at 128³, faster
// than elastix). Patient A (seed 1) of `tidal phantom`, generated in process: fixed = the
// phase of deepest exhalation (smallest volume), moving = the reference (maximum inhalation),
// as in docs/registration.md. Every field is scored against the phantom's true field of the
// fixed phase, in the fixed phase's labels, with motion/evaluation.hpp.
//
// Every tool gets the same: the two images as uncompressed MetaImage files, the same threads,
// and per row the same labels — none, or the body (the metric counted there only: Tidal's
// --metric-mask, elastix's -fMask, plastimatch's fixed_roi); Tidal's sliding row also has the
// cavity's organs, which no peer here can use. Every tool runs as a process (`tidal register`,
// elastix + transformix, plastimatch register) timed by its wall time, its own reading and
// writing included.
#include <fcntl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "motion/evaluation.hpp"
#include "motion/field_algebra.hpp"
#include "motion/phantom.hpp"
#include "registration/registration.hpp"
#include "volume/io.hpp"
#include "volume/metaimage.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using tidal::motion::Mask;
using tidal::motion::Tissue;
using tidal::volume::DisplacementField;
using tidal::volume::Image;
using Clock = std::chrono::steady_clock;

constexpr double kFieldOfViewMm = 384;  // as `tidal phantom`: the grid sets the spacing
constexpr int kPhases = 14;
constexpr double kPleuraBandMm = 10;  // issue 4: sliding must win within 10 mm of the pleura
// Peers take minutes from 128³ on (PLATFORM.md: ~113 s elastix, ~221 s plastimatch); larger
// grids are Tidal's alone.
constexpr int kLargestPeerGrid = 128;
constexpr int kQuickGrid = 32;
constexpr int kQuickPeerIterations = 20;
constexpr int kDefaultThreads = 2;  // the reference machine's cores

struct Pair {
  int grid = 0;
  Image fixed, moving;
  tidal::volume::Labels labels;  // the fixed phase's
  DisplacementField truth;       // the fixed phase's true field into the reference
};

Pair make_pair(int n) {
  const tidal::motion::Patient patient = tidal::motion::Patient::from_seed(1);
  const tidal::motion::SpirometrySignal signal(patient);
  const tidal::motion::Acquisition acquisition = tidal::motion::acquire_cycle(signal, kPhases);
  const auto deepest = std::min_element(
      acquisition.phases.begin(), acquisition.phases.end(),
      [](const auto& a, const auto& b) { return a.state.volume_ml < b.state.volume_ml; });
  const double spacing_mm = kFieldOfViewMm / n;
  tidal::volume::Geometry grid;
  grid.size = glm::ivec3(n);
  grid.spacing_mm = glm::dvec3(spacing_mm);
  grid.origin_mm = glm::dvec3(-0.5 * (n - 1) * spacing_mm);
  const tidal::motion::BreathingState reference = acquisition.phases[acquisition.reference].state;
  const tidal::motion::Phantom phantom(patient, grid, reference);
  tidal::motion::Phantom::Frame exhale = phantom.frame(deepest->state);
  return {n, std::move(exhale.ct), phantom.frame(reference).ct, std::move(exhale.labels),
          std::move(exhale.field)};
}

struct Regions {
  Mask lungs, liver, lungs_liver, body, pleura;
};

// The sliding mask of docs/registration.md, its best on this pair: the organs of the pleural
// and abdominal cavity, closed by 20 mm so that the layers between them slide with them and
// only the boundary along the body wall slides.
constexpr Tissue kCavityOrgans[] = {Tissue::lung_left, Tissue::lung_right, Tissue::liver,
                                    Tissue::tumour,    Tissue::heart,      Tissue::spleen,
                                    Tissue::stomach,   Tissue::aorta};
constexpr double kSlidingClosingMm = 20;

// What a row gives its tool besides the two images.
enum class Labels {
  none,
  body,             // the metric counted in the body only
  body_and_cavity,  // and the cavity's organs slide along the body wall (Tidal's sliding row)
};

const char* name_of(Labels labels) {
  switch (labels) {
    case Labels::none:
      return "none";
    case Labels::body:
      return "body";
    case Labels::body_and_cavity:
      return "body+cavity";
  }
  return "?";
}

Regions regions_of(const tidal::volume::Labels& labels) {
  const std::int32_t lungs[] = {std::int32_t(Tissue::lung_left), std::int32_t(Tissue::lung_right)};
  const std::int32_t liver[] = {std::int32_t(Tissue::liver)};
  const std::int32_t lungs_liver[] = {lungs[0], lungs[1], liver[0]};
  std::vector<std::int32_t> body;  // every tissue: the patient, not air
  for (const auto& [tissue, name] : tidal::motion::tissue_names())
    if (tissue != Tissue::background) body.push_back(std::int32_t(tissue));
  Regions regions{tidal::motion::label_mask(labels, lungs),
                  tidal::motion::label_mask(labels, liver),
                  tidal::motion::label_mask(labels, lungs_liver),
                  tidal::motion::label_mask(labels, body),
                  {}};
  regions.pleura = tidal::motion::intersection(
      tidal::motion::boundary_band(regions.lungs, kPleuraBandMm), regions.body);
  return regions;
}

// The inputs every tool reads, written once per grid: uncompressed MetaImage, LPS like Tidal,
// no orientation to convert.
struct Scratch {
  fs::path folder;
  fs::path fixed, moving;
  fs::path labels;  // the fixed phase's labels, for Tidal's sliding mask
  fs::path body;    // 1 in the body, 0 in the air: every tool's body mask
};

void write_inputs(const Scratch& scratch, const Pair& pair, const Regions& regions) {
  tidal::volume::write_metaimage_image(scratch.fixed, pair.fixed, false);
  tidal::volume::write_metaimage_image(scratch.moving, pair.moving, false);
  tidal::volume::write_metaimage_labels(scratch.labels, pair.labels, false);
  tidal::volume::Labels body(regions.body.geometry);
  for (std::size_t n = 0; n < body.voxels.size(); ++n) body.voxels[n] = regions.body.voxels[n];
  tidal::volume::write_metaimage_labels(scratch.body, body, false);
}

struct Run {
  const Pair& pair;
  const Regions& regions;
  const Scratch& scratch;
  Labels labels;
  unsigned threads;
  bool quick;
};

// The row's folder: <tool>-<labels>-<grid>.
fs::path row_folder(const Run& run, const std::string& tool) {
  const fs::path out =
      run.scratch.folder / fmt::format("{}-{}-{}", tool, name_of(run.labels), run.pair.grid);
  fs::create_directories(out);
  return out;
}

struct Row {
  std::string tool;
  Labels labels = Labels::none;
  int grid = 0;
  unsigned threads = 0;
  double seconds = 0;
  tidal::motion::ErrorStats lungs_liver, lungs, liver, body, pleura;
  double min_jacobian = 0;
  std::size_t folded_voxels = 0;  // in the body
  double ssd_before = 0, ssd_after = 0;
  double motion_mm = 0;  // mean true motion in lungs and liver
};

// Scores a field; also checks, on the data, that it follows Tidal's convention (moving
// sampled at x + u(x) looks like fixed): a field that does not lower the SSD fails its row.
Row score(std::string tool, const Run& run, double seconds, const DisplacementField& field) {
  const Pair& pair = run.pair;
  const Regions& regions = run.regions;
  if (!field.geometry.same_grid(pair.fixed.geometry))
    throw std::runtime_error(fmt::format("{}'s field lies on {}, not on the fixed image's {}", tool,
                                         field.geometry.describe(),
                                         pair.fixed.geometry.describe()));
  Row row;
  row.tool = std::move(tool);
  row.labels = run.labels;
  row.threads = run.threads;
  row.grid = pair.grid;
  row.seconds = seconds;
  row.lungs_liver = tidal::motion::field_error(field, pair.truth, regions.lungs_liver);
  row.lungs = tidal::motion::field_error(field, pair.truth, regions.lungs);
  row.liver = tidal::motion::field_error(field, pair.truth, regions.liver);
  row.body = tidal::motion::field_error(field, pair.truth, regions.body);
  row.pleura = tidal::motion::field_error(field, pair.truth, regions.pleura);
  row.motion_mm = tidal::motion::field_magnitude(pair.truth, regions.lungs_liver).mean_mm;
  const tidal::motion::JacobianDeterminant jacobian = tidal::motion::jacobian_determinant(field);
  row.min_jacobian = std::numeric_limits<double>::infinity();
  for (std::size_t v = 0; v < regions.body.voxels.size(); ++v) {
    if (!regions.body.voxels[v]) continue;
    const double determinant = jacobian.determinant.voxels[v];
    row.min_jacobian = std::min(row.min_jacobian, determinant);
    if (determinant <= 0) ++row.folded_voxels;
  }
  using tidal::registration::Metric;
  row.ssd_before = tidal::registration::metric_value(Metric::ssd, pair.fixed, pair.moving);
  row.ssd_after = tidal::registration::metric_value(
      Metric::ssd, pair.fixed, tidal::motion::warp_image_extending(pair.moving, field));
  if (!(row.ssd_after < row.ssd_before))
    throw std::runtime_error(fmt::format(
        "{}'s field does not make the moving image look like the fixed one (SSD {:.1f} → "
        "{:.1f}): it is not x ↦ x + u(x) from fixed to moving, or the registration failed",
        row.tool, row.ssd_before, row.ssd_after));
  return row;
}

// --- Every tool: a subprocess in a scratch folder, its output in a log there.

std::optional<fs::path> on_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::istringstream folders(path ? path : "");
  for (std::string folder; std::getline(folders, folder, ':');) {
    const fs::path candidate = fs::path(folder.empty() ? "." : folder) / program;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return std::nullopt;
}

// The last lines of a log, for an error message.
std::string tail_of(const fs::path& log, std::size_t lines = 15) {
  std::ifstream in(log);
  std::vector<std::string> all;
  for (std::string line; std::getline(in, line);) all.push_back(line);
  std::string tail;
  for (std::size_t n = all.size() > lines ? all.size() - lines : 0; n < all.size(); ++n)
    tail += "  " + all[n] + "\n";
  return tail;
}

// Runs argv to the end with stdout and stderr appended to `log`; throws unless it exits 0.
void run_program(const std::vector<std::string>& argv, const fs::path& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::vector<char*> args;
  for (const std::string& arg : argv) args.push_back(const_cast<char*>(arg.c_str()));
  args.push_back(nullptr);
  pid_t child = 0;
  const int spawned = ::posix_spawnp(&child, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0)
    throw std::runtime_error(fmt::format("cannot start {}: {}", argv[0], std::strerror(spawned)));
  int status = 0;
  ::waitpid(child, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error(fmt::format("{} failed ({}); the end of its log {}:\n{}", argv[0],
                                         WIFEXITED(status)
                                             ? fmt::format("exit {}", WEXITSTATUS(status))
                                             : fmt::format("signal {}", WTERMSIG(status)),
                                         log.string(), tail_of(log)));
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(fmt::format("cannot read {}", path.string()));
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error(fmt::format("cannot write {}", path.string()));
}

// Every line that starts with `prefix` gets `line` instead (the parameter files' max-iteration
// lines, for --quick).
std::string replace_lines(const std::string& text, std::string_view prefix,
                          const std::string& line) {
  std::istringstream in(text);
  std::string out;
  for (std::string current; std::getline(in, current);)
    out += (current.starts_with(prefix) ? line : current) + "\n";
  return out;
}

// `tidal register` with its defaults; the body as --metric-mask, and for the sliding row the
// cavity's organs of the fixed labels closed by 20 mm as docs/registration.md recommends.
Row run_tidal(const Run& run, const fs::path& tidal_exe) {
  const bool sliding = run.labels == Labels::body_and_cavity;
  const std::string tool = sliding ? "tidal-sliding" : "tidal-diffusive";
  const fs::path out = row_folder(run, tool);
  const fs::path field = out / "field.nii";  // uncompressed, as the peers write theirs
  std::vector<std::string> argv = {tidal_exe.string(),
                                   "register",
                                   "--fixed",
                                   run.scratch.fixed.string(),
                                   "--moving",
                                   run.scratch.moving.string(),
                                   "--out",
                                   field.string(),
                                   "--threads",
                                   std::to_string(run.threads)};
  if (run.labels != Labels::none)
    argv.insert(argv.end(), {"--metric-mask", run.scratch.body.string()});
  if (sliding) {
    std::vector<int> cavity;
    for (const Tissue tissue : kCavityOrgans) cavity.push_back(int(tissue));
    argv.insert(argv.end(), {"--regularizer", "sliding", "--mask", run.scratch.labels.string(),
                             "--mask-labels", fmt::format("{}", fmt::join(cavity, ",")),
                             "--mask-closing", fmt::format("{}", kSlidingClosingMm)});
  }
  const auto start = Clock::now();
  run_program(argv, out / "log.txt");
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return score(tool, run, seconds, tidal::volume::read_field(field));
}

Row run_elastix(const Run& run, const fs::path& parameters) {
  const fs::path out = row_folder(run, "elastix");
  fs::create_directories(out);
  std::string text = read_text(parameters);
  if (run.quick)
    text = replace_lines(text, "(MaximumNumberOfIterations",
                         fmt::format("(MaximumNumberOfIterations {})", kQuickPeerIterations));
  const fs::path used = out / "parameters.txt";
  write_text(used, text);
  const fs::path log = out / "log.txt";
  const std::string threads = std::to_string(run.threads);
  std::vector<std::string> argv = {"elastix",
                                   "-f",
                                   run.scratch.fixed.string(),
                                   "-m",
                                   run.scratch.moving.string(),
                                   "-p",
                                   used.string(),
                                   "-out",
                                   out.string(),
                                   "-threads",
                                   threads};
  if (run.labels == Labels::body) argv.insert(argv.end(), {"-fMask", run.scratch.body.string()});
  const auto start = Clock::now();
  run_program(argv, log);
  run_program({"transformix", "-def", "all", "-tp", (out / "TransformParameters.0.txt").string(),
               "-out", out.string(), "-threads", threads},
              log);
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return score("elastix", run, seconds,
               tidal::volume::read_metaimage_field(out / "deformationField.mha"));
}

// plastimatch takes its threads from OMP_NUM_THREADS, which main() sets.
Row run_plastimatch(const Run& run, const fs::path& stages) {
  const fs::path out = row_folder(run, "plastimatch");
  const fs::path field = out / "field.mha";
  std::string text = read_text(stages);
  if (run.quick)
    text = replace_lines(text, "max_its=", fmt::format("max_its={}", kQuickPeerIterations));
  const std::string roi =
      run.labels == Labels::body ? fmt::format("fixed_roi={}\n", run.scratch.body.string()) : "";
  const fs::path command = out / "register.txt";
  write_text(command, fmt::format("[GLOBAL]\nfixed={}\nmoving={}\n{}vf_out={}\n\n{}",
                                  run.scratch.fixed.string(), run.scratch.moving.string(), roi,
                                  field.string(), text));
  const auto start = Clock::now();
  run_program({"plastimatch", "register", command.string()}, out / "log.txt");
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return score("plastimatch", run, seconds, tidal::volume::read_metaimage_field(field));
}

// --- Output

void print_header() {
  fmt::print(
      "{:<16} {:<12} {:>5} {:>7} {:>8} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>8} {:>10} {:>8} "
      "{:>7}\n",
      "tool", "labels", "grid", "threads", "seconds", "mean_mm", "p95_mm", "lungs_mm", "lungs_p95",
      "liver_mm", "liver_p95", "body_mm", "pleura_mm", "min_jac", "folded");
}

// The band along the pleura holds no voxel centre on grids coarser than kPleuraBandMm.
std::string pleura_mean(const Row& row, bool json) {
  if (row.pleura.voxels == 0) return json ? "null" : "-";
  return json ? fmt::format("{:.4f}", row.pleura.mean_mm)
              : fmt::format("{:.2f}", row.pleura.mean_mm);
}

void print_row(const Row& row, bool json) {
  if (json)
    fmt::print(
        "{{\"tool\":\"{}\",\"labels\":\"{}\",\"grid\":{},\"threads\":{},\"seconds\":{:.3f},"
        "\"mean_mm\":{:.4f},\"p95_mm\":{:.4f},"
        "\"min_jacobian\":{:.4f},\"lungs_mean_mm\":{:.4f},\"lungs_p95_mm\":{:.4f},"
        "\"liver_mean_mm\":{:.4f},\"liver_p95_mm\":{:.4f},\"body_mean_mm\":{:.4f},"
        "\"pleura_mean_mm\":{},\"folded_voxels\":{},\"motion_mm\":{:.4f},"
        "\"ssd_before\":{:.3f},\"ssd_after\":{:.3f}}}\n",
        row.tool, name_of(row.labels), row.grid, row.threads, row.seconds, row.lungs_liver.mean_mm,
        row.lungs_liver.p95_mm, row.min_jacobian, row.lungs.mean_mm, row.lungs.p95_mm,
        row.liver.mean_mm, row.liver.p95_mm, row.body.mean_mm, pleura_mean(row, json),
        row.folded_voxels, row.motion_mm, row.ssd_before, row.ssd_after);
  else
    fmt::print(
        "{:<16} {:<12} {:>4}³ {:>7} {:>8.1f} {:>8.2f} {:>8.2f} {:>9.2f} {:>9.2f} {:>9.2f} {:>9.2f} "
        "{:>8.2f} "
        "{:>10} {:>8.3f} {:>7}\n",
        row.tool, name_of(row.labels), row.grid, row.threads, row.seconds, row.lungs_liver.mean_mm,
        row.lungs_liver.p95_mm, row.lungs.mean_mm, row.lungs.p95_mm, row.liver.mean_mm,
        row.liver.p95_mm, row.body.mean_mm, pleura_mean(row, json), row.min_jacobian,
        row.folded_voxels);
  std::fflush(stdout);
}

[[noreturn]] void usage(int code) {
  std::fprintf(
      code == 0 ? stdout : stderr,
      "usage: registration_bench [--json] [--grids 64,128] [--tools tidal,elastix,plastimatch] "
      "[--threads N]\n"
      "                          [--quick] [--elastix-parameters FILE] [--plastimatch-stages "
      "FILE]\n"
      "  --json    one JSON object per row on stdout, notes on stderr\n"
      "  --grids   phantom grids (voxels per axis over 384 mm; default 64,128); peers only up "
      "to %d\n"
      "  --tools   which rows (default all); tidal gives Tidal's rows\n"
      "  --threads for every tool (default %d): tidal --threads, elastix -threads, "
      "OMP_NUM_THREADS\n"
      "  --quick   a %d³ pair, peers at %d iterations per stage (a smoke test, not a "
      "measurement)\n"
      "  --elastix-parameters FILE  instead of bench/registration/elastix-lung-bspline.txt\n"
      "  --plastimatch-stages FILE  instead of bench/registration/plastimatch-bspline.txt\n"
      "                             ([STAGE] sections; the benchmark writes [GLOBAL])\n",
      kLargestPeerGrid, kDefaultThreads, kQuickGrid, kQuickPeerIterations);
  std::exit(code);
}

std::vector<std::string> split(std::string_view list) {
  std::vector<std::string> items;
  while (!list.empty()) {
    const std::size_t comma = list.find(',');
    items.emplace_back(list.substr(0, comma));
    list = comma == std::string_view::npos ? std::string_view{} : list.substr(comma + 1);
  }
  return items;
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false, quick = false;
  unsigned threads = kDefaultThreads;
  std::vector<int> grids{64, 128};
  std::vector<std::string> tools{"tidal", "elastix", "plastimatch"};
  fs::path elastix_parameters = fs::path(TIDAL_BENCH_REGISTRATION_DIR) / "elastix-lung-bspline.txt";
  fs::path plastimatch_stages = fs::path(TIDAL_BENCH_REGISTRATION_DIR) / "plastimatch-bspline.txt";
  for (int a = 1; a < argc; ++a) {
    const std::string_view arg = argv[a];
    if (arg == "--json") {
      json = true;
    } else if (arg == "--quick") {
      quick = true;
    } else if (arg == "--grids" && a + 1 < argc) {
      grids.clear();
      for (const std::string& item : split(argv[++a])) {
        char* end = nullptr;
        const long n = std::strtol(item.c_str(), &end, 10);
        if (item.empty() || *end != '\0' || n < 16 || n > 512) {
          std::fprintf(stderr, "registration_bench: --grids: '%s' is not a grid of 16..512\n",
                       item.c_str());
          return 2;
        }
        grids.push_back(int(n));
      }
    } else if (arg == "--tools" && a + 1 < argc) {
      tools = split(argv[++a]);
      for (const std::string& tool : tools)
        if (tool != "tidal" && tool != "elastix" && tool != "plastimatch") {
          std::fprintf(stderr,
                       "registration_bench: --tools: unknown tool '%s' (tidal, elastix, "
                       "plastimatch)\n",
                       tool.c_str());
          return 2;
        }
    } else if (arg == "--threads" && a + 1 < argc) {
      char* end = nullptr;
      const long n = std::strtol(argv[++a], &end, 10);
      if (*argv[a] == '\0' || *end != '\0' || n < 1 || n > 64) {
        std::fprintf(stderr, "registration_bench: --threads: '%s' is not a count of 1..64\n",
                     argv[a]);
        return 2;
      }
      threads = unsigned(n);
    } else if (arg == "--elastix-parameters" && a + 1 < argc) {
      elastix_parameters = argv[++a];
    } else if (arg == "--plastimatch-stages" && a + 1 < argc) {
      plastimatch_stages = argv[++a];
    } else {
      usage(arg == "--help" || arg == "-h" ? 0 : 2);
    }
  }
  if (quick) grids = {kQuickGrid};
  auto wanted = [&](const std::string& tool) {
    return std::find(tools.begin(), tools.end(), tool) != tools.end();
  };
  const bool elastix =
      wanted("elastix") && on_path("elastix").has_value() && on_path("transformix").has_value();
  const bool plastimatch = wanted("plastimatch") && on_path("plastimatch").has_value();
  if (wanted("elastix") && !elastix)
    std::fprintf(stderr,
                 "registration_bench: elastix or transformix is not on PATH: no elastix rows "
                 "(apt install elastix, see scripts/install-deps.sh)\n");
  if (wanted("plastimatch") && !plastimatch)
    std::fprintf(stderr,
                 "registration_bench: plastimatch is not on PATH: no plastimatch rows (apt "
                 "install plastimatch, see scripts/install-deps.sh)\n");
  for (const auto& [used, file, flag] :
       {std::tuple{elastix, elastix_parameters, "--elastix-parameters"},
        std::tuple{plastimatch, plastimatch_stages, "--plastimatch-stages"}})
    if (used && !std::ifstream(file)) {
      std::fprintf(stderr, "registration_bench: %s %s: cannot read it; give a parameter file\n",
                   flag, file.c_str());
      return 2;
    }
  ::setenv("OMP_NUM_THREADS", std::to_string(threads).c_str(), 1);  // plastimatch's threads
  // `tidal register` of this build, beside this program in build/bin.
  const fs::path tidal_exe = fs::read_symlink("/proc/self/exe").parent_path() / "tidal";

  char pattern[] = "/tmp/tidal-registration-bench-XXXXXX";
  if (::mkdtemp(pattern) == nullptr) {
    std::perror("registration_bench: cannot create a scratch folder in /tmp");
    return 1;
  }
  const fs::path folder = pattern;
  const Scratch scratch{folder, folder / "fixed.mha", folder / "moving.mha", folder / "labels.mha",
                        folder / "body.mha"};

  if (!json) print_header();
  int failures = 0;
  auto attempt = [&](const std::string& what, auto&& measure) {
    try {
      print_row(measure(), json);
    } catch (const std::exception& error) {
      std::fprintf(stderr, "registration_bench: %s: %s\n", what.c_str(), error.what());
      ++failures;
    }
  };
  for (int n : grids) {
    const Pair pair = make_pair(n);
    const Regions regions = regions_of(pair.labels);
    write_inputs(scratch, pair, regions);
    const bool peers = n <= kLargestPeerGrid;
    if (!peers && (elastix || plastimatch))
      std::fprintf(stderr, "registration_bench: %d³ is for Tidal alone (peers up to %d³)\n", n,
                   kLargestPeerGrid);
    // The rows without labels first, then those with the body, then Tidal's sliding row.
    for (const Labels labels : {Labels::none, Labels::body, Labels::body_and_cavity}) {
      const Run run{pair, regions, scratch, labels, threads, quick};
      const std::string where = fmt::format("labels {} at {}³", name_of(labels), n);
      if (wanted("tidal")) attempt("tidal, " + where, [&] { return run_tidal(run, tidal_exe); });
      if (!peers || labels == Labels::body_and_cavity) continue;
      if (elastix)
        attempt("elastix, " + where, [&] { return run_elastix(run, elastix_parameters); });
      if (plastimatch)
        attempt("plastimatch, " + where, [&] { return run_plastimatch(run, plastimatch_stages); });
    }
  }
  // The peers' logs and fields go with the folder; failures named their logs above.
  if (failures == 0)
    fs::remove_all(scratch.folder);
  else
    std::fprintf(stderr, "registration_bench: kept %s for the logs\n", scratch.folder.c_str());
  return failures == 0 ? 0 : 1;
}
