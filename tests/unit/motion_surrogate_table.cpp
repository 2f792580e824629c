// surrogate.csv as `tidal phantom` writes it, and the errors a user gets for broken ones.
#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>

#include "motion/surrogate_table.hpp"

namespace tidal::motion {
namespace {

class SurrogateTableFile : public ::testing::Test {
 protected:
  std::filesystem::path write(const std::string& text) {
    std::ofstream(path_) << text;
    return path_;
  }
  std::string error_of(const std::string& text) {
    try {
      read_surrogate_table(write(text));
    } catch (const SurrogateTableError& e) {
      return e.what();
    }
    return "(no error)";
  }
  void TearDown() override { std::filesystem::remove(path_); }
  std::filesystem::path path_ = std::filesystem::temp_directory_path() /
                                ("tidal-surrogate-" + std::to_string(::getpid()) + ".csv");
};

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST_F(SurrogateTableFile, ReadsPhasesInPhaseOrderWithTheReference) {
  const SurrogateTable table =
      read_surrogate_table(write("phase,time_s,volume_ml,flow_ml_s,reference\n"
                                 "1,10.3,2900.5,-120.25,0\n"
                                 "0,10.0,3000,0.5,1\n"
                                 "2,10.6,2700,-300,0\n"));
  ASSERT_EQ(table.phases.size(), 3u);
  EXPECT_EQ(table.reference_phase, 0);
  EXPECT_EQ(table.phases[1].phase, 1);
  EXPECT_EQ(table.phases[1].time_s, 10.3);
  EXPECT_EQ(table.phases[1].state, (BreathingState{2900.5, -120.25}));
  EXPECT_EQ(table.states().size(), 3u);
}

TEST_F(SurrogateTableFile, WithoutReferenceColumnTakesTheLargestVolume) {
  const SurrogateTable table =
      read_surrogate_table(write("volume_ml,phase,flow_ml_s\n100,0,1\n400,1,2\n300,2,3\n"));
  EXPECT_EQ(table.reference_phase, 1);
}

TEST_F(SurrogateTableFile, NamesTheMissingColumn) {
  EXPECT_TRUE(contains(error_of("phase,time_s,volume_ml\n0,0,1\n"), "no column 'flow_ml_s'"));
}

TEST_F(SurrogateTableFile, NamesTheLineOfABadNumber) {
  const std::string error = error_of("phase,volume_ml,flow_ml_s\n0,1,2\n1,nan,3\n");
  EXPECT_TRUE(contains(error, ".csv:3: volume_ml 'nan' is not a finite number")) << error;
}

TEST_F(SurrogateTableFile, RefusesMissingOrRepeatedPhases) {
  EXPECT_TRUE(
      contains(error_of("phase,volume_ml,flow_ml_s\n0,1,2\n2,1,3\n"), "phase 2 where phase 1"));
  EXPECT_TRUE(
      contains(error_of("phase,volume_ml,flow_ml_s\n0,1,2\n0,1,3\n"), "phase 0 where phase 1"));
}

TEST_F(SurrogateTableFile, RefusesTwoReferences) {
  const std::string error = error_of("phase,volume_ml,flow_ml_s,reference\n0,1,2,1\n1,1,3,1\n");
  EXPECT_TRUE(contains(error, ":3: a second reference phase (the first is on line 2)")) << error;
}

TEST(SurrogateTable, NamesAMissingFile) {
  EXPECT_THROW(read_surrogate_table("/nonexistent/surrogate.csv"), SurrogateTableError);
}

}  // namespace
}  // namespace tidal::motion
