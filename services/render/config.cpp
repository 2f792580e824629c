#include "services/render/config.hpp"

#include <fmt/format.h>

#include <string>
#include <vector>

#include "motion/phantom.hpp"

namespace tidal::services::render {

TransferFunction read_look(const std::filesystem::path& file, TransferFunction look) {
  const toml::table root = config::read_file(
      file, "give a look file of [label.NAME] tables (docs/rendering.md \"Looks\")");
  const config::Section top(file, root, "", {"label"});
  const toml::table* labels = top.table("label");
  if (labels == nullptr) return look;
  std::vector<std::string> names;
  for (const motion::TissueName& tissue : motion::tissue_names()) names.emplace_back(tissue.name);
  const config::Section all(file, *labels, "label", names);
  for (const std::string& name : names) {
    const toml::table* table = all.table(name);
    if (table == nullptr) continue;
    const config::Section label(file, *table, "label." + name, {"colour", "opacity_mm"});
    LabelStyle style = look.at(*label_named(name));
    if (label.has("colour")) {
      const std::vector<double> colour = label.numbers("colour", 3, 0, 1, "[0.7, 0.3, 0.2]");
      style.colour = glm::vec3(float(colour[0]), float(colour[1]), float(colour[2]));
    }
    style.opacity_mm = float(label.number("opacity_mm", style.opacity_mm, 0, 1));
    look.set(name, style);
  }
  return look;
}

}  // namespace tidal::services::render
