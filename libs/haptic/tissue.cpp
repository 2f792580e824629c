#include "haptic/tissue.hpp"

namespace tidal::haptic {

// Sources (docs/haptics.md has the table with its notes). Values marked "est." are estimates
// of the order the source reports, not fitted numbers: tune them on the station.
// - skin and subcutis (body): puncture 1.5–3 N in vivo, porcine (Maurin et al. 2004, "In vivo
//   study of forces during needle insertions", MRCAS); stiffness and friction est.
// - liver capsule and parenchyma: stiffness before puncture, constant cutting force and
//   modified-Karnopp shaft friction of bovine liver (Okamura, Simone & O'Leary 2004; Simone
//   2002, MSc thesis, JHU), in vivo porcine capsule puncture ≈ 1 N (Maurin 2004); est.
// - tumour: stiffer than parenchyma (est., a factor 2 as in Mastmeyer et al. 2017's
//   per-label haptic transfer functions, Sci Rep 7:671).
// - bone: a wall no hand pushes through (puncture far above any device's limit).
TissueTable default_tissues() {
  constexpr TissueParameters body{.stiffness_n_mm = 0.6,
                                  .puncture_force_n = 2.0,
                                  .cutting_force_n = 0.3,
                                  .friction_n_mm = 0.008,
                                  .damping_n_s_mm = 0.002};
  constexpr TissueParameters liver{.stiffness_n_mm = 0.25,
                                   .puncture_force_n = 1.0,
                                   .cutting_force_n = 0.25,
                                   .friction_n_mm = 0.015,
                                   .damping_n_s_mm = 0.001};
  constexpr TissueParameters organ{.stiffness_n_mm = 0.25,
                                   .puncture_force_n = 0.8,
                                   .cutting_force_n = 0.2,
                                   .friction_n_mm = 0.012,
                                   .damping_n_s_mm = 0.001};
  constexpr TissueParameters tumour{.stiffness_n_mm = 0.5,
                                    .puncture_force_n = 1.5,
                                    .cutting_force_n = 0.5,
                                    .friction_n_mm = 0.02,
                                    .damping_n_s_mm = 0.002};
  constexpr TissueParameters lung{.stiffness_n_mm = 0.1,
                                  .puncture_force_n = 0.5,
                                  .cutting_force_n = 0.05,
                                  .friction_n_mm = 0.002,
                                  .damping_n_s_mm = 0.0005};
  constexpr TissueParameters bone{.stiffness_n_mm = 5.0,
                                  .puncture_force_n = 1000,
                                  .cutting_force_n = 0,
                                  .friction_n_mm = 0.02,
                                  .damping_n_s_mm = 0.005};
  using motion::Tissue;
  TissueTable table(body);
  table.set(Tissue::background, TissueParameters{});
  table.set(Tissue::body, body);
  table.set(Tissue::lung_left, lung);
  table.set(Tissue::lung_right, lung);
  table.set(Tissue::liver, liver);
  table.set(Tissue::tumour, tumour);
  for (Tissue t : {Tissue::ribs, Tissue::spine, Tissue::sternum}) table.set(t, bone);
  for (Tissue t : {Tissue::heart, Tissue::kidney_left, Tissue::kidney_right, Tissue::spleen,
                   Tissue::stomach, Tissue::aorta})
    table.set(t, organ);
  return table;
}

std::optional<std::int32_t> label_of(std::string_view name) {
  for (const motion::TissueName& tissue : motion::tissue_names())
    if (tissue.name == name) return std::int32_t(tissue.tissue);
  return std::nullopt;
}

}  // namespace tidal::haptic
