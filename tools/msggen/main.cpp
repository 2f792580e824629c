// tidal-msggen: reads .msg files and writes the C++ message types, descriptors and schemas.
// Run by CMake (tidal_add_messages); errors are printed gcc style and fail the build.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include "emit.hpp"
#include "parse.hpp"

namespace fs = std::filesystem;
using namespace tidal::msggen;

namespace {

std::optional<std::string> read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Rewrites a file only when its content changes, so unchanged headers keep their time stamps
// and what includes them is not rebuilt.
bool write_if_changed(const fs::path& path, const std::string& content) {
  if (read_file(path) == content) return true;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << content;
  return static_cast<bool>(out.flush());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Generates C++ message types from ROS 2 .msg files."};
  std::vector<std::string> inputs;
  std::string out_dir;
  std::string stamp;
  Options options;
  app.add_option("msg_files", inputs, ".msg files; each file's stem is its type name")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--out", out_dir, "folder for the headers, all.hpp and descriptors.cpp")
      ->required();
  app.add_option("--package", options.package, "ROS 2 package of the messages")
      ->capture_default_str();
  app.add_option("--namespace", options.cpp_namespace, "C++ namespace: tidal::msg or inside it")
      ->capture_default_str();
  app.add_option("--include-prefix", options.include_prefix,
                 "folder name the generated headers are included under")
      ->capture_default_str();
  app.add_option("--stamp", stamp, "file to touch after a successful run (for the build)");
  CLI11_PARSE(app, argc, argv);

  std::sort(inputs.begin(), inputs.end());
  std::vector<MessageSpec> messages;
  std::vector<Diagnostic> errors;
  for (const auto& input : inputs) {
    const auto text = read_file(input);
    if (!text) {
      std::cerr << fmt::format("{}: error: cannot read the file\n", input);
      return 1;
    }
    messages.push_back(parse_message(fs::path(input).stem().string(), input, *text, errors));
  }
  if (errors.empty()) check_package(messages, options.package, errors);
  if (!errors.empty()) {
    for (const auto& error : errors) std::cerr << error.str() << '\n';
    std::cerr << fmt::format("tidal-msggen: {} error{} in the message definitions\n", errors.size(),
                             errors.size() == 1 ? "" : "s");
    return 1;
  }

  std::error_code ec;
  fs::create_directories(out_dir, ec);
  std::set<std::string> written;
  for (const auto& file : generate(messages, options)) {
    if (!write_if_changed(fs::path(out_dir) / file.name, file.content)) {
      std::cerr << fmt::format("{}/{}: error: cannot write the file\n", out_dir, file.name);
      return 1;
    }
    written.insert(file.name);
  }
  // A removed .msg must not leave its header behind to be included by mistake.
  for (const auto& entry : fs::directory_iterator(out_dir, ec)) {
    const auto extension = entry.path().extension();
    if (entry.is_regular_file() && (extension == ".hpp" || extension == ".cpp") &&
        !written.contains(entry.path().filename().string()))
      fs::remove(entry.path(), ec);
  }
  if (!stamp.empty()) std::ofstream(stamp, std::ios::trunc) << "ok\n";
  return 0;
}
