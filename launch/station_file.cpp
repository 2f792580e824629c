// Reading a launch file: arguments, includes, conditions, tasks and processes (station.hpp).
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <set>
#include <sstream>

#include "bus/names.hpp"
#include "launch/station.hpp"

namespace tidal::launch {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kFileKeys{"args", "station", "include", "task", "process"};
const std::vector<std::string> kStationKeys{"name", "domain"};
const std::vector<std::string> kIncludeKeys{"file", "args", "if", "unless"};
const std::vector<std::string> kTaskKeys{"name",    "executable", "args", "env",   "cwd",
                                         "creates", "inputs",     "if",   "unless"};
const std::vector<std::string> kProcessKeys{"name",
                                            "executable",
                                            "args",
                                            "env",
                                            "cwd",
                                            "after",
                                            "ready",
                                            "required",
                                            "respawn",
                                            "respawn_delay_s",
                                            "respawn_max_delay_s",
                                            "respawn_reset_s",
                                            "max_restarts",
                                            "sigint_timeout_s",
                                            "sigterm_timeout_s",
                                            "remap",
                                            "namespace",
                                            "if",
                                            "unless"};
// Arguments every file has; a file's [args] may not declare them.
const std::vector<std::string> kBuiltIns{"file_dir", "run_dir"};

using config::type_name;

// A scalar as an argument value or a command-line word: strings as they are, numbers and
// booleans as TOML writes them.
std::optional<std::string> scalar_text(const toml::node& node) {
  if (const auto text = node.value<std::string>(); text && node.is_string()) return *text;
  if (node.is_integer()) return std::to_string(*node.value<std::int64_t>());
  if (node.is_floating_point()) return fmt::format("{}", *node.value<double>());
  if (node.is_boolean()) return *node.value<bool>() ? "true" : "false";
  return std::nullopt;
}

// One table of a launch file, read with its file's arguments substituted into its strings.
class Table {
 public:
  Table(const fs::path& file, const toml::table& table, std::string name,
        const std::vector<std::string>& known, const Arguments& args)
      : section_(file, table, std::move(name), known), args_(args), file_(file) {}

  [[noreturn]] void fail(std::string_view key, const std::string& what) const {
    section_.fail(key, what);
  }
  bool has(std::string_view key) const { return section_.has(key); }
  std::string where(std::string_view key) const {
    const toml::node* node = section_.raw().get(key);
    return config::where(file(), node ? node->source() : section_.raw().source());
  }
  const fs::path& file() const { return file_; }

  std::string substituted(std::string_view key, std::string_view text) const {
    Result<std::string> value = substitute(text, args_);
    if (!value) fail(key, value.error());
    return *value;
  }
  std::optional<std::string> text(std::string_view key) const {
    const toml::node* node = section_.raw().get(key);
    if (!node) return std::nullopt;
    if (!node->is_string()) fail(key, fmt::format("must be a string, not {}", type_name(*node)));
    return substituted(key, *node->value<std::string_view>());
  }
  std::string required_text(std::string_view key, std::string_view example) const {
    std::optional<std::string> value = text(key);
    if (!value) fail(key, fmt::format("is missing: add e.g. {} = {}", key, example));
    if (value->empty()) fail(key, fmt::format("is empty: give e.g. {} = {}", key, example));
    return *value;
  }
  // An array of strings (numbers and booleans taken as their text), each substituted; a
  // single string is an array of one.
  std::vector<std::string> texts(std::string_view key) const {
    const toml::node* node = section_.raw().get(key);
    if (!node) return {};
    if (node->is_string()) return {*text(key)};
    const toml::array* array = node->as_array();
    if (!array) fail(key, fmt::format("must be an array of strings, not {}", type_name(*node)));
    std::vector<std::string> values;
    for (const toml::node& element : *array) {
      const std::optional<std::string> word = scalar_text(element);
      if (!word)
        fail(key, fmt::format("must be an array of strings; element {} is {}", values.size() + 1,
                              type_name(element)));
      values.push_back(element.is_string() ? substituted(key, *word) : *word);
    }
    return values;
  }
  // A table of strings (env, remap, an include's args), each value substituted.
  std::vector<std::pair<std::string, std::string>> pairs(std::string_view key) const {
    const toml::node* node = section_.raw().get(key);
    if (!node) return {};
    const toml::table* table = node->as_table();
    if (!table)
      fail(key,
           fmt::format("must be a table such as {{ NAME = \"value\" }}, not {}", type_name(*node)));
    std::vector<std::pair<std::string, std::string>> values;
    for (auto&& [name, value] : *table) {
      const std::optional<std::string> word = scalar_text(value);
      if (!word)
        fail(key, fmt::format("must hold strings; \"{}\" is {}", name.str(), type_name(value)));
      values.emplace_back(std::string(name.str()),
                          value.is_string() ? substituted(key, *word) : *word);
    }
    return values;
  }
  // A number, or a string that is one once substituted ("${delay}").
  double number(std::string_view key, double fallback, double min, double max) const {
    const toml::node* node = section_.raw().get(key);
    if (!node) return fallback;
    double value = 0;
    if (node->is_number()) {
      value = *node->value<double>();
    } else if (node->is_string()) {
      const std::string word = *text(key);
      char* end = nullptr;
      value = std::strtod(word.c_str(), &end);
      if (word.empty() || *end != '\0') fail(key, fmt::format("is \"{}\": give a number", word));
    } else {
      fail(key, fmt::format("must be a number, not {}", type_name(*node)));
    }
    if (!(value >= min && value <= max))
      fail(key, fmt::format("is {}: give {} … {}", value, min, max));
    return value;
  }
  Milliseconds seconds(std::string_view key, Milliseconds fallback, double max_s) const {
    const double s = number(key, fallback.count() / 1000.0, 0, max_s);
    return Milliseconds(std::llround(s * 1000));
  }
  // A boolean, or a string that is "true" or "false" once substituted ("${devices}").
  bool flag(std::string_view key, bool fallback) const {
    const toml::node* node = section_.raw().get(key);
    if (!node) return fallback;
    if (node->is_boolean()) return *node->value<bool>();
    if (!node->is_string())
      fail(key, fmt::format("must be true or false, not {}", type_name(*node)));
    const Result<bool> value = truth_of(*text(key));
    if (!value) fail(key, value.error());
    return *value;
  }
  // Whether `if` and `unless` let the table in.
  bool enabled() const { return flag("if", true) && !flag("unless", false); }

 private:
  config::Section section_;
  const Arguments& args_;
  const fs::path& file_;
};

std::string check_name(const Table& table, std::string_view kind) {
  const std::string name = table.required_text("name", "\"model\"");
  const bool valid = name.size() <= 32 && std::all_of(name.begin(), name.end(), [](char c) {
                       return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
                     });
  if (!valid)
    table.fail("name", fmt::format("is \"{}\": a {} name has 1 to 32 letters, digits, '_' or '-'",
                                   name, kind));
  return name;
}

bool is_executable_file(const fs::path& path) {
  std::error_code error;
  return fs::is_regular_file(path, error) && ::access(path.c_str(), X_OK) == 0;
}

std::vector<fs::path> path_dirs() {
  std::vector<fs::path> dirs;
  const char* path = std::getenv("PATH");
  std::string_view rest = path ? path : "/usr/bin:/bin";
  while (!rest.empty()) {
    const std::size_t colon = rest.find(':');
    if (const std::string_view dir = rest.substr(0, colon); !dir.empty()) dirs.emplace_back(dir);
    rest = colon == std::string_view::npos ? std::string_view{} : rest.substr(colon + 1);
  }
  return dirs;
}

fs::path find_program(const Table& table, const std::string& executable, const fs::path& cwd,
                      const std::vector<fs::path>& bin_dirs) {
  if (executable.find('/') != std::string::npos) {
    const fs::path path =
        fs::path(executable).is_absolute() ? fs::path(executable) : cwd / executable;
    if (!is_executable_file(path))
      table.fail(
          "executable",
          fmt::format("is \"{}\", which is not an executable file{}", executable,
                      fs::path(executable).is_absolute() ? std::string()
                                                         : fmt::format(" in {}", cwd.string())));
    return path;
  }
  std::vector<fs::path> dirs = bin_dirs;
  for (fs::path& dir : path_dirs()) dirs.push_back(std::move(dir));
  for (const fs::path& dir : dirs)
    if (is_executable_file(dir / executable)) return dir / executable;
  std::vector<std::string> searched;
  for (const fs::path& dir : bin_dirs) searched.push_back(dir.string());
  table.fail("executable",
             fmt::format("is \"{}\", which is in neither {} nor PATH: build it, "
                         "install it, or give its path",
                         executable,
                         searched.empty() ? std::string("bin/")
                                          : fmt::format("{}", fmt::join(searched, ", "))));
}

void newest_time(const fs::path& path, fs::file_time_type& newest) {
  std::error_code error;
  if (fs::is_directory(path, error)) {
    for (const auto& entry : fs::recursive_directory_iterator(path, error))
      if (entry.is_regular_file(error)) newest = std::max(newest, entry.last_write_time(error));
  } else {
    newest = std::max(newest, fs::last_write_time(path, error));
  }
}

// What one file contributes, and what the loader must check once every file is read.
struct Loaded {
  std::vector<Process> tasks;
  std::vector<Process> processes;
  std::set<std::string> disabled;                  // processes left out by `if` / `unless`
  std::map<std::string, std::string> after_where;  // process name → where its `after` is
};

class Loader {
 public:
  Loader(const Arguments& given, const LoadOptions& options) : given_(given), options_(options) {}

  Station load(const fs::path& file) {
    station_.file = file;
    station_.run_dir = options_.run_dir.empty() ? default_run_dir(file) : options_.run_dir;
    Loaded loaded;
    load_file(file, given_, /*top=*/true, loaded);
    for (const auto& [name, value] : given_)
      if (!declared_.contains(name))
        throw LaunchError(fmt::format(
            "{}: argument '{}' is given but no [args] declares it (declared: {}): check its "
            "spelling",
            file.string(), name,
            declared_.empty() ? "none" : fmt::format("{}", fmt::join(declared_, ", "))));
    check_after(loaded);
    station_.tasks = std::move(loaded.tasks);
    station_.processes = std::move(loaded.processes);
    if (station_.processes.size() > 16)
      throw LaunchError(fmt::format("{}: {} processes: a station has at most 16 (ProcessStatus)",
                                    file.string(), station_.processes.size()));
    return std::move(station_);
  }

 private:
  static fs::path default_run_dir(const fs::path& file) {
    const std::time_t now = std::time(nullptr);
    std::tm local{};
    ::localtime_r(&now, &local);
    char stamp[32];
    std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &local);
    return fs::path("runs") / fmt::format("{}-{}-{}", file.stem().string(), stamp, ::getpid());
  }

  // The file's arguments: its [args] defaults, overridden by what the includer (or the command
  // line) gives, with the built-in ones.
  Arguments arguments_of(const fs::path& file, const toml::table& root, const Arguments& given) {
    Arguments args{{"file_dir", fs::absolute(file).parent_path().lexically_normal().string()},
                   {"run_dir", station_.run_dir.string()}};
    const toml::node* node = root.get("args");
    if (!node) return args;
    const toml::table* table = node->as_table();
    if (!table)
      throw LaunchError(fmt::format("{}: key \"args\" must be a table ([args]), not {}",
                                    config::where(file, node->source()), type_name(*node)));
    std::vector<std::pair<std::string, const toml::node*>> defaults;
    for (auto&& [key, value] : *table) {
      const std::string name(key.str());
      const std::string at = config::where(file, key.source());
      if (std::find(kBuiltIns.begin(), kBuiltIns.end(), name) != kBuiltIns.end())
        throw LaunchError(
            fmt::format("{}: [args] key \"{}\" is built in: choose another name", at, name));
      declared_.insert(name);
      if (const auto found = given.find(name); found != given.end()) {
        args[name] = found->second;
        continue;
      }
      const toml::node* fallback = &value;
      if (const toml::table* described = value.as_table()) {
        config::Section(file, *described, "args." + name, {"default", "doc"});
        fallback = described->get("default");
        if (!fallback)
          throw LaunchError(
              fmt::format("{}: [args] key \"{}\" has no default and was not given: "
                          "give {}=VALUE",
                          at, name, name));
      }
      if (!scalar_text(*fallback))
        throw LaunchError(
            fmt::format("{}: [args] key \"{}\" must be a string, number, boolean "
                        "or {{ default = ..., doc = \"...\" }}, not {}",
                        at, name, type_name(*fallback)));
      defaults.emplace_back(name, fallback);
    }
    // Defaults may use other arguments ("${out}/patient-b.vdb"): resolved in passes.
    while (!defaults.empty()) {
      std::vector<std::pair<std::string, const toml::node*>> waiting;
      std::string last_problem;
      for (const auto& [name, value] : defaults) {
        const std::string text = *scalar_text(*value);
        Result<std::string> resolved =
            value->is_string() ? substitute(text, args) : Result<std::string>(text);
        if (resolved) {
          args[name] = *resolved;
        } else {
          waiting.emplace_back(name, value);
          last_problem = fmt::format("{}: [args] key \"{}\" {}",
                                     config::where(file, value->source()), name, resolved.error());
        }
      }
      if (waiting.size() == defaults.size()) throw LaunchError(last_problem);
      defaults = std::move(waiting);
    }
    return args;
  }

  void read_station(const fs::path& file, const toml::table& root, const Arguments& args) {
    station_.name = file.stem().string();
    station_.domain = options_.domain;
    const toml::node* node = root.get("station");
    if (!node) return;
    if (!node->is_table())
      throw LaunchError(fmt::format("{}: key \"station\" must be a table ([station]), not {}",
                                    config::where(file, node->source()), type_name(*node)));
    const Table station(file, *node->as_table(), "station", kStationKeys, args);
    if (station.has("name")) station_.name = check_name(station, "station");
    if (const auto domain = station.text("domain"); domain && station_.domain.empty()) {
      if (const std::string problem = bus::domain_error(*domain); !problem.empty())
        station.fail("domain", fmt::format("is \"{}\": {}", *domain, problem));
      station_.domain = *domain;
    }
  }

  // The tables of an array of tables `key`, or a located error.
  static std::vector<const toml::table*> tables_of(const fs::path& file, const toml::table& root,
                                                   std::string_view key) {
    const toml::node* node = root.get(key);
    if (!node) return {};
    const toml::array* array = node->as_array();
    std::vector<const toml::table*> tables;
    if (array)
      for (const toml::node& element : *array)
        if (const toml::table* table = element.as_table()) tables.push_back(table);
    if (!array || tables.size() != array->size())
      throw LaunchError(fmt::format("{}: key \"{}\" must be tables ([[{}]]), not {}",
                                    config::where(file, node->source()), key, key,
                                    type_name(*node)));
    return tables;
  }

  void load_file(const fs::path& file, const Arguments& given, bool top, Loaded& into) {
    const fs::path canonical = fs::weakly_canonical(file);
    if (std::find(open_files_.begin(), open_files_.end(), canonical) != open_files_.end()) {
      std::vector<std::string> chain;
      for (const fs::path& open : open_files_) chain.push_back(open.filename().string());
      throw LaunchError(fmt::format("{}: includes itself (through {}): remove the cycle",
                                    file.string(), fmt::join(chain, " → ")));
    }
    open_files_.push_back(canonical);
    const toml::table root = config::read_file(file, "give a launch file (docs/launch.md)");
    config::Section(file, root, "launch file", kFileKeys);
    const Arguments args = arguments_of(file, root, given);
    if (top) {
      read_station(file, root, args);
      station_.args = args;
    }
    Loaded own;
    for (const toml::table* table : tables_of(file, root, "include")) {
      const Table include(file, *table, "include", kIncludeKeys, args);
      const std::string name = include.required_text("file", "\"demo.toml\"");
      const fs::path path =
          fs::path(name).is_absolute() ? fs::path(name) : file.parent_path() / name;
      if (!include.enabled()) continue;
      std::error_code error;
      if (!fs::is_regular_file(path, error))
        include.fail("file", fmt::format("is \"{}\": no such file {}", name, path.string()));
      Arguments passed = args;  // the includer's values for the arguments both declare
      for (const std::string& builtin : kBuiltIns) passed.erase(builtin);
      for (auto& [key, value] : include.pairs("args")) passed[key] = value;
      for (const auto& [key, value] : given_) passed[key] = value;  // the command line's, above all
      load_file(path, passed, false, own);
    }
    // From here on, a name met again in `own` is this file's twice; before, an include's.
    const std::size_t own_tasks = own.tasks.size(), own_processes = own.processes.size();
    for (const toml::table* table : tables_of(file, root, "task"))
      read_task(file, *table, args, own, own_tasks);
    for (const toml::table* table : tables_of(file, root, "process"))
      read_process(file, *table, args, own, own_processes);
    merge(own, into);
    open_files_.pop_back();
  }

  // What a file and its includes hold, into what its includer holds.
  static void merge(Loaded& from, Loaded& into) {
    for (Process& task : from.tasks) into.tasks.push_back(std::move(task));
    for (Process& process : from.processes) into.processes.push_back(std::move(process));
    into.disabled.insert(from.disabled.begin(), from.disabled.end());
    into.after_where.merge(from.after_where);
  }

  // A table of this file whose name an included file also has replaces that one in place.
  static void add(std::vector<Process>& list, Process process, std::size_t own_from,
                  const Table& table) {
    for (std::size_t i = 0; i < list.size(); ++i) {
      if (list[i].name != process.name) continue;
      if (i >= own_from)
        table.fail("name", fmt::format("is \"{}\", which {} also names: give each its own name",
                                       process.name, list[i].origin));
      list[i] = std::move(process);
      return;
    }
    list.push_back(std::move(process));
  }

  void read_common(const Table& table, Process& process) {
    process.origin = table.where("name");
    process.executable = table.required_text("executable", "\"tidal-model\"");
    process.args = table.texts("args");
    for (auto& [key, value] : table.pairs("env")) process.env[key] = value;
    process.cwd = fs::current_path();
    if (const auto cwd = table.text("cwd")) {
      process.cwd = fs::path(*cwd).is_absolute() ? fs::path(*cwd) : fs::current_path() / *cwd;
      std::error_code error;
      if (!fs::is_directory(process.cwd, error))
        table.fail("cwd", fmt::format("is \"{}\", which is not a folder", *cwd));
    }
    process.program = find_program(table, process.executable, process.cwd, options_.bin_dirs);
  }

  void read_task(const fs::path& file, const toml::table& raw, const Arguments& args, Loaded& into,
                 std::size_t own_from) {
    const Table table(file, raw, "task", kTaskKeys, args);
    Process task;
    task.name = check_name(table, "task");
    if (!table.enabled()) return;
    read_common(table, task);
    task.ready = ReadyWhen::Exited;
    for (const std::string& path : table.texts("creates")) task.creates.emplace_back(path);
    for (const std::string& path : table.texts("inputs")) task.inputs.emplace_back(path);
    if (task.creates.empty() && table.has("inputs"))
      table.fail("inputs", "has no use without creates: add creates = [\"what it makes\"]");
    add(into.tasks, std::move(task), own_from, table);
  }

  void read_ready(const Table& table, Process& process) {
    const std::string ready = table.text("ready").value_or("first-sample");
    if (ready == "first-sample") {
      process.ready = ReadyWhen::FirstSample;
    } else if (ready == "started") {
      process.ready = ReadyWhen::Started;
    } else if (ready == "exited 0") {
      process.ready = ReadyWhen::Exited;
    } else if (ready.starts_with("output:") && ready.size() > 7) {
      process.ready = ReadyWhen::Output;
      process.ready_text = ready.substr(7);
    } else if (ready.starts_with("/")) {
      if (const std::string problem = bus::topic_error(ready); !problem.empty())
        table.fail("ready", fmt::format("is \"{}\": {}", ready, problem));
      process.ready = ReadyWhen::Topic;
      process.ready_topic = ready;
    } else {
      table.fail("ready", fmt::format("is \"{}\": give \"first-sample\", a topic such as "
                                      "\"/model/field\", \"started\", \"exited 0\" or "
                                      "\"output:TEXT\"",
                                      ready));
    }
  }

  void read_respawn(const Table& table, Process& process) {
    const std::string when = table.text("respawn").value_or("never");
    if (when == "never") {
      process.respawn.when = Respawn::Never;
    } else if (when == "on-failure") {
      process.respawn.when = Respawn::OnFailure;
    } else if (when == "always") {
      process.respawn.when = Respawn::Always;
    } else {
      table.fail("respawn",
                 fmt::format("is \"{}\": give \"never\", \"on-failure\" or \"always\"", when));
    }
    RespawnPolicy& policy = process.respawn;
    policy.delay = table.seconds("respawn_delay_s", policy.delay, 3600);
    policy.max_delay =
        table.seconds("respawn_max_delay_s", std::max(policy.max_delay, policy.delay), 3600);
    if (policy.max_delay < policy.delay)
      table.fail("respawn_max_delay_s", "is below respawn_delay_s: give at least as much");
    policy.stable_after = table.seconds("respawn_reset_s", policy.stable_after, 86400);
    policy.max_restarts = int(table.number("max_restarts", policy.max_restarts, 0, 1e6));
    if (policy.max_restarts != table.number("max_restarts", policy.max_restarts, 0, 1e6))
      table.fail("max_restarts", "must be a whole number");
  }

  void read_process(const fs::path& file, const toml::table& raw, const Arguments& args,
                    Loaded& into, std::size_t own_from) {
    const Table table(file, raw, "process", kProcessKeys, args);
    Process process;
    process.name = check_name(table, "process");
    if (!table.enabled()) {
      into.disabled.insert(process.name);
      return;
    }
    read_common(table, process);
    process.after = table.texts("after");
    into.after_where[process.name] = table.where("after");
    read_ready(table, process);
    process.required = table.flag("required", false);
    read_respawn(table, process);
    process.sigint_timeout = table.seconds("sigint_timeout_s", process.sigint_timeout, 3600);
    process.sigterm_timeout = table.seconds("sigterm_timeout_s", process.sigterm_timeout, 3600);
    for (auto& [from, to] : table.pairs("remap")) {
      for (const std::string* name : {&from, &to})
        if (const std::string problem = bus::topic_error(*name); !problem.empty())
          table.fail("remap", fmt::format("names \"{}\": {}", *name, problem));
      process.remaps.emplace_back(from, to);
    }
    if (const auto name_space = table.text("namespace")) {
      if (const std::string problem = bus::topic_error(*name_space); !problem.empty())
        table.fail("namespace",
                   fmt::format("is \"{}\": {}; give e.g. \"/trainee2\"", *name_space, problem));
      process.name_space = *name_space;
    }
    add(into.processes, std::move(process), own_from, table);
  }

  // Unknown names and cycles in `after`; names of processes left out by `if` are dropped.
  void check_after(Loaded& loaded) {
    std::map<std::string, std::size_t> index;
    for (std::size_t i = 0; i < loaded.processes.size(); ++i) index[loaded.processes[i].name] = i;
    std::vector<std::string> names;
    for (const auto& [name, i] : index) names.push_back(name);
    for (Process& process : loaded.processes) {
      std::vector<std::string> kept;
      for (const std::string& name : process.after) {
        if (index.contains(name)) {
          if (name == process.name)
            throw LaunchError(fmt::format("{}: [process] \"{}\" key \"after\" names itself",
                                          loaded.after_where[process.name], name));
          kept.push_back(name);
        } else if (!loaded.disabled.contains(name)) {
          throw LaunchError(fmt::format(
              "{}: [process] \"{}\" key \"after\" names \"{}\", which is no process "
              "(processes: {})",
              loaded.after_where[process.name], process.name, name, fmt::join(names, ", ")));
        }
      }
      process.after = std::move(kept);
    }
    // Depth-first: a process met again while its own `after` are being visited closes a cycle.
    std::vector<int> state(loaded.processes.size(), 0);  // 0 new, 1 visiting, 2 done
    std::vector<std::string> path;
    std::function<void(std::size_t)> visit = [&](std::size_t i) {
      const Process& process = loaded.processes[i];
      state[i] = 1;
      path.push_back(process.name);
      for (const std::string& name : process.after) {
        const std::size_t j = index[name];
        if (state[j] == 1) {
          path.push_back(name);
          const auto first = std::find(path.begin(), path.end(), name);
          throw LaunchError(fmt::format(
              "{}: [process] key \"after\" makes a cycle: {} (each waits for the next): "
              "remove one of them",
              loaded.after_where[process.name],
              fmt::join(std::vector<std::string>(first, path.end()), " → ")));
        }
        if (state[j] == 0) visit(j);
      }
      path.pop_back();
      state[i] = 2;
    };
    for (std::size_t i = 0; i < loaded.processes.size(); ++i)
      if (state[i] == 0) visit(i);
  }

  const Arguments& given_;
  const LoadOptions& options_;
  Station station_;
  std::set<std::string> declared_;
  std::vector<fs::path> open_files_;
};

}  // namespace

Station load_station(const fs::path& file, const Arguments& given, const LoadOptions& options) {
  return Loader(given, options).load(file);
}

std::pair<std::string, std::string> parse_argument(std::string_view text) {
  const std::size_t equals = text.find('=');
  if (equals == std::string_view::npos || equals == 0)
    throw LaunchError(fmt::format("argument '{}': give NAME=VALUE, e.g. size=64", text));
  return {std::string(text.substr(0, equals)), std::string(text.substr(equals + 1))};
}

bool up_to_date(const Process& task) {
  if (task.creates.empty()) return false;
  std::error_code error;
  auto oldest_made = fs::file_time_type::max();
  for (const fs::path& made : task.creates) {
    if (!fs::exists(made, error)) return false;
    auto newest = fs::file_time_type::min();
    newest_time(made, newest);
    oldest_made = std::min(oldest_made, newest);
  }
  auto newest_input = fs::file_time_type::min();
  for (const fs::path& input : task.inputs) {
    if (!fs::exists(input, error)) return false;  // it will be made, or the task says why not
    newest_time(input, newest_input);
  }
  return newest_input <= oldest_made;
}

std::vector<std::size_t> start_order(const Station& station) {
  std::vector<std::size_t> order;
  std::vector<bool> placed(station.processes.size(), false);
  while (order.size() < station.processes.size()) {
    const std::size_t before = order.size();
    for (std::size_t i = 0; i < station.processes.size(); ++i) {
      if (placed[i]) continue;
      const bool ready =
          std::all_of(station.processes[i].after.begin(), station.processes[i].after.end(),
                      [&](const std::string& name) {
                        for (std::size_t j = 0; j < station.processes.size(); ++j)
                          if (station.processes[j].name == name) return bool(placed[j]);
                        return true;
                      });
      if (ready) {
        placed[i] = true;
        order.push_back(i);
      }
    }
    if (order.size() == before) break;  // a cycle: load_station refuses those
  }
  return order;
}

namespace {

toml::array array_of(const std::vector<std::string>& words) {
  toml::array array;
  for (const std::string& word : words) array.push_back(word);
  return array;
}

double seconds_of(Milliseconds duration) {
  return duration.count() / 1000.0;
}

std::string ready_name(const Process& process) {
  switch (process.ready) {
    case ReadyWhen::FirstSample:
      return "first-sample";
    case ReadyWhen::Topic:
      return process.ready_topic;
    case ReadyWhen::Started:
      return "started";
    case ReadyWhen::Exited:
      return "exited 0";
    case ReadyWhen::Output:
      return "output:" + process.ready_text;
  }
  return "";
}

std::string_view respawn_name(Respawn respawn) {
  return respawn == Respawn::Never ? "never" : respawn == Respawn::Always ? "always" : "on-failure";
}

toml::table table_of(const Process& process, bool task) {
  toml::table table{{"name", process.name},
                    {"executable", process.program.string()},
                    {"args", array_of(process.args)},
                    {"cwd", process.cwd.string()}};
  toml::table env;
  for (const auto& [key, value] : process.env) env.insert(key, value);
  if (!env.empty()) table.insert("env", std::move(env));
  if (task) {
    std::vector<std::string> creates, inputs;
    for (const fs::path& path : process.creates) creates.push_back(path.string());
    for (const fs::path& path : process.inputs) inputs.push_back(path.string());
    if (!creates.empty()) table.insert("creates", array_of(creates));
    if (!inputs.empty()) table.insert("inputs", array_of(inputs));
    return table;
  }
  table.insert("after", array_of(process.after));
  table.insert("ready", ready_name(process));
  table.insert("required", process.required);
  table.insert("respawn", respawn_name(process.respawn.when));
  if (process.respawn.when != Respawn::Never) {
    table.insert("respawn_delay_s", seconds_of(process.respawn.delay));
    table.insert("respawn_max_delay_s", seconds_of(process.respawn.max_delay));
    table.insert("respawn_reset_s", seconds_of(process.respawn.stable_after));
    table.insert("max_restarts", process.respawn.max_restarts);
  }
  table.insert("sigint_timeout_s", seconds_of(process.sigint_timeout));
  table.insert("sigterm_timeout_s", seconds_of(process.sigterm_timeout));
  toml::table remap;
  for (const auto& [from, to] : process.remaps) remap.insert(from, to);
  if (!remap.empty()) table.insert("remap", std::move(remap));
  if (!process.name_space.empty()) table.insert("namespace", process.name_space);
  return table;
}

}  // namespace

std::string describe(const Station& station) {
  std::string out =
      fmt::format("# station \"{}\" from {}, resolved: domain {}, run folder {}\n", station.name,
                  station.file.string(), station.domain.empty() ? "(TIDAL_DOMAIN)" : station.domain,
                  station.run_dir.string());
  toml::table args;
  for (const auto& [name, value] : station.args)
    if (std::find(kBuiltIns.begin(), kBuiltIns.end(), name) == kBuiltIns.end())
      args.insert(name, value);
  toml::table about{{"name", station.name}};
  if (!station.domain.empty()) about.insert("domain", station.domain);
  toml::table top{{"args", std::move(args)}, {"station", std::move(about)}};
  toml::array tasks, processes;
  for (const Process& task : station.tasks) {
    toml::table table = table_of(task, true);
    table.insert("up_to_date", up_to_date(task));
    tasks.push_back(std::move(table));
  }
  for (std::size_t i : start_order(station))
    processes.push_back(table_of(station.processes[i], false));
  if (!tasks.empty()) top.insert("task", std::move(tasks));
  if (!processes.empty()) top.insert("process", std::move(processes));
  std::ostringstream text;
  text << toml::toml_formatter(top, toml::toml_formatter::default_flags |
                                        toml::format_flags::relaxed_float_precision)
       << "\n";
  return out + text.str();
}

}  // namespace tidal::launch
