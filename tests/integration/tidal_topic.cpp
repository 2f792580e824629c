// `tidal topic` and `tidal doctor` as a user runs them: real processes, exit codes, output.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <vector>

#include <fmt/ranges.h>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/segment.hpp"
#include "bus/subscriber.hpp"
#include "msg/clock.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;
using testing::contains;
using testing::Result;
using testing::tidal;
using TidalTool = testing::PrivateDomain;

const std::string kTidal = TIDAL_EXE;

TEST_F(TidalTool, PubThenEchoDecodesWhatWasPublished) {
  bus::Subscriber<msg::SurrogateSample> reader{"/breathing/surrogate"};
  ChildProcess publisher({kTidal, "topic", "pub", "/breathing/surrogate", "SurrogateSample",
                          R"({"volume_ml": 312.5, "flow_ml_s": -40, "source": "sim"})", "--rate",
                          "200", "-n", "1000"});
  ASSERT_EQ(reader.wait(20s), bus::WaitResult::Ready) << reader.error();
  auto sample = reader.latest();
  ASSERT_TRUE(sample);
  EXPECT_EQ(sample->volume_ml, 312.5);
  EXPECT_EQ(sample->flow_ml_s, -40.0);
  EXPECT_EQ(sample->source.view(), "sim");
  EXPECT_GT(sample->header.stamp_ns, 0u);  // left out, so stamped by pub
  EXPECT_EQ(sample->header.seq, sample.seq());

  Result echo = tidal({"topic", "echo", "/breathing/surrogate", "-n", "3", "--json"});
  ASSERT_EQ(echo.exit_code, 0) << echo.output;
  std::istringstream lines(echo.output);
  std::string line;
  int count = 0;
  while (std::getline(lines, line)) {
    auto value = nlohmann::json::parse(line);
    EXPECT_EQ(value["volume_ml"], 312.5);
    EXPECT_EQ(value["source"], "sim");
    ++count;
  }
  EXPECT_EQ(count, 3);

  Result list = tidal({"topic", "list", "--json"});
  ASSERT_EQ(list.exit_code, 0) << list.output;
  auto topics = nlohmann::json::parse(list.output);
  ASSERT_EQ(topics.size(), 1u);
  EXPECT_EQ(topics[0]["topic"], "/breathing/surrogate");
  EXPECT_EQ(topics[0]["type"], "tidal_msgs/msg/SurrogateSample");
  EXPECT_EQ(topics[0]["publisher_pid"], publisher.pid());
  EXPECT_EQ(topics[0]["publisher_alive"], true);
  EXPECT_EQ(topics[0]["publisher"], fmt::format("process {}", publisher.pid()));
  EXPECT_GE(topics[0]["readers"].get<int>(), 1);

  publisher.signal(SIGINT);
  EXPECT_EQ(publisher.wait(), 0);
}

// hz reports the rate of the samples' publish stamps: checked against the stamps this test
// reads itself, not against a wall-clock rate (a loaded machine publishes late).
TEST_F(TidalTool, HzReportsTheRateOfThePublishStamps) {
  bus::Publisher<msg::Clock> publisher{"/station/clock"};
  bus::Subscriber<msg::Clock> reader{"/station/clock"};
  ChildProcess hz(
      {kTidal, "topic", "hz", "/station/clock", "--window", "11", "--duration", "5", "--json"});
  // hz is attached once the segment counts two readers; then 11 samples, 2 ms apart.
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  const auto readers = [&] {
    for (const bus::TopicInfo& info : bus::list_topics(domain_))
      if (info.topic == "/station/clock") return info.readers;
    return 0u;
  };
  while (readers() < 2 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  ASSERT_EQ(readers(), 2u) << "tidal topic hz did not attach";
  std::vector<std::uint64_t> stamps_ns;
  for (int n = 0; n < 11; ++n) {
    ASSERT_GT(publisher.publish(msg::Clock{}), 0u);
    const auto sample = reader.next();
    ASSERT_TRUE(sample);
    stamps_ns.push_back(sample.publish_ns());
    std::this_thread::sleep_for(2ms);
  }
  std::string last;  // hz reports every second; the last report has all 11 stamps
  while (auto next = hz.read_line(20s)) last = *next;
  EXPECT_EQ(hz.wait(), 0);
  ASSERT_FALSE(last.empty()) << "hz printed no report";
  const nlohmann::json report = nlohmann::json::parse(last);
  std::vector<double> periods_s;  // from whole nanoseconds: a double of the epoch has 0.2 µs
  for (std::size_t n = 1; n < stamps_ns.size(); ++n)
    periods_s.push_back(double(stamps_ns[n] - stamps_ns[n - 1]) * 1e-9);
  const double mean_s =
      double(stamps_ns.back() - stamps_ns.front()) * 1e-9 / double(periods_s.size());
  EXPECT_EQ(report["window"], 10);
  EXPECT_NEAR(report["rate_hz"].get<double>(), 1.0 / mean_s, 1e-6 / mean_s) << last;
  EXPECT_NEAR(report["min_s"].get<double>(), *std::min_element(periods_s.begin(), periods_s.end()),
              1e-9)
      << last;
  EXPECT_NEAR(report["max_s"].get<double>(), *std::max_element(periods_s.begin(), periods_s.end()),
              1e-9)
      << last;
}

TEST_F(TidalTool, BadInputGetsAClearErrorAndExitCode) {
  Result bad_json = tidal({"topic", "pub", "/a", "Clock", "{\"time_ns\": ", "-n", "1"});
  EXPECT_EQ(bad_json.exit_code, 2);
  EXPECT_TRUE(contains(bad_json.output, "not valid JSON")) << bad_json.output;

  Result bad_type = tidal({"topic", "pub", "/a", "Klock", "{}", "-n", "1"});
  EXPECT_EQ(bad_type.exit_code, 2);
  EXPECT_TRUE(contains(bad_type.output, "no message type 'Klock'")) << bad_type.output;
  EXPECT_TRUE(contains(bad_type.output, "Clock")) << bad_type.output;

  Result bad_field = tidal({"topic", "pub", "/a", "Clock", R"({"time": 1})", "-n", "1"});
  EXPECT_EQ(bad_field.exit_code, 2);
  EXPECT_TRUE(contains(bad_field.output, "time: no such field")) << bad_field.output;

  Result bad_value = tidal({"topic", "pub", "/a", "Clock", R"({"time_ns": -5})", "-n", "1"});
  EXPECT_EQ(bad_value.exit_code, 2);
  EXPECT_TRUE(contains(bad_value.output, "time_ns")) << bad_value.output;

  Result unknown = tidal({"topic", "echo", "/no/such/topic", "-n", "1"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_TRUE(contains(unknown.output, "no topic /no/such/topic")) << unknown.output;

  Result bad_name = tidal({"topic", "info", "no-slash"});
  EXPECT_EQ(bad_name.exit_code, 2);

  Result no_verb = tidal({"topic"});
  EXPECT_EQ(no_verb.exit_code, 2);
}

// Counts, rates, durations and waits that cannot be right are refused at parsing, the flag
// named, rather than taken for "forever" (-n 0, -n -3, --duration -1) or NaN.
TEST_F(TidalTool, NonsenseCountsRatesAndDurationsAreBadUsageNamingTheFlag) {
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"topic", "pub", "/a", "Clock", "{}", "-n", "0"}, "--count"},
      {{"topic", "pub", "/a", "Clock", "{}", "-n", "-3"}, "--count"},
      {{"topic", "pub", "/a", "Clock", "{}", "--rate", "nan"}, "--rate"},
      {{"topic", "pub", "/a", "Clock", "{}", "--rate", "0"}, "--rate"},
      {{"topic", "pub", "/a", "Clock", "{}", "-n", "1", "--wait", "-1"}, "--wait"},
      {{"topic", "echo", "/a", "-n", "-1"}, "--count"},
      {{"topic", "echo", "/a", "--wait", "nan"}, "--wait"},
      {{"topic", "hz", "/a", "--duration", "-1"}, "--duration"},
      {{"topic", "hz", "/a", "--duration", "nan"}, "--duration"},
      {{"topic", "hz", "/a", "--window", "1"}, "--window"},
  };
  for (const auto& [args, flag] : cases) {
    const Result result = tidal(args, 5s);
    EXPECT_EQ(result.exit_code, 2) << fmt::format("{}", fmt::join(args, " ")) << "\n"
                                   << result.output;
    EXPECT_TRUE(contains(result.output, flag + ":")) << result.output;
  }
}

// A publisher asleep between messages (--rate 1e-9: one in 31 years) still stops at once.
TEST_F(TidalTool, PubStopsOnSigintOrSigtermWhileItSleeps) {
  for (const int stop : {SIGINT, SIGTERM}) {
    bus::Subscriber<msg::Clock> reader{"/slow"};
    ChildProcess publisher(
        {kTidal, "topic", "pub", "/slow", "Clock", R"({"time_ns": 9})", "--rate", "1e-9"});
    ASSERT_EQ(reader.wait(20s), bus::WaitResult::Ready) << reader.error();
    ASSERT_EQ(reader.latest()->time_ns, 9u);
    publisher.signal(stop);
    const std::optional<int> code = publisher.wait_for(5s);
    ASSERT_TRUE(code) << "tidal topic pub sleeps on through signal " << stop;
    EXPECT_EQ(*code, 0);
    EXPECT_FALSE(std::filesystem::exists(bus::segment_path("/slow")));
  }
}

// `pub -n 1` keeps its topic until a reader came: a reader started after it gets the sample,
// every time.
TEST_F(TidalTool, AOneShotPublishReachesAReaderStartedAfterIt) {
  for (int attempt = 1; attempt <= 5; ++attempt) {
    ChildProcess publisher({kTidal, "topic", "pub", "/once", "Clock",
                            fmt::format(R"({{"time_ns": {}}})", attempt), "-n", "1"});
    const Result echo = tidal({"topic", "echo", "/once", "-n", "1", "--json", "--wait", "20"});
    ASSERT_EQ(echo.exit_code, 0) << "attempt " << attempt << ": " << echo.output;
    EXPECT_EQ(nlohmann::json::parse(echo.output)["time_ns"], attempt) << echo.output;
    const std::optional<int> code = publisher.wait_for(20s);
    ASSERT_TRUE(code) << "pub -n 1 did not end after its reader came";
    EXPECT_EQ(*code, 0);
    EXPECT_FALSE(std::filesystem::exists(bus::segment_path("/once")));
  }
  // Nobody comes: the publisher says so after --wait and ends.
  const Result alone = tidal({"topic", "pub", "/once", "Clock", "{}", "-n", "1", "--wait", "0.2"});
  EXPECT_EQ(alone.exit_code, 0) << alone.output;
  EXPECT_TRUE(contains(alone.output, "no reader came for /once within 0.2 s")) << alone.output;
}

// A publisher of another type takes the topic over: echo decodes the new samples with the new
// type, and says so.
TEST_F(TidalTool, EchoDecodesWithTheTypeOfANewPublisher) {
  auto surrogate = std::make_unique<ChildProcess>(
      std::vector<std::string>{kTidal, "topic", "pub", "/taken", "SurrogateSample",
                               R"({"volume_ml": 250})", "--rate", "50"});
  ChildProcess echo({kTidal, "topic", "echo", "/taken", "--json", "--wait", "20"},
                    ChildProcess::Stderr::IntoStdout);
  const std::optional<std::string> first = echo.read_line();
  ASSERT_TRUE(first);
  EXPECT_EQ(nlohmann::json::parse(*first)["volume_ml"], 250.0) << *first;
  surrogate->signal(SIGINT);
  EXPECT_EQ(surrogate->wait(), 0);
  ChildProcess clock(
      {kTidal, "topic", "pub", "/taken", "Clock", R"({"time_ns": 77})", "--rate", "50"});
  bool said = false, decoded = false;
  for (int lines = 0; !decoded; ++lines) {
    const std::optional<std::string> line = echo.read_line();
    ASSERT_TRUE(line && lines < 500) << "echo printed no Clock";
    if (contains(*line, "now carries tidal_msgs/msg/Clock")) {
      said = true;
      continue;
    }
    const nlohmann::json value = nlohmann::json::parse(*line);
    if (value.contains("volume_ml")) continue;  // the first publisher's last samples
    EXPECT_EQ(value["time_ns"], 77) << *line;
    EXPECT_TRUE(value.contains("rate")) << *line;  // Clock's fields, and only those
    EXPECT_EQ(value.size(), 2u) << *line;
    decoded = true;
  }
  EXPECT_TRUE(said);
  echo.signal(SIGINT);
  EXPECT_EQ(echo.wait(), 0);
  clock.signal(SIGINT);
  EXPECT_EQ(clock.wait(), 0);
}

// Reads lines until one contains `text`; false when none did within 10 s.
bool read_until(ChildProcess& process, const std::string& text) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (auto line = process.read_line(std::chrono::duration_cast<std::chrono::milliseconds>(
             deadline - std::chrono::steady_clock::now())))
    if (contains(*line, text)) return true;
  return false;
}

TEST_F(TidalTool, HzSaysWhenTheTopicGoesAwayAndComesBackWithAnotherType) {
  auto first = std::make_unique<ChildProcess>(std::vector<std::string>{
      kTidal, "topic", "pub", "/watched", "SurrogateSample", "{}", "--rate", "50"});
  ChildProcess hz({kTidal, "topic", "hz", "/watched", "--wait", "20"},
                  ChildProcess::Stderr::IntoStdout);
  ASSERT_TRUE(read_until(hz, "average rate"));
  first->signal(SIGINT);
  EXPECT_EQ(first->wait(), 0);
  EXPECT_TRUE(read_until(hz, "/watched went away")) << "hz did not say the topic went away";
  ChildProcess second({kTidal, "topic", "pub", "/watched", "Clock", "{}", "--rate", "50"});
  EXPECT_TRUE(read_until(hz, "/watched is published again, carrying tidal_msgs/msg/Clock"))
      << "hz did not say the topic came back";
  hz.signal(SIGINT);
  EXPECT_EQ(hz.wait(), 0);
  second.signal(SIGINT);
  EXPECT_EQ(second.wait(), 0);
}

// `tidal topic echo … | head -1`: once the reader of its output is gone, echo (and hz) end
// with exit 0, not by SIGPIPE, and a publisher whose log reader went away goes on.
TEST_F(TidalTool, EchoAndHzEndCleanlyWhenTheirReaderGoesAway) {
  ChildProcess publisher({kTidal, "topic", "pub", "/piped", "Clock", "{}", "--rate", "100"});
  for (const char* verb : {"echo", "hz"}) {
    ChildProcess reader({kTidal, "topic", verb, "/piped", "--json", "--wait", "20"});
    ASSERT_TRUE(reader.read_line()) << verb;
    reader.close_output();
    const std::optional<int> code = reader.wait_for(20s);
    ASSERT_TRUE(code) << verb << " goes on writing to nobody";
    EXPECT_EQ(*code, 0) << verb;
  }
  publisher.signal(SIGINT);
  EXPECT_EQ(publisher.wait(), 0);
}

// Each mistyped TIDAL_DOMAIN is refused by name, rather than all of them meeting in one.
TEST_F(TidalTool, AnInvalidDomainIsRefusedNamingTheVariable) {
  for (const char* bad : {"a/b", "x y"}) {
    ::setenv("TIDAL_DOMAIN", bad, 1);
    const Result list = tidal({"topic", "list"});
    const Result pub = tidal({"topic", "pub", "/a", "Clock", "{}", "-n", "1", "--wait", "0"});
    ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
    EXPECT_EQ(list.exit_code, 1) << list.output;
    EXPECT_TRUE(contains(list.output, fmt::format("TIDAL_DOMAIN is '{}'", bad))) << list.output;
    EXPECT_TRUE(contains(list.output, "letters, digits, '_' and '-'")) << list.output;
    EXPECT_EQ(pub.exit_code, 1) << pub.output;
    EXPECT_TRUE(contains(pub.output, "TIDAL_DOMAIN")) << pub.output;
  }
}

TEST_F(TidalTool, HelpOfAVerbThatDoesNotExistIsBadUsage) {
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"UNKNOWN", "--help"}, {"topic", "UNKNOWN", "--help"}}) {
    const Result result = tidal(args);
    EXPECT_EQ(result.exit_code, 2) << result.output;
    EXPECT_TRUE(contains(result.output, "'UNKNOWN' is not a verb")) << result.output;
  }
  EXPECT_EQ(tidal({"--help"}).exit_code, 0);
  EXPECT_EQ(tidal({"topic", "--help"}).exit_code, 0);
  EXPECT_EQ(tidal({"topic", "echo", "--help"}).exit_code, 0);
}

TEST_F(TidalTool, AForeignOrTruncatedFileNamedLikeASegmentIsReportedAndCleaned) {
  const std::string foreign = bus::segment_path("/station/clock");
  std::ofstream(foreign) << "hello";
  {
    bus::Publisher<msg::SurrogateSample> p{"/breathing/surrogate"};
    std::filesystem::copy_file(bus::segment_path("/breathing/surrogate"),
                               bus::segment_path("/cut"));
  }
  std::filesystem::resize_file(bus::segment_path("/cut"), sizeof(bus::SegmentHeader) + 64);

  Result list = tidal({"topic", "list"});
  EXPECT_EQ(list.exit_code, 0) << list.output;
  EXPECT_TRUE(contains(list.output, "not a Tidal segment")) << list.output;
  EXPECT_TRUE(contains(list.output, "truncated")) << list.output;

  Result echo = tidal({"topic", "echo", "/station/clock", "-n", "1"});
  EXPECT_EQ(echo.exit_code, 1);
  EXPECT_TRUE(contains(echo.output, foreign)) << echo.output;

  Result pub = tidal({"topic", "pub", "/station/clock", "Clock", "{}", "-n", "1"});
  EXPECT_EQ(pub.exit_code, 1);
  EXPECT_TRUE(contains(pub.output, "it is not Tidal's: remove it if nothing else uses it"))
      << pub.output;

  Result found = tidal({"doctor", "--json"});
  EXPECT_EQ(found.exit_code, 1);
  const std::size_t array = found.output.find('[');  // stderr's summary line may come first
  ASSERT_NE(array, std::string::npos) << found.output;
  auto findings =
      nlohmann::json::parse(found.output.substr(array, found.output.find('\n', array) - array));
  int ours = 0;
  for (const auto& f : findings)
    if (f["path"] == foreign || f["path"] == bus::segment_path("/cut")) ++ours;
  EXPECT_EQ(ours, 2) << found.output;

  // Tidal's own damaged file goes; a file that is not Tidal's is only reported, and does not
  // make the doctor fail.
  Result cleaned = tidal({"doctor", "--clean"});
  EXPECT_EQ(cleaned.exit_code, 0) << cleaned.output;
  EXPECT_TRUE(contains(cleaned.output, "removed " + bus::segment_path("/cut"))) << cleaned.output;
  EXPECT_TRUE(contains(cleaned.output, "foreign " + foreign)) << cleaned.output;
  EXPECT_TRUE(std::filesystem::exists(foreign)) << cleaned.output;
  EXPECT_FALSE(std::filesystem::exists(bus::segment_path("/cut"))) << cleaned.output;
  std::filesystem::remove(foreign);
}

TEST_F(TidalTool, DoctorFreesADeadReadersBorrowsInALiveTopicAndSaysSo) {
  bus::Publisher<msg::Clock> alive{"/alive", {.slots = 3}};
  alive.publish(msg::Clock{});
  const pid_t reader = ::fork();
  if (reader == 0) {
    static bus::Subscriber<msg::Clock> subscriber{"/alive"};
    static auto held = subscriber.latest();
    ::raise(SIGSTOP);
    ::_exit(0);
  }
  ::waitpid(reader, nullptr, WUNTRACED);
  ::kill(reader, SIGKILL);
  ::waitpid(reader, nullptr, 0);

  Result found = tidal({"doctor"});
  EXPECT_EQ(found.exit_code, 1) << found.output;
  EXPECT_TRUE(contains(found.output, "1 reader(s) gone")) << found.output;
  Result cleaned = tidal({"doctor", "--clean"});
  EXPECT_EQ(cleaned.exit_code, 0) << cleaned.output;
  EXPECT_TRUE(contains(cleaned.output, "cleared " + bus::segment_path("/alive"))) << cleaned.output;
  EXPECT_FALSE(contains(cleaned.output, "removed")) << cleaned.output;
  EXPECT_TRUE(std::filesystem::exists(bus::segment_path("/alive")));
  EXPECT_EQ(bus::inspect_segment(bus::segment_path("/alive")).readers, 0u);
}

TEST_F(TidalTool, DoctorLeavesFoldersAndOtherDomainsAlone) {
  const std::string folder = bus::segment_path("/some/folder");
  std::filesystem::create_directory(folder);
  ChildProcess other_domain({"/usr/bin/env", "TIDAL_DOMAIN=" + domain_ + "-other", kTidal, "topic",
                             "pub", "/elsewhere", "Clock", "{}", "--rate", "100"});
  ::setenv("TIDAL_DOMAIN", (domain_ + "-other").c_str(), 1);
  bus::Subscriber<msg::Clock> reader{"/elsewhere"};
  ASSERT_EQ(reader.wait(20s), bus::WaitResult::Ready);
  ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
  other_domain.signal(SIGKILL);
  other_domain.wait();

  Result first = tidal({"doctor", "--clean"});
  Result second = tidal({"doctor", "--clean"});
  EXPECT_EQ(second.exit_code, 0) << second.output;
  EXPECT_TRUE(std::filesystem::is_directory(folder)) << first.output;
  EXPECT_TRUE(contains(second.output, "foreign " + folder)) << second.output;
  // Another domain's dead publisher is not this domain's business.
  const std::string elsewhere = bus::segment_path("/elsewhere", domain_ + "-other");
  EXPECT_TRUE(std::filesystem::exists(elsewhere)) << first.output;
  ::setenv("TIDAL_DOMAIN", (domain_ + "-other").c_str(), 1);
  Result there = tidal({"doctor", "--clean"});
  ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
  EXPECT_FALSE(std::filesystem::exists(elsewhere)) << there.output;
  std::filesystem::remove(folder);
}

TEST_F(TidalTool, DoctorRemovesTheSegmentOfAKilledPublisherButNotALiveOne) {
  bus::Publisher<msg::Clock> alive{"/alive"};
  ChildProcess doomed({kTidal, "topic", "pub", "/doomed", "Clock", "{}", "--rate", "100"});
  bus::Subscriber<msg::Clock> reader{"/doomed"};
  ASSERT_EQ(reader.wait(20s), bus::WaitResult::Ready);
  doomed.signal(SIGKILL);
  doomed.wait();
  ASSERT_TRUE(std::filesystem::exists(bus::segment_path("/doomed")));

  Result found = tidal({"doctor"});
  EXPECT_EQ(found.exit_code, 1);
  EXPECT_TRUE(contains(found.output, "/doomed")) << found.output;
  EXPECT_FALSE(contains(found.output, "/alive")) << found.output;

  Result cleaned = tidal({"doctor", "--clean"});
  EXPECT_FALSE(std::filesystem::exists(bus::segment_path("/doomed"))) << cleaned.output;
  EXPECT_TRUE(std::filesystem::exists(bus::segment_path("/alive")));
  EXPECT_FALSE(reader.latest());  // the removed topic is gone for its readers too
}

}  // namespace
}  // namespace tidal
