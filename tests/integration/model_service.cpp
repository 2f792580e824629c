// tidal-model as a real process on a private TIDAL_DOMAIN: surrogate samples published here,
// motion fields read back and checked against the model evaluated here.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/model_info.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/model/model_service.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"
#include "support/known_model.hpp"
#include "volume/patient.hpp"

namespace tidal::services::model {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;

const std::string kModelExe = TIDAL_MODEL_EXE;

// 12×10×8 voxels turned 90° about z (i along +y, j along -x), so that a transposed direction
// or swapped axes show in the messages.
volume::Geometry test_grid() {
  volume::Geometry g;
  g.size = {12, 10, 8};
  g.spacing_mm = {1.5, 2.0, 2.5};
  g.origin_mm = {-40.0, 12.5, 3.0};
  g.direction = glm::dmat3(glm::dvec3(0, 1, 0), glm::dvec3(-1, 0, 0), glm::dvec3(0, 0, 1));
  return g;
}

using testing::a1_at;
using testing::a2_at;
using testing::a3_at;

constexpr double kVolumeMin = 0, kVolumeMax = 800, kFlowMin = -600, kFlowMax = 900;

volume::PatientPackage package_on(const volume::Geometry& g, bool with_model) {
  volume::PatientPackage patient = testing::known_model_package(g, with_model);
  if (with_model) patient.meta.phase_count = 14;
  patient.meta.volume_min_ml = kVolumeMin;
  patient.meta.volume_max_ml = kVolumeMax;
  patient.meta.flow_min_ml_s = kFlowMin;
  patient.meta.flow_max_ml_s = kFlowMax;
  patient.meta.reference_phase = 3;
  patient.meta.provenance = "model service integration test";
  return patient;
}

class ModelServiceProcess : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() / fmt::format("tidal-model-test-{}", domain_);
    std::filesystem::create_directories(folder_);
  }
  void TearDown() override {
    std::filesystem::remove_all(folder_);
    PrivateDomain::TearDown();
  }
  std::string write_package(const std::string& name, bool with_model = true) {
    const std::string path = (folder_ / name).string();
    volume::write_patient(path, package_on(test_grid(), with_model));
    return path;
  }
  std::filesystem::path folder_;
};

// Starts tidal-model and waits for it to say it is ready (its topics exist then).
std::unique_ptr<ChildProcess> start_service(std::vector<std::string> args) {
  args.insert(args.begin(), kModelExe);
  auto service = std::make_unique<ChildProcess>(args);
  while (auto line = service->read_line()) {
    if (line->starts_with("tidal-model: ready")) return service;
  }
  ADD_FAILURE() << "tidal-model did not get ready";
  return service;
}

std::uint64_t publish(bus::Publisher<msg::SurrogateSample>& surrogate, std::uint64_t seq,
                      double volume_ml, double flow_ml_s, std::uint32_t quality = 0) {
  msg::SurrogateSample sample;
  sample.quality = quality;
  sample.header.seq = seq;
  sample.header.stamp_ns = 1'700'000'000'000'000'000ull + seq * 1000;
  sample.volume_ml = volume_ml;
  sample.flow_ml_s = flow_ml_s;
  sample.source = "test";
  return surrogate.publish(sample);
}

bus::Sample<msg::MotionField> next_field(bus::Subscriber<msg::MotionField>& fields,
                                         std::chrono::milliseconds timeout = 10s) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (auto field = fields.next()) return field;
    fields.wait(deadline - std::chrono::steady_clock::now());
  }
  return {};
}

// The field the service must publish for (v, v'), by the same code path: equal bit for bit.
std::vector<float> expected_field(const motion::RegressionModel& model, double v, double dv) {
  std::vector<float> out(3 * model.voxel_count());
  tidal::ThreadTeam one(1);
  EXPECT_EQ(model.evaluate_into({v, dv}, out, one), motion::EvaluateStatus::ok);
  return out;
}

void expect_matches(const msg::MotionField& field, const motion::RegressionModel& model, double v,
                    double dv) {
  ASSERT_EQ(field.displacement_mm.size(), 3 * model.voxel_count());
  const std::vector<float> expected = expected_field(model, v, dv);
  EXPECT_EQ(std::memcmp(field.displacement_mm.data(), expected.data(), expected.size() * 4), 0)
      << "field for v = " << v << ", v' = " << dv << " differs from the model";
}

TEST_F(ModelServiceProcess, PublishesTheModelsFieldForEverySurrogateSample) {
  const std::string patient = write_package("patient.vdb");
  bus::Subscriber<msg::MotionField> fields{"/model/field"};
  bus::Subscriber<msg::ModelInfo> infos{"/model/info"};
  auto service = start_service({"--patient", patient, "--threads", "2"});
  const LoadedModel loaded = load_model(patient);

  ASSERT_EQ(infos.wait(5s), bus::WaitResult::Ready);
  const auto info = infos.latest();
  ASSERT_TRUE(info);
  EXPECT_EQ(info->patient.view(), "patient.vdb");
  EXPECT_EQ(info->model_hash, model_hash(loaded.model));
  EXPECT_EQ(info->size, (std::array<std::uint32_t, 3>{12, 10, 8}));
  EXPECT_EQ(info->spacing_mm, (std::array<double, 3>{1.5, 2.0, 2.5}));
  EXPECT_EQ(info->origin_mm, (std::array<double, 3>{-40.0, 12.5, 3.0}));
  EXPECT_EQ(info->direction, (std::array<double, 9>{0, -1, 0, 1, 0, 0, 0, 0, 1}));
  EXPECT_EQ(info->volume_min_ml, kVolumeMin);
  EXPECT_EQ(info->volume_max_ml, kVolumeMax);
  EXPECT_EQ(info->flow_min_ml_s, kFlowMin);
  EXPECT_EQ(info->flow_max_ml_s, kFlowMax);
  EXPECT_EQ(info->reference_phase, 3u);
  EXPECT_EQ(info->phase_count, 14u);

  bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  using Sample = msg::SurrogateSample;
  struct Case {
    double v, dv;
    bool extrapolated;
    std::uint32_t quality = 0;
    bool held = false;  // FLAG_SURROGATE_HELD expected
  };
  const Case cases[] = {
      {0, 0, false},
      {400.25, -120.5, false},
      {800, 900, false},
      {812.5, 10, true},
      {300, -650, true},
      {-1, 0, true},
      {400.25, -120.5, false, Sample::QUALITY_STALE, true},
      {400.25, -120.5, false, Sample::QUALITY_DEVICE_ERROR | Sample::QUALITY_STALE, true},
      {500, 0, false, Sample::QUALITY_OUT_OF_RANGE, true},
      {500, 0, false, Sample::QUALITY_DRIFT_CORRECTED, false}};
  for (std::size_t n = 0; n < std::size(cases); ++n)
    publish(surrogate, 100 + n, cases[n].v, cases[n].dv, cases[n].quality);

  for (std::size_t n = 0; n < std::size(cases); ++n) {
    const auto field = next_field(fields);
    ASSERT_TRUE(field) << "no field for sample " << n;
    EXPECT_EQ(field->header.seq, n + 1);
    EXPECT_EQ(field->header.stamp_ns, 1'700'000'000'000'000'000ull + (100 + n) * 1000);
    EXPECT_EQ(field->surrogate_seq, 100 + n);
    EXPECT_EQ(field->model_hash, info->model_hash);
    EXPECT_EQ(field->volume_ml, cases[n].v);
    EXPECT_EQ(field->flow_ml_s, cases[n].dv);
    EXPECT_EQ((field->flags & msg::MotionField::FLAG_EXTRAPOLATED) != 0, cases[n].extrapolated)
        << "v = " << cases[n].v << ", v' = " << cases[n].dv;
    EXPECT_EQ((field->flags & msg::MotionField::FLAG_SURROGATE_HELD) != 0, cases[n].held)
        << "quality " << cases[n].quality;
    EXPECT_EQ(field->size, info->size);
    EXPECT_EQ(field->spacing_mm, info->spacing_mm);
    EXPECT_EQ(field->origin_mm, info->origin_mm);
    EXPECT_EQ(field->direction, info->direction);
    expect_matches(*field, loaded.model, cases[n].v, cases[n].dv);
    // And against eq. 2 from the known coefficients, independently of the library.
    const volume::Geometry g = test_grid();
    for (int k = 0; k < g.size.z; k += 3)
      for (int j = 0; j < g.size.y; j += 3)
        for (int i = 0; i < g.size.x; i += 3) {
          const glm::dvec3 u = glm::dvec3(a1_at(i, j, k)) * cases[n].v +
                               glm::dvec3(a2_at(i, j, k)) * cases[n].dv +
                               glm::dvec3(a3_at(i, j, k));
          const float* got = field->displacement_mm.data() + 3 * g.index(i, j, k);
          for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], u[c], 1e-4 * (1 + std::abs(u[c])));
        }
  }

  service->signal(SIGINT);
  EXPECT_EQ(service->wait(), 0);
}

TEST_F(ModelServiceProcess, NeverPublishesAFieldForANonFiniteSample) {
  const std::string patient = write_package("patient.vdb");
  bus::Subscriber<msg::MotionField> fields{"/model/field"};
  auto service = start_service({"--patient", patient});
  bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  publish(surrogate, 1, std::numeric_limits<double>::quiet_NaN(), 0);
  publish(surrogate, 2, 100, std::numeric_limits<double>::infinity());
  // Finite, but not as a float: every value of its field would be infinite or NaN.
  publish(surrogate, 3, 1e39, 0);
  publish(surrogate, 4, 250, 40);

  const auto field = next_field(fields);
  ASSERT_TRUE(field);
  EXPECT_EQ(field->surrogate_seq, 4u);
  EXPECT_EQ(field->header.seq, 1u);
  expect_matches(*field, load_model(patient).model, 250, 40);
  EXPECT_FALSE(next_field(fields, 300ms)) << "a field for a non-finite sample";

  service->signal(SIGTERM);
  EXPECT_EQ(service->wait(), 0);
}

// The launcher or `tidal-model … 2>&1 | head -1` goes away: the service logs on into nothing,
// and goes on making fields.
TEST_F(ModelServiceProcess, GoesOnWhenTheReaderOfItsLogGoesAway) {
  const std::string patient = write_package("patient.vdb");
  bus::Subscriber<msg::MotionField> fields{"/model/field"};
  auto service = std::make_unique<ChildProcess>(
      std::vector<std::string>{kModelExe, "--patient", patient}, ChildProcess::Stderr::IntoStdout);
  ASSERT_TRUE(service->read_line());  // "ready": its topics exist
  service->close_output();
  bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  for (std::uint64_t seq = 1; seq <= 20; ++seq)  // each logs a line
    publish(surrogate, seq, std::numeric_limits<double>::quiet_NaN(), 0);
  publish(surrogate, 21, 250, 40);
  const auto field = next_field(fields);
  ASSERT_TRUE(field) << "tidal-model died with its log's reader";
  EXPECT_EQ(field->surrogate_seq, 21u);
  service->signal(SIGINT);
  EXPECT_EQ(service->wait(), 0);  // its summary line, too, goes nowhere without harm
}

// `tidal topic pub … -n 1` before the service has started: the service still gets the sample
// (the publisher keeps the topic until a reader came), every time.
TEST_F(ModelServiceProcess, ASurrogatePublishedOnceBeforeTheServiceStartsMakesAField) {
  const std::string patient = write_package("patient.vdb");
  for (int attempt = 1; attempt <= 3; ++attempt) {
    bus::Subscriber<msg::MotionField> fields{"/model/field"};
    const double volume_ml = 100.0 * attempt;
    ChildProcess once({TIDAL_EXE, "topic", "pub", "/breathing/surrogate", "SurrogateSample",
                       fmt::format(R"({{"volume_ml": {}, "flow_ml_s": 5}})", volume_ml), "-n",
                       "1"});
    auto service = start_service({"--patient", patient});
    const auto field = next_field(fields, 20s);
    ASSERT_TRUE(field) << "attempt " << attempt << ": the one-shot sample was missed";
    EXPECT_EQ(field->volume_ml, volume_ml);
    EXPECT_EQ(once.wait(), 0);
    service->signal(SIGINT);
    EXPECT_EQ(service->wait(), 0);
  }
}

// Every value of a field is at most a1·|v| + a2·|v'| + a3 (largest components): a sample is
// refused when that bound overflows float, and only then, at no cost per voxel.
TEST(CoefficientBounds, AreTheLargestComponentsAndBoundEveryField) {
  const volume::PatientPackage package = package_on(test_grid(), true);
  const motion::RegressionModel model =
      motion::RegressionModel::from_fields(*package.a1, *package.a2, *package.a3, {});
  const CoefficientBounds bounds = coefficient_bounds(model);
  const glm::ivec3 n = test_grid().size;
  EXPECT_FLOAT_EQ(bounds.a1, std::max({0.01f * (n.x - 1), 0.02f * (n.y - 1), 0.005f * n.z}));
  EXPECT_FLOAT_EQ(bounds.a2,
                  std::max({0.001f * (n.y + n.z - 2), 0.002f * (n.x - 1), 0.003f * (n.z - 1)}));
  EXPECT_FLOAT_EQ(bounds.a3,
                  std::max({0.5f * (n.z - 1) - 1, 0.25f * (n.x - 1), 0.125f * (n.x + n.y - 2)}));
  EXPECT_TRUE(bounds.finite_field({800, 900}));
  EXPECT_TRUE(bounds.finite_field({-3e38, 3e38}));
  EXPECT_FALSE(bounds.finite_field({1e39, 0}));
  EXPECT_FALSE(bounds.finite_field({0, -1e39}));
  EXPECT_FALSE(bounds.finite_field({std::numeric_limits<double>::quiet_NaN(), 0}));

  // Coefficients of 100 mm/ml: 1e37 ml is a float, but its field is not.
  volume::DisplacementField big(test_grid());
  for (glm::vec3& a : big.voxels) a = glm::vec3(100);
  const volume::DisplacementField zero(test_grid());
  const motion::RegressionModel steep = motion::RegressionModel::from_fields(big, zero, zero, {});
  EXPECT_FALSE(coefficient_bounds(steep).finite_field({1e37, 0}));
  EXPECT_TRUE(coefficient_bounds(steep).finite_field({1e35, 0}));
  std::vector<float> out(3 * steep.voxel_count());
  ThreadTeam one(1);
  ASSERT_EQ(steep.evaluate_into({1e37, 0}, out, one), motion::EvaluateStatus::ok);
  EXPECT_TRUE(std::isinf(out[0])) << "the bound refuses a field that would be finite";
  ASSERT_EQ(steep.evaluate_into({1e35, 0}, out, one), motion::EvaluateStatus::ok);
  EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float x) { return std::isfinite(x); }));

  volume::DisplacementField broken = zero;
  broken.voxels[5].y = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(coefficient_bounds(motion::RegressionModel::from_fields(big, broken, zero, {})),
               ModelServiceError);
}

TEST_F(ModelServiceProcess, KeepsTheLastFieldAndFollowsARestartedSurrogate) {
  const std::string patient = write_package("patient.vdb");
  const LoadedModel loaded = load_model(patient);
  bus::Subscriber<msg::MotionField> fields{"/model/field"};
  auto service = start_service({"--patient", patient});
  {
    bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
    publish(surrogate, 1, 120, 5);
    ASSERT_TRUE(next_field(fields));
  }  // the surrogate's publisher goes away, its topic with it

  std::this_thread::sleep_for(300ms);
  {
    const auto last = fields.latest();
    ASSERT_TRUE(last) << "the last field is gone with the surrogate";
    EXPECT_EQ(last->volume_ml, 120);
  }

  bus::Publisher<msg::SurrogateSample> restarted{"/breathing/surrogate"};
  publish(restarted, 1, 640, -30);
  const auto field = next_field(fields);
  ASSERT_TRUE(field) << "no field after the surrogate came back";
  EXPECT_EQ(field->volume_ml, 640);
  EXPECT_EQ(field->header.seq, 2u);
  expect_matches(*field, loaded.model, 640, -30);

  service->signal(SIGINT);
  EXPECT_EQ(service->wait(), 0);
}

TEST_F(ModelServiceProcess, CoarserGridResamplesTheCoefficientsOnce) {
  const std::string patient = write_package("patient.vdb");
  bus::Subscriber<msg::MotionField> fields{"/model/field"};
  auto service = start_service({"--patient", patient, "--grid", "6"});
  bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  publish(surrogate, 1, 333, 44);

  const auto field = next_field(fields);
  ASSERT_TRUE(field);
  const LoadedModel coarse = load_model(patient, 6);
  EXPECT_EQ(field->size, (std::array<std::uint32_t, 3>{6, 6, 6}));
  EXPECT_EQ(field->model_hash, model_hash(coarse.model));

  // Independently of the library: the same box (12 × 1.5 mm is 6 × 3 mm, 10 × 2 mm is
  // 6 × 3.33 mm, ...), coarse voxel c at fine index (c + ½)·fine/coarse − ½, and there the
  // fine coefficients interpolated trilinearly, by hand, from their closed form.
  const volume::Geometry fine = test_grid();
  const glm::dvec3 fine_index_of_first = (glm::dvec3(0.5) * glm::dvec3(fine.size)) / 6.0 - 0.5;
  glm::dvec3 first_xyz = fine.origin_mm;
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(field->spacing_mm[axis], fine.spacing_mm[axis] * fine.size[axis] / 6, 1e-12);
    first_xyz += fine.direction[axis] * (fine_index_of_first[axis] * fine.spacing_mm[axis]);
  }
  for (int axis = 0; axis < 3; ++axis)
    EXPECT_NEAR(field->origin_mm[axis], first_xyz[axis], 1e-9) << "axis " << axis;
  const auto model_at = [](int i, int j, int k) {
    return glm::dvec3(a1_at(i, j, k)) * 333.0 + glm::dvec3(a2_at(i, j, k)) * 44.0 +
           glm::dvec3(a3_at(i, j, k));
  };
  std::size_t compared = 0;
  for (int ck = 0; ck < 6; ++ck)
    for (int cj = 0; cj < 6; ++cj)
      for (int ci = 0; ci < 6; ++ci) {
        const glm::dvec3 at = (glm::dvec3(ci, cj, ck) + 0.5) * glm::dvec3(fine.size) / 6.0 - 0.5;
        const glm::ivec3 low = glm::ivec3(glm::floor(at));
        const glm::dvec3 t = at - glm::dvec3(low);
        glm::dvec3 expected(0);
        for (int corner = 0; corner < 8; ++corner) {
          const glm::ivec3 step(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
          const glm::dvec3 weight = glm::mix(1.0 - t, t, glm::dvec3(step));
          const glm::ivec3 ijk = low + step;
          expected += weight.x * weight.y * weight.z * model_at(ijk.x, ijk.y, ijk.z);
        }
        const float* got = field->displacement_mm.data() + 3 * (ci + 6 * (cj + 6 * ck));
        for (int c = 0; c < 3; ++c)
          EXPECT_NEAR(got[c], expected[c], 1e-4 * (1 + std::abs(expected[c])))
              << "coarse voxel " << ci << "," << cj << "," << ck << " component " << c;
        ++compared;
      }
  EXPECT_EQ(compared, 216u);

  service->signal(SIGINT);
  EXPECT_EQ(service->wait(), 0);
}

TEST_F(ModelServiceProcess, ReadsAndWritesTheTopicsItIsGiven) {
  const std::string patient = write_package("patient.vdb");
  bus::Subscriber<msg::MotionField> fields{"/left/field"};
  bus::Subscriber<msg::ModelInfo> infos{"/left/info"};
  auto service = start_service({"--patient", patient, "--surrogate-topic", "/sim/surrogate",
                                "--field-topic", "/left/field", "--info-topic", "/left/info"});
  ASSERT_EQ(infos.wait(5s), bus::WaitResult::Ready);
  bus::Publisher<msg::SurrogateSample> surrogate{"/sim/surrogate"};
  publish(surrogate, 7, 210, -15);
  const auto field = next_field(fields);
  ASSERT_TRUE(field);
  EXPECT_EQ(field->surrogate_seq, 7u);
  expect_matches(*field, load_model(patient).model, 210, -15);

  service->signal(SIGINT);
  EXPECT_EQ(service->wait(), 0);
}

TEST_F(ModelServiceProcess, RefusesAMissingPackageWithExit1) {
  const auto result = testing::run({kModelExe, "--patient", (folder_ / "missing.vdb").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(testing::contains(result.output, "cannot load the patient package")) << result.output;
}

// A package damaged on disk (here the byte at 5000 flipped) is refused before it is parsed:
// exit 1 with one line naming the file, never a crash or a different patient.
TEST_F(ModelServiceProcess, RefusesADamagedPackageWithExit1) {
  const std::string patient = write_package("patient.vdb");
  std::string bytes;
  {
    std::ifstream in(patient, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  ASSERT_GT(bytes.size(), 5001u);
  bytes[5000] ^= 0x5a;
  bytes[5001] ^= 0x01;
  std::ofstream(patient, std::ios::binary | std::ios::trunc) << bytes;
  const auto result = testing::run({kModelExe, "--patient", patient});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(result.output.starts_with("tidal-model: cannot load the patient package "))
      << result.output;
  EXPECT_TRUE(testing::contains(result.output, patient + ": it fails its integrity check"))
      << result.output;
  EXPECT_EQ(std::count(result.output.begin(), result.output.end(), '\n'), 1) << result.output;
}

TEST_F(ModelServiceProcess, RefusesAPackageWithoutAModelWithExit1) {
  const std::string patient = write_package("ct-only.vdb", false);
  const auto result = testing::run({kModelExe, "--patient", patient});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(testing::contains(result.output, "holds no motion model")) << result.output;
  EXPECT_TRUE(testing::contains(result.output, "tidal model fit")) << result.output;
}

TEST_F(ModelServiceProcess, RefusesAGridThatIsNotCoarserWithExit1) {
  const std::string patient = write_package("patient.vdb");
  const auto result = testing::run({kModelExe, "--patient", patient, "--grid", "12"});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(testing::contains(result.output, "--grid 12 is not coarser")) << result.output;
}

TEST_F(ModelServiceProcess, BadUsageExits2) {
  EXPECT_EQ(testing::run({kModelExe}).exit_code, 2);
  EXPECT_EQ(testing::run({kModelExe, "--patient", "x.vdb", "--grid", "many"}).exit_code, 2);
  // Values that were changed silently (0: the model's grid; 100000 threads: 64) or refused
  // only once the package was read.
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"--grid", "0"}, "--grid"},
      {{"--grid", "1"}, "--grid"},
      {{"--threads", "100000"}, "--threads"},
      {{"--threads", "-1"}, "--threads"},
      {{"--realtime-priority", "100"}, "--realtime-priority"},
      {{"--field-topic", "model/field"}, "--field-topic"},
  };
  const std::string patient = write_package("patient.vdb");
  for (const auto& [flags, flag] : cases) {
    std::vector<std::string> args = {kModelExe, "--patient", patient};
    args.insert(args.end(), flags.begin(), flags.end());
    const testing::Result result = testing::run(args, 5s);
    EXPECT_EQ(result.exit_code, 2) << flags[0] << " " << flags[1] << ": " << result.output;
    EXPECT_TRUE(testing::contains(result.output, flag + ":")) << result.output;
  }
}

TEST_F(ModelServiceProcess, AnInvalidDomainIsRefusedNamingTheVariable) {
  const std::string patient = write_package("patient.vdb");
  ::setenv("TIDAL_DOMAIN", "a/b", 1);
  const testing::Result result = testing::run({kModelExe, "--patient", patient}, 10s);
  ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_TRUE(testing::contains(result.output, "TIDAL_DOMAIN is 'a/b'")) << result.output;
}

// The library on its own: the coarser grid keeps the box.
TEST(CoarserGrid, KeepsTheBoxOfTheFineGrid) {
  const volume::Geometry fine = test_grid();
  const volume::Geometry coarse = coarser_grid(fine, 4);
  EXPECT_EQ(coarse.size, glm::ivec3(4, 4, 4));
  for (int axis = 0; axis < 3; ++axis)
    EXPECT_DOUBLE_EQ(coarse.spacing_mm[axis] * coarse.size[axis],
                     fine.spacing_mm[axis] * fine.size[axis]);
  const glm::dvec3 fine_corner = fine.to_xyz(glm::dvec3(-0.5)),
                   coarse_corner = coarse.to_xyz(glm::dvec3(-0.5));
  for (int axis = 0; axis < 3; ++axis) EXPECT_NEAR(fine_corner[axis], coarse_corner[axis], 1e-12);
}

}  // namespace
}  // namespace tidal::services::model
