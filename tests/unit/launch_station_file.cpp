// Launch files (launch/station_file.cpp): what a file resolves to, and every kind of mistake
// named by file, line, column and key.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <thread>

#include "launch/station.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::launch {
namespace {

class LaunchFile : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& text, const std::string& name = "station.toml") {
    std::ofstream(file(name)) << text;
    return file(name);
  }
  Station load(const std::string& text, const Arguments& given = {}) {
    return load_station(write(text), given, options());
  }
  LoadOptions options() const {
    LoadOptions options;
    options.run_dir = folder_ / "run";
    return options;
  }
  // The message of the LaunchError that loading `text` gives.
  std::string error_of(const std::string& text, const Arguments& given = {}) {
    try {
      load(text, given);
    } catch (const LaunchError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no LaunchError for:\n" << text;
    return {};
  }
  std::string at(int line, int column, const std::string& name = "station.toml") const {
    return path(name) + ":" + std::to_string(line) + ":" + std::to_string(column) + ": ";
  }
};

bool starts(const std::string& text, const std::string& start) {
  return text.starts_with(start);
}
bool has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST_F(LaunchFile, ResolvesArgumentsDefaultsAndTheEnvironment) {
  ::setenv("TIDAL_TEST_HOME", "/lab", 1);
  const Station station = load(R"(
[args]
size = 64
out = "${env:TIDAL_TEST_HOME}/out"
model = "${out}/patient-b.vdb"
[station]
name = "demo"
domain = "lab-${size}"
[[process]]
name = "model"
executable = "sh"
args = ["--patient", "${model}", "--grid", "${size}", 3, "$${literal}", "${env:TIDAL_TEST_UNSET:-x}"]
env = { GRID = "${size}" }
)",
                               {{"size", "32"}});
  ::unsetenv("TIDAL_TEST_HOME");
  EXPECT_EQ(station.name, "demo");
  EXPECT_EQ(station.domain, "lab-32");
  ASSERT_EQ(station.processes.size(), 1u);
  const Process& model = station.processes[0];
  EXPECT_EQ(model.args, (std::vector<std::string>{"--patient", "/lab/out/patient-b.vdb", "--grid",
                                                  "32", "3", "${literal}", "x"}));
  EXPECT_EQ(model.env.at("GRID"), "32");
  EXPECT_EQ(model.program.filename(), "sh");
  EXPECT_TRUE(model.program.is_absolute());
  EXPECT_EQ(station.args.at("run_dir"), (folder_ / "run").string());
  EXPECT_EQ(station.args.at("file_dir"), folder_.string());
}

TEST_F(LaunchFile, ReadsEveryKeyOfAProcess) {
  const Station station = load(R"(
[[process]]
name = "a"
executable = "sh"
ready = "started"
[[process]]
name = "c"
executable = "sh"
ready = "output:listening on"
[[process]]
name = "b"
executable = "sh"
cwd = "."
after = ["a"]
ready = "/model/field"
required = true
respawn = "on-failure"
respawn_delay_s = 0.2
respawn_max_delay_s = 3
respawn_reset_s = 10
max_restarts = 4
sigint_timeout_s = 1.5
sigterm_timeout_s = "2"
remap = { "/breathing/surrogate" = "/replay/surrogate" }
namespace = "/trainee2"
)");
  ASSERT_EQ(station.processes.size(), 3u);
  EXPECT_EQ(station.processes[0].ready, ReadyWhen::Started);
  EXPECT_EQ(station.processes[1].ready, ReadyWhen::Output);
  EXPECT_EQ(station.processes[1].ready_text, "listening on");
  const Process& b = station.processes[2];
  EXPECT_EQ(b.after, std::vector<std::string>{"a"});
  EXPECT_EQ(b.ready, ReadyWhen::Topic);
  EXPECT_EQ(b.ready_topic, "/model/field");
  EXPECT_TRUE(b.required);
  EXPECT_EQ(b.respawn.when, Respawn::OnFailure);
  EXPECT_EQ(b.respawn.delay, Milliseconds(200));
  EXPECT_EQ(b.respawn.max_delay, Milliseconds(3000));
  EXPECT_EQ(b.respawn.stable_after, Milliseconds(10000));
  EXPECT_EQ(b.respawn.max_restarts, 4);
  EXPECT_EQ(b.sigint_timeout, Milliseconds(1500));
  EXPECT_EQ(b.sigterm_timeout, Milliseconds(2000));
  ASSERT_EQ(b.remaps.size(), 1u);
  EXPECT_EQ(b.remaps[0].second, "/replay/surrogate");
  EXPECT_EQ(b.name_space, "/trainee2");
  EXPECT_EQ(start_order(station), (std::vector<std::size_t>{0, 1, 2}));
}

TEST_F(LaunchFile, IfAndUnlessLeaveTablesOutAndAnAfterOnALeftOutProcessIsDropped) {
  const std::string text = R"(
[args]
devices = true
[[process]]
name = "emulator"
executable = "sh"
if = "${devices}"
[[process]]
name = "play"
executable = "sh"
unless = "${devices}"
[[process]]
name = "model"
executable = "sh"
after = ["emulator", "play"]
)";
  const Station with = load(text);
  ASSERT_EQ(with.processes.size(), 2u);
  EXPECT_EQ(with.processes[0].name, "emulator");
  EXPECT_EQ(with.processes[1].after, std::vector<std::string>{"emulator"});
  const Station without = load(text, {{"devices", "false"}});
  ASSERT_EQ(without.processes.size(), 2u);
  EXPECT_EQ(without.processes[0].name, "play");
  EXPECT_EQ(without.processes[1].after, std::vector<std::string>{"play"});
}

TEST_F(LaunchFile, AnIncludeTakesItsOwnArgumentsAndTheIncludersProcessesReplaceItsOwn) {
  write(R"(
[args]
devices = true
out = "out"
[station]
name = "demo"
[[task]]
name = "phantom"
executable = "sh"
args = ["${out}"]
[[process]]
name = "spirometry"
executable = "sh"
args = ["modbus"]
if = "${devices}"
[[process]]
name = "model"
executable = "sh"
args = ["${out}/patient-b.vdb"]
after = ["spirometry"]
)",
        "demo.toml");
  const Station replay = load(R"(
[args]
out = "elsewhere"
[station]
name = "replay"
[[include]]
file = "demo.toml"
args = { devices = false }
[[process]]
name = "model"
executable = "sh"
args = ["replaced"]
[[process]]
name = "play"
executable = "sh"
)");
  EXPECT_EQ(replay.name, "replay");
  ASSERT_EQ(replay.tasks.size(), 1u);
  EXPECT_EQ(replay.tasks[0].args, std::vector<std::string>{"elsewhere"});  // inherited
  ASSERT_EQ(replay.processes.size(), 2u);
  EXPECT_EQ(replay.processes[0].name, "model");
  EXPECT_EQ(replay.processes[0].args, std::vector<std::string>{"replaced"});
  EXPECT_EQ(replay.processes[1].name, "play");
  // The command line's arguments reach every file that declares them, over an include's.
  const Station given = load_station(file("station.toml"), {{"devices", "true"}}, options());
  ASSERT_EQ(given.processes.size(), 3u);
  EXPECT_EQ(given.processes[0].name, "spirometry");
}

TEST_F(LaunchFile, ATaskIsUpToDateWhenWhatItCreatesIsNewerThanItsInputs) {
  const Station station = load(R"(
[[task]]
name = "build"
executable = "sh"
creates = ["${file_dir}/made.vdb"]
inputs = ["${file_dir}/inputs"]
)");
  const Process& task = station.tasks.at(0);
  std::filesystem::create_directories(file("inputs"));
  std::ofstream(file("inputs/ct.nii")) << "ct";
  EXPECT_FALSE(up_to_date(task));  // nothing made yet
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  std::ofstream(file("made.vdb")) << "model";
  EXPECT_TRUE(up_to_date(task));
  std::filesystem::last_write_time(
      file("inputs/ct.nii"),
      std::filesystem::last_write_time(file("made.vdb")) + std::chrono::seconds(1));
  EXPECT_FALSE(up_to_date(task));  // an input changed since
}

TEST_F(LaunchFile, DescribeIsALaunchFileOfTheResolvedStation) {
  const Station station = load(R"(
[args]
grid = 32
[[process]]
name = "model"
executable = "sh"
args = ["--grid", "${grid}"]
respawn = "always"
respawn_delay_s = 0.1
)");
  const std::string text = describe(station);
  EXPECT_TRUE(has(text, "'--grid', '32'")) << text;
  EXPECT_TRUE(has(text, "respawn_delay_s = 0.1\n")) << text;
  // What it prints loads again to the same station.
  const std::filesystem::path again = write(text.substr(text.find('\n') + 1), "again.toml");
  EXPECT_NO_THROW(load_station(again, {}, options())) << text;
}

TEST_F(LaunchFile, SyntaxErrorsNameTheLineAndColumn) {
  EXPECT_TRUE(starts(error_of("[[process]]\nname = \"a\nexecutable = \"sh\"\n"), at(2, 10)))
      << error_of("[[process]]\nname = \"a\nexecutable = \"sh\"\n");
}

TEST_F(LaunchFile, UnknownKeysAreNamedWithThoseThatExist) {
  const std::string error =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nrespwn = \"always\"\n");
  EXPECT_TRUE(starts(error, at(4, 1))) << error;
  EXPECT_TRUE(has(error, "key \"respwn\" is unknown")) << error;
  EXPECT_TRUE(has(error, "respawn")) << error;
  EXPECT_TRUE(starts(error_of("[stations]\nname = \"a\"\n"), at(1, 2))) << error_of("[stations]\n");
}

TEST_F(LaunchFile, WrongTypesAreNamed) {
  const std::string error = error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nafter = 3\n");
  EXPECT_TRUE(starts(error, at(4, 9))) << error;
  EXPECT_TRUE(has(error, "key \"after\" must be an array of strings, not an integer")) << error;
  const std::string timeout =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nsigint_timeout_s = \"soon\"\n");
  EXPECT_TRUE(starts(timeout, at(4, 20))) << timeout;
  EXPECT_TRUE(has(timeout, "give a number")) << timeout;
  const std::string respawn =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nrespawn = \"sometimes\"\n");
  EXPECT_TRUE(has(respawn, "give \"never\", \"on-failure\" or \"always\"")) << respawn;
  const std::string condition =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nif = \"maybe\"\n");
  EXPECT_TRUE(starts(condition, at(4, 6))) << condition;
}

TEST_F(LaunchFile, AMissingExecutableIsNamed) {
  const std::string error =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"tidal-nonexistent\"\n");
  EXPECT_TRUE(starts(error, at(3, 14))) << error;
  EXPECT_TRUE(has(error, "key \"executable\" is \"tidal-nonexistent\", which is in neither"))
      << error;
  const std::string path = error_of("[[process]]\nname = \"a\"\nexecutable = \"./gone.sh\"\n");
  EXPECT_TRUE(has(path, "not an executable file")) << path;
}

TEST_F(LaunchFile, AnAfterThatNamesNoProcessIsNamed) {
  const std::string error =
      error_of("[[process]]\nname = \"model\"\nexecutable = \"sh\"\nafter = [\"spirometr\"]\n");
  EXPECT_TRUE(starts(error, at(4, 9))) << error;
  EXPECT_TRUE(has(error, "names \"spirometr\", which is no process (processes: model)")) << error;
}

TEST_F(LaunchFile, ACycleOfAfterIsNamed) {
  const std::string error = error_of(R"([[process]]
name = "a"
executable = "sh"
after = ["c"]
[[process]]
name = "b"
executable = "sh"
after = ["a"]
[[process]]
name = "c"
executable = "sh"
after = ["b"]
)");
  EXPECT_TRUE(has(error, "makes a cycle: a → c → b → a")) << error;
  EXPECT_TRUE(starts(error, at(4, 9)) || starts(error, at(8, 9)) || starts(error, at(12, 9)))
      << error;
}

TEST_F(LaunchFile, AnArgumentNeverGivenIsNamed) {
  const std::string undeclared =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nargs = [\"${port}\"]\n");
  EXPECT_TRUE(starts(undeclared, at(4, 8))) << undeclared;
  EXPECT_TRUE(has(undeclared, "${port}: no argument 'port'")) << undeclared;
  const std::string no_default = error_of("[args]\nport = { doc = \"the device's TCP port\" }\n");
  EXPECT_TRUE(starts(no_default, at(2, 1))) << no_default;
  EXPECT_TRUE(has(no_default, "has no default and was not given: give port=VALUE")) << no_default;
  EXPECT_NO_THROW(load("[args]\nport = { doc = \"the port\" }\n", {{"port", "502"}}));
  const std::string unset =
      error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\ncwd = \"${env:TIDAL_UNSET_X}\"\n");
  EXPECT_TRUE(has(unset, "TIDAL_UNSET_X is not set")) << unset;
  const std::string stray = error_of("[args]\nsize = 1\n", {{"sise", "2"}});
  EXPECT_TRUE(has(stray, "argument 'sise' is given but no [args] declares it (declared: size)"))
      << stray;
}

TEST_F(LaunchFile, TwoProcessesOfOneNameAndBadNamesAreRefused) {
  const std::string twice = error_of(
      "[[process]]\nname = \"a\"\nexecutable = \"sh\"\n[[process]]\nname = \"a\"\nexecutable = "
      "\"sh\"\n");
  EXPECT_TRUE(starts(twice, at(5, 8))) << twice;
  EXPECT_TRUE(has(twice, "give each its own name")) << twice;
  EXPECT_TRUE(has(error_of("[[process]]\nname = \"a b\"\nexecutable = \"sh\"\n"), "1 to 32"));
  EXPECT_TRUE(has(error_of("[[process]]\nexecutable = \"sh\"\n"), "key \"name\" is missing"));
}

TEST_F(LaunchFile, BadRemapsReadyTopicsAndIncludesAreNamed) {
  EXPECT_TRUE(has(error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nremap = { \"/a\" = "
                           "\"b\" }\n"),
                  "key \"remap\" names \"b\""));
  EXPECT_TRUE(has(error_of("[[process]]\nname = \"a\"\nexecutable = \"sh\"\nready = \"soon\"\n"),
                  "give \"first-sample\", a topic"));
  const std::string missing = error_of("[[include]]\nfile = \"gone.toml\"\n");
  EXPECT_TRUE(starts(missing, at(2, 8))) << missing;
  write("[[include]]\nfile = \"station.toml\"\n", "loop.toml");
  const std::string loop = error_of("[[include]]\nfile = \"loop.toml\"\n");
  EXPECT_TRUE(has(loop, "includes itself")) << loop;
}

TEST_F(LaunchFile, ArgumentsOnTheCommandLineAreNameEqualsValue) {
  EXPECT_EQ(parse_argument("size=64"), (std::pair<std::string, std::string>{"size", "64"}));
  EXPECT_EQ(parse_argument("x="), (std::pair<std::string, std::string>{"x", ""}));
  EXPECT_THROW(parse_argument("size"), LaunchError);
  EXPECT_THROW(parse_argument("=64"), LaunchError);
}

}  // namespace
}  // namespace tidal::launch
