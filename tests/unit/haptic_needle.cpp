// The needle's force model (libs/haptic/needle.hpp) on a layered world whose forces are known
// by hand: air, then 30 mm of body, then liver, along +y; u = 0 or a uniform shift.
#include "haptic/needle.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace tidal::haptic {
namespace {

using motion::Tissue;

constexpr double kDt = 0.001;

std::int32_t layered_label(const glm::dvec3& reference) {
  if (reference.y < 0) return 0;
  return reference.y < 30 ? std::int32_t(Tissue::body) : std::int32_t(Tissue::liver);
}

// A uniform shift of the whole anatomy on a 2³ grid (trilinear: the same everywhere).
struct UniformField {
  std::vector<float> values = std::vector<float>(24, 0.0f);
  volume::DisplacementView view() const {
    volume::Geometry g;
    g.size = {2, 2, 2};
    return {g, values.data()};
  }
  void set(const glm::dvec3& u) {
    for (int v = 0; v < 8; ++v)
      for (int c = 0; c < 3; ++c) values[std::size_t(3 * v + c)] = float(u[c]);
  }
  glm::dvec3 u() const { return {values[0], values[1], values[2]}; }
};

struct Hand {
  NeedleModel needle;
  UniformField field;
  explicit Hand(NeedleSettings settings = {.ramp_s = 0}) : needle(default_tissues(), settings) {}
  NeedleOutput at(double y_mm, bool device_ok = true) {
    const volume::DisplacementView view = field.view();
    const glm::dvec3 tip(0, y_mm, 0);
    const glm::dvec3 reference = volume::displaced(view, tip);
    return needle.step({tip, reference, layered_label(reference), &view, kDt, device_ok});
  }
  // Moves the tip from `from` to `to` at `speed` mm/s, one step per ms.
  std::vector<NeedleOutput> move(double from, double to, double speed_mm_s) {
    std::vector<NeedleOutput> out;
    const double step = (to > from ? 1 : -1) * speed_mm_s * kDt;
    const int n = int(std::abs(to - from) / (speed_mm_s * kDt));
    for (int i = 0; i <= n; ++i) out.push_back(at(from + step * i));
    return out;
  }
};

TEST(Needle, ForceRisesAtEachSurfaceAndDropsWhenItGives) {
  Hand run;
  const std::vector<NeedleOutput> path = run.move(-5, 60, 10);  // y = -5 + 0.01·i mm
  const TissueTable tissues = default_tissues();
  const TissueParameters skin = tissues.at(1), liver = tissues.at(4);
  const auto y_of = [](std::size_t i) { return -5 + 0.01 * double(i); };
  // In the air: nothing.
  for (std::size_t i = 0; y_of(i) < -0.01; ++i) EXPECT_EQ(path[i].axial_force_n, 0.0) << i;
  // Pressing the skin: k·indentation until it reaches the puncture force, then a drop.
  double peak = 0;
  std::size_t skin_puncture = 0;
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (path[i].phase == NeedlePhase::touching && y_of(i) < 29) {
      EXPECT_NEAR(-path[i].axial_force_n, skin.stiffness_n_mm * y_of(i), 0.05) << y_of(i);
      peak = std::max(peak, -path[i].axial_force_n);
    }
    if (path[i].phase == NeedlePhase::punctured && skin_puncture == 0) skin_puncture = i;
  }
  EXPECT_NEAR(peak, skin.puncture_force_n, 0.05);
  ASSERT_GT(skin_puncture, 0u);
  EXPECT_NEAR(y_of(skin_puncture), skin.puncture_force_n / skin.stiffness_n_mm, 0.02);
  // After the puncture: cutting + friction over the inserted length + damping, well below.
  const std::size_t after = skin_puncture + 100;  // 1 mm on
  const double expected_after =
      skin.cutting_force_n + skin.friction_n_mm * y_of(after) + skin.damping_n_s_mm * 10;
  EXPECT_NEAR(-path[after].axial_force_n, expected_after, 0.02);
  EXPECT_LT(-path[after].axial_force_n, 0.5 * peak);
  // The liver capsule at 30 mm: a second rise by the liver's stiffness, its puncture, a drop.
  double capsule_peak = 0;
  std::size_t capsule_puncture = 0;
  for (std::size_t i = std::size_t((30 + 5) / 0.01) + 1; i < path.size(); ++i) {
    if (path[i].phase == NeedlePhase::touching)
      capsule_peak = std::max(capsule_peak, -path[i].axial_force_n);
    if (path[i].phase == NeedlePhase::punctured && capsule_puncture == 0) capsule_puncture = i;
  }
  const double shaft_friction = skin.friction_n_mm * 30;  // the body layer, 30 mm of it
  EXPECT_NEAR(
      capsule_peak,
      liver.puncture_force_n + shaft_friction + skin.damping_n_s_mm * 10 + liver.damping_n_s_mm * 0,
      0.06);
  ASSERT_GT(capsule_puncture, 0u);
  EXPECT_NEAR(y_of(capsule_puncture), 30 + liver.puncture_force_n / liver.stiffness_n_mm, 0.05);
  EXPECT_LT(-path[capsule_puncture + 100].axial_force_n, capsule_peak - 0.4);
  EXPECT_EQ(path.back().layers, 2);
  EXPECT_EQ(path.back().phase, NeedlePhase::inserted);
  EXPECT_NEAR(path.back().depth_mm, 60, 1e-9);
}

TEST(Needle, FrictionGrowsWithDepthAndTurnsOnRetraction) {
  Hand run;
  run.move(-5, 40, 10);
  const std::vector<NeedleOutput> in = run.move(40, 70, 10);
  const TissueTable tissues = default_tissues();
  const double mu_body = tissues.at(1).friction_n_mm, mu_liver = tissues.at(4).friction_n_mm;
  // Advancing in the liver: cutting + friction of 30 mm of body and (y − 30) mm of liver.
  for (std::size_t i = 100; i < in.size(); i += 500) {
    const double y = 40 + 0.01 * double(i);
    EXPECT_NEAR(-in[i].axial_force_n,
                tissues.at(4).cutting_force_n + mu_body * 30 + mu_liver * (y - 30) +
                    tissues.at(4).damping_n_s_mm * 10,
                0.01)
        << y;
  }
  EXPECT_GT(-in.back().axial_force_n, -in[100].axial_force_n + 0.4);
  // Backing out: the shaft's friction pulls it back in (+), no cutting, shrinking with length.
  const std::vector<NeedleOutput> out = run.move(70, 35, 10);
  for (std::size_t i = 100; i < out.size(); i += 500) {
    const double y = 70 - 0.01 * double(i);
    EXPECT_EQ(out[i].phase, NeedlePhase::retracting);
    EXPECT_NEAR(out[i].axial_force_n,
                mu_body * 30 + mu_liver * (y - 30) + tissues.at(4).damping_n_s_mm * 10, 0.01)
        << y;
  }
  EXPECT_LT(out.back().axial_force_n, out[100].axial_force_n);
  // Out of the skin: nothing holds the needle.
  const std::vector<NeedleOutput> gone = run.move(35, -2, 20);
  EXPECT_EQ(gone.back().phase, NeedlePhase::outside);
  EXPECT_EQ(gone.back().force_n, glm::dvec3(0.0));
  EXPECT_EQ(gone.back().layers, 0);
}

TEST(Needle, InsertedShaftFeelsTheTissueMoveSideways) {
  Hand run;
  run.move(-5, 45, 10);
  const NeedleOutput held = run.at(45);
  EXPECT_NEAR(glm::length(held.lateral_force_n), 0.0, 1e-9);
  const TissueTable tissues = default_tissues();
  const double k = tissues.at(1).stiffness_n_mm + tissues.at(4).stiffness_n_mm;  // two anchors
  for (const double shift_mm : {2.0, -3.0, 0.0}) {
    run.field.set({0, 0, shift_mm});  // the anatomy moves along z (a breath), across the shaft
    const NeedleOutput out = run.at(45);
    // The tissue lies at shaft − u: its springs pull the shaft that way.
    EXPECT_NEAR(out.lateral_force_n.z, -k * shift_mm, 1e-5) << shift_mm;
    EXPECT_NEAR(out.lateral_force_n.x, 0.0, 1e-9);
    EXPECT_NEAR(out.force_n.z, -k * shift_mm, 1e-5);
  }
}

TEST(Needle, RampsInClampsAndGoesQuietOnAFault) {
  Hand run({.max_force_n = 1.0, .ramp_s = 0.1});
  const std::vector<NeedleOutput> path = run.move(-1, 3, 10);  // into the skin: up to 1.8 N
  Hand ramping({.max_force_n = 8, .ramp_s = 1.0});
  const std::vector<NeedleOutput> slow = ramping.move(-0.1, 2, 10);
  const NeedleOutput& mid = slow.back();  // 0.21 s into a 1 s ramp
  EXPECT_NEAR(glm::length(mid.force_n), -mid.axial_force_n * 0.21, 1e-3);
  // The clamp: at 2.5 mm the skin pushes 1.52 N, the device gives 1 N.
  EXPECT_TRUE(path[350].clamped);
  EXPECT_NEAR(glm::length(path[350].force_n), 1.0, 1e-9);
  EXPECT_NEAR(-path[350].axial_force_n, 0.6 * 2.5 + 0.002 * 10, 1e-3);  // spring + damping
  // A fault: zero at once, then ramped in again from zero.
  const NeedleOutput fault = run.at(3, false);
  EXPECT_EQ(fault.force_n, glm::dvec3(0.0));
  const NeedleOutput back = run.at(3);
  EXPECT_LT(glm::length(back.force_n), 0.05);
  EXPECT_EQ(back.phase, NeedlePhase::touching);
}

TEST(Needle, BoneIsAWallThatDoesNotGive) {
  TissueTable tissues = default_tissues();
  NeedleModel needle(tissues, {.max_force_n = 8, .ramp_s = 0});
  const auto rib = std::int32_t(Tissue::ribs);
  NeedleOutput out;
  for (int i = 0; i <= 2000; ++i) {  // 2 mm into bone at 1 mm/s
    const glm::dvec3 tip(0, 0.001 * i, 0);
    out = needle.step({tip, tip, rib, nullptr, kDt, true});
  }
  EXPECT_EQ(out.phase, NeedlePhase::touching);
  EXPECT_NEAR(-out.axial_force_n, tissues.at(rib).stiffness_n_mm * 2.0, 0.02);
  EXPECT_TRUE(out.clamped);
  EXPECT_NEAR(glm::length(out.force_n), 8.0, 1e-9);
}

TEST(TissueTable, NamesThePhantomsLabels) {
  EXPECT_EQ(label_of("liver"), std::int32_t(Tissue::liver));
  EXPECT_EQ(label_of("body"), 1);
  EXPECT_EQ(label_of("livr"), std::nullopt);
  const TissueTable tissues = default_tissues();
  EXPECT_EQ(tissues.at(0).puncture_force_n, 0.0);
  EXPECT_EQ(tissues.at(200).puncture_force_n, tissues.at(1).puncture_force_n);  // like body
  EXPECT_EQ(tissues.at(-3).puncture_force_n, 0.0);                              // background
}

}  // namespace
}  // namespace tidal::haptic
