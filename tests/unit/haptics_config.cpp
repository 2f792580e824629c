// tidal-haptics' TOML (services/haptics/config.cpp): a full file read back, and the mistakes a
// station makes named by file, line, column and key.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "services/haptics/config.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::services::haptics {
namespace {

class HapticsConfig_ : public testing::ScratchFolder {
 protected:
  void SetUp() override {
    ScratchFolder::SetUp();
    std::ofstream(file("patient.vdb")) << "not read by load_config";
  }
  std::filesystem::path write(const std::string& text) {
    std::ofstream(file("haptics.toml")) << text;
    return file("haptics.toml");
  }
  std::string error_of(const std::string& text) {
    try {
      load_config(write(text));
    } catch (const ConfigError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no ConfigError for:\n" << text;
    return {};
  }
  std::string at(int line, int column) const {
    return path("haptics.toml") + ":" + std::to_string(line) + ":" + std::to_string(column) + ": ";
  }
};

constexpr const char* kSim = R"(patient = "patient.vdb"
[device]
backend = "sim"
start_mm = [0, -10, 0]
[[device.move]]
to_mm = [0, 40, 0]
speed_mm_s = 10
pause_s = 1
)";

TEST_F(HapticsConfig_, ReadsTheHandTheCalibrationTheNeedleAndTheTissues) {
  const HapticsConfig config = load_config(write(std::string(kSim) + R"(
[calibration]
rotation = [0, -1, 0, 1, 0, 0, 0, 0, 1]
translation_mm = [10, 20, 30]
scale = 2
[needle]
direction = [0, 0, -2]
max_force_n = 4
[tissue.liver]
puncture_force_n = 1.25
)"));
  EXPECT_EQ(config.patient, file("patient.vdb"));
  const auto& sim = std::get<SimSettings>(config.device);
  ASSERT_EQ(sim.moves.size(), 1u);
  EXPECT_EQ(sim.moves[0].to_mm, glm::dvec3(0, 40, 0));
  EXPECT_EQ(sim.moves[0].pause_s, 1);
  // Row-major: device x goes to patient y; scale, then rotate, then translate.
  EXPECT_EQ(config.calibration.to_patient({1, 0, 0}), glm::dvec3(10, 22, 30));
  EXPECT_EQ(config.calibration.force_to_device({0, 1, 0}), glm::dvec3(1, 0, 0));
  EXPECT_EQ(config.needle.max_force_n, 4);
  EXPECT_EQ(config.tissues.at(4).puncture_force_n, 1.25);
  EXPECT_EQ(config.tissues.at(4).cutting_force_n, haptic::default_tissues().at(4).cutting_force_n);
}

TEST_F(HapticsConfig_, NamesAnUnknownKey) {
  const std::string error = error_of(std::string(kSim) + "[needle]\nmax_forse_n = 3\n");
  EXPECT_TRUE(error.starts_with(at(10, 1) + "[needle] key \"max_forse_n\" is unknown")) << error;
}

TEST_F(HapticsConfig_, NamesAnUnknownTissueLabel) {
  const std::string error = error_of(std::string(kSim) + "[tissue.livr]\nfriction_n_mm = 0.1\n");
  EXPECT_TRUE(error.starts_with(at(9, 9) + "[tissue] key \"livr\" is unknown")) << error;
  EXPECT_NE(error.find("liver"), std::string::npos) << "lists the labels: " << error;
}

TEST_F(HapticsConfig_, NamesARotationThatIsNotOrthonormal) {
  const std::string error =
      error_of(std::string(kSim) + "[calibration]\nrotation = [1, 0, 0, 0, 0.9, 0, 0, 0, 1]\n");
  EXPECT_TRUE(error.starts_with(at(10, 12) + "[calibration] key \"rotation\" is not orthonormal"))
      << error;
  const std::string mirror =
      error_of(std::string(kSim) + "[calibration]\nrotation = [-1, 0, 0, 0, 1, 0, 0, 0, 1]\n");
  EXPECT_NE(mirror.find("is a reflection"), std::string::npos) << mirror;
}

TEST_F(HapticsConfig_, NamesAMissingSerialPort) {
  const std::string gone = error_of(
      "patient = \"patient.vdb\"\n[device]\nbackend = \"serial\"\nport = \"/dev/ttyNONE9\"\n");
  EXPECT_TRUE(gone.starts_with(at(4, 8) + "[device] key \"port\" names /dev/ttyNONE9, which does "
                                          "not exist"))
      << gone;
  const std::string missing =
      error_of("patient = \"patient.vdb\"\n[device]\nbackend = \"serial\"\nbaud = 9600\n");
  EXPECT_TRUE(missing.starts_with(at(2, 1) + "[device] key \"port\" is missing")) << missing;
}

TEST_F(HapticsConfig_, NamesAnUnknownKeyOfATissueRowAndOfAMove) {
  const std::string tissue = error_of(std::string(kSim) + "[tissue.liver]\npuncture_n = 1\n");
  EXPECT_TRUE(tissue.starts_with(at(10, 1) + "[tissue.liver] key \"puncture_n\" is unknown"))
      << tissue;
  EXPECT_NE(tissue.find("puncture_force_n"), std::string::npos) << "lists the keys: " << tissue;
  const std::string move =
      error_of(std::string(kSim) + "[[device.move]]\nto_mm = [0, 0, 0]\nspeed = 3\n");
  EXPECT_TRUE(move.starts_with(at(11, 1) + "[device.move] key \"speed\" is unknown")) << move;
}

TEST_F(HapticsConfig_, NamesACalibrationKeyOfTheWrongShape) {
  const std::string translation =
      error_of(std::string(kSim) + "[calibration]\ntranslation_mm = [1, 2]\n");
  EXPECT_TRUE(translation.starts_with(at(10, 18) + "[calibration] key \"translation_mm\""))
      << translation;
  const std::string rotation =
      error_of(std::string(kSim) + "[calibration]\nrotation = [1, 0, 0, 0, 1, 0]\n");
  EXPECT_TRUE(rotation.starts_with(at(10, 12) + "[calibration] key \"rotation\"")) << rotation;
  const std::string scale = error_of(std::string(kSim) + "[calibration]\nscale = \"big\"\n");
  EXPECT_TRUE(scale.starts_with(at(10, 9) + "[calibration] key \"scale\" must be a number"))
      << scale;
}

constexpr const char* kSpaceMouse = R"(patient = "patient.vdb"
[device]
backend = "hid"
vendor_id = 0x256f
product_id = 0xc635
report_id = 1
report_size_bytes = 13
[device.axes]
x = { byte_offset = 1, scale = 0.1 }
y = { byte_offset = 3, scale = 0.1 }
z = { byte_offset = 5, type = "int16", byte_order = "little", scale = -0.1 }
)";

TEST_F(HapticsConfig_, ReadsAHidReportMapAndASpacenavDevice) {
  const HapticsConfig hid = load_config(write(std::string(kSpaceMouse) + R"([device.force]
report_id = 2
report_size_bytes = 7
x = { byte_offset = 1, scale = 1000 }
y = { byte_offset = 3, scale = 1000 }
z = { byte_offset = 5, scale = 1000 }
)"));
  const auto& map = std::get<HidSettings>(hid.device);
  EXPECT_EQ(map.vendor_id, 0x256f);
  EXPECT_EQ(map.report_id, 1);
  EXPECT_EQ(map.axes[1].byte_offset, 3u);
  EXPECT_EQ(map.axes[2].scale, -0.1);
  EXPECT_EQ(map.axes[0].type, hid::ValueType::int16);
  ASSERT_TRUE(map.force);
  EXPECT_EQ(map.force->report_id, 2);
  EXPECT_EQ(map.force->axes[2].scale, 1000);
  EXPECT_FALSE(map.buttons);
  const HapticsConfig spacenav = load_config(
      write("patient = \"patient.vdb\"\n[device]\nbackend = \"spacenav\"\nspeed_mm_s = 15\n"));
  EXPECT_EQ(std::get<SpacenavSettings>(spacenav.device).speed_mm_s, 15);
}

TEST_F(HapticsConfig_, NamesAHidFieldPastItsReportAndAMapWithoutAxes) {
  const std::string past =
      error_of(std::string(kSpaceMouse) + "[device.buttons]\nbyte_offset = 13\ntype = \"uint8\"\n");
  EXPECT_TRUE(past.starts_with(at(13, 15) + "[device.buttons] key \"byte_offset\" bytes 13..13 "
                                            "(uint8) do not fit in report_size_bytes = 13"))
      << past;
  const std::string id_byte = error_of(
      std::string(kSpaceMouse)
          .replace(std::string(kSpaceMouse).find("byte_offset = 1,"), 16, "byte_offset = 0,"));
  EXPECT_TRUE(id_byte.starts_with(at(9, 21) + "[device.axes.x] key \"byte_offset\" byte_offset "
                                              "0 is the report id byte"))
      << id_byte;
  const std::string none =
      error_of("patient = \"patient.vdb\"\n[device]\nbackend = \"hid\"\npath = \"/dev/hidraw0\"\n");
  EXPECT_TRUE(none.starts_with(at(2, 1) + "[device] key \"axes\" is missing")) << none;
  const std::string nameless =
      error_of("patient = \"patient.vdb\"\n[device]\nbackend = \"hid\"\n[device.axes]\n");
  EXPECT_TRUE(nameless.starts_with(at(2, 1) + "[device] key \"path\" names no device")) << nameless;
}

TEST_F(HapticsConfig_, NamesAMissingPatientAndAnUnknownBackend) {
  EXPECT_NE(error_of("patient = \"nobody.vdb\"\n[device]\nbackend = \"sim\"\n")
                .find("key \"patient\" names"),
            std::string::npos);
  EXPECT_TRUE(error_of("patient = \"patient.vdb\"\n[device]\nbackend = \"falcon\"\n")
                  .starts_with(at(3, 11) + "[device] key \"backend\" is \"falcon\""));
}

TEST_F(HapticsConfig_, ReadsTheSpinAndNamesOneOutOfRange) {
  EXPECT_EQ(load_config(write("spin_us = 300\n" + std::string(kSim))).spin_us, 300);
  EXPECT_EQ(load_config(write(kSim)).spin_us, 0);
  const std::string error = error_of("spin_us = 1500\n" + std::string(kSim));
  EXPECT_TRUE(error.starts_with(at(1, 11) + "key \"spin_us\"")) << error;
}

}  // namespace
}  // namespace tidal::services::haptics
