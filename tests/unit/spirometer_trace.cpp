// Breathing traces (libs/spirometer/trace.cpp), which the `file` backend replays and the device
// emulator serves: what is read, and what a bad line is told.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "spirometer/trace.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::spirometer {
namespace {

class TraceFile : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& text) {
    std::ofstream(file("trace.csv")) << text;
    return file("trace.csv");
  }
  std::string error_of(const std::string& text) {
    try {
      read_trace(write(text));
    } catch (const TraceError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no TraceError for:\n" << text;
    return {};
  }
};

TEST_F(TraceFile, ReadsTimesVolumesAndTheOptionalFlow) {
  const Trace trace = read_trace(write("time_s,volume_ml\n0,1.5\n0.5, 2.5\r\n1.0,3\n\n"));
  EXPECT_EQ(trace.time_s, (std::vector<double>{0, 0.5, 1.0}));
  EXPECT_EQ(trace.volume_ml, (std::vector<double>{1.5, 2.5, 3}));
  EXPECT_TRUE(trace.flow_ml_s.empty());
  EXPECT_EQ(trace.rate_hz(), 2);
  EXPECT_EQ(trace.duration_s(), 1.5);
  EXPECT_EQ(trace.row_at(0.49), 0u);
  EXPECT_EQ(trace.row_at(0.5), 1u);
  EXPECT_EQ(trace.row_at(1.4), 2u);
  EXPECT_EQ(trace.row_at(1.5 + 0.6), 1u);  // looping
  const Trace with_flow = read_trace(write("time_s,volume_ml,flow_ml_s\n0,1,10\n1,2,20\n"));
  EXPECT_EQ(with_flow.flow_ml_s, (std::vector<double>{10, 20}));
}

TEST_F(TraceFile, BadLinesAreNamedByFileAndLine) {
  const std::string at = path("trace.csv") + ":";
  EXPECT_EQ(error_of("time,volume\n0,1\n"),
            at + "1: the header is \"time,volume\": write time_s,volume_ml or "
                 "time_s,volume_ml,flow_ml_s");
  EXPECT_EQ(error_of("time_s,volume_ml\n0,1\n0.1,abc\n"),
            at + "3: \"abc\" in column 2 is not a finite number");
  EXPECT_EQ(error_of("time_s,volume_ml\n0,1\n0.1,2\n0.1,3\n"),
            at + "4: time_s 0.1 does not come after 0.1: times must increase");
  EXPECT_EQ(error_of("time_s,volume_ml\n0,1,2\n"), at + "2: 3 values where the header names 2");
  EXPECT_EQ(error_of("time_s,volume_ml\n0,1\n"), at + "2: the trace needs at least two rows");
  EXPECT_EQ(error_of("time_s,volume_ml\n0,nan\n1,2\n"),
            at + "2: \"nan\" in column 2 is not a finite number");
}

}  // namespace
}  // namespace tidal::spirometer
