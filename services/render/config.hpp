// tidal-render's look file (TOML, docs/rendering.md "Looks"): colours and opacities of the
// labels by their names in labels.json, over a table (the default one):
//
//   [label.liver]
//   colour = [0.7, 0.3, 0.2]   # linear 0..1
//   opacity_mm = 0.06          # opacity gathered per mm; 0: invisible
//   [label.body]
//   opacity_mm = 0             # a key left out keeps the table's value
//
//   const TransferFunction look = read_look("look.toml", default_transfer());
//
// Throws config::ConfigError naming the file, line and column, the table and key, and what to
// write; nothing else is read or changed (the CT window stays).
#pragma once

#include <filesystem>

#include "config/toml_section.hpp"
#include "services/render/transfer.hpp"

namespace tidal::services::render {

TransferFunction read_look(const std::filesystem::path& file, TransferFunction look);

}  // namespace tidal::services::render
