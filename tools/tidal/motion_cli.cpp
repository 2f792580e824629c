#include "motion_cli.hpp"

#include <unistd.h>
#include <cstdio>

#include "motion/phantom.hpp"

namespace tidal::cli {

Progress::Progress(std::string task, std::size_t steps)
    : task_(std::move(task)), steps_(steps), terminal_(::isatty(STDERR_FILENO) == 1) {}

Progress::~Progress() {
  if (drawn_) std::fputc('\n', stderr);
}

void Progress::advance(std::size_t done, const std::string& what) {
  if (!terminal_) return;
  constexpr std::size_t kWidth = 30;
  const std::size_t filled = steps_ == 0 ? kWidth : std::min(kWidth, kWidth * done / steps_);
  fmt::print(stderr, "\r{} [{}{}] {}/{} {:<24}", task_, std::string(filled, '#'),
             std::string(kWidth - filled, '.'), done, steps_, what);
  std::fflush(stderr);
  drawn_ = true;
}

std::filesystem::path picture_beside(const std::filesystem::path& output) {
  std::filesystem::path picture = output;
  if (picture.extension() == ".gz") picture.replace_extension();
  return picture.replace_extension(".png");
}

void write_picture(const std::filesystem::path& output, const volume::Figure& figure) {
  const std::filesystem::path path = picture_beside(output);
  volume::write_png(path, volume::draw(figure));
  fmt::print(stderr, "picture: {}\n", path.string());
}

volume::LabelNames tissue_label_names() {
  volume::LabelNames names;
  for (const auto& [tissue, name] : motion::tissue_names())
    names.emplace_back(static_cast<std::int32_t>(tissue), std::string(name));
  return names;
}

volume::Panel labels_panel(const volume::Labels& labels, std::string label) {
  volume::Panel panel = volume::labelled_panel(volume::Image(labels.geometry, -1000.0f), labels,
                                               tissue_label_names(), std::move(label));
  panel.key.map = volume::ColourKey::Map::none;  // the black under the labels means nothing
  return panel;
}

}  // namespace tidal::cli
