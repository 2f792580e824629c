// tidal-model: the model service. Flags, signals and wiring; the logic is model_service.cpp.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <exception>

#include "base/parallel.hpp"
#include "program/flags.hpp"
#include "program/output.hpp"
#include "services/model/model_service.hpp"

namespace {
std::atomic<bool> stop_requested{false};
}  // namespace

int main(int argc, char** argv) {
  using tidal::services::model::ModelService;
  using tidal::services::model::ModelServiceOptions;
  namespace program = tidal::program;
  program::survive_lost_readers();  // a launcher or `| head` that goes away must not stop us

  ModelServiceOptions options;
  CLI::App app{"tidal-model: turns /breathing/surrogate samples into /model/field motion fields",
               "tidal-model"};
  app.add_option("--patient", options.patient, "patient package (.vdb) with a motion model")
      ->required();
  app.add_option("--grid", options.grid,
                 "voxels per axis of the published field, coarser than the model's (default: "
                 "the model's grid)")
      ->check(program::integer_in(2, 65536));
  app.add_option("--surrogate-topic", options.surrogate_topic, "SurrogateSample topic to read")
      ->check(program::topic_name())
      ->capture_default_str();
  app.add_option("--field-topic", options.field_topic, "MotionField topic to publish")
      ->check(program::topic_name())
      ->capture_default_str();
  app.add_option("--info-topic", options.info_topic, "ModelInfo topic to publish (latched)")
      ->check(program::topic_name())
      ->capture_default_str();
  app.add_option("--threads", options.threads, "evaluation threads (0: one per core)")
      ->check(program::integer_in(0, tidal::kMaxThreads))
      ->capture_default_str();
  app.add_option("--realtime-priority", options.realtime_priority,
                 "SCHED_FIFO priority 1..99 for the service and its evaluation threads, so that "
                 "other work on the machine does not delay a field (default 0: normal)")
      ->check(program::integer_in(0, 99));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  }

  // Handlers only set a flag: the service's wait wakes at least every 100 ms to see it.
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    if (options.realtime_priority > 0)
      if (const std::string problem = tidal::set_realtime_priority(options.realtime_priority);
          !problem.empty())
        fmt::print(stderr, "tidal-model: warning: {}; running at normal priority\n", problem);
    ModelService service(options);
    if (!service.realtime_problem().empty())
      fmt::print(stderr, "tidal-model: warning: evaluation threads: {}\n",
                 service.realtime_problem());
    const auto size = service.model().grid().size;
    fmt::print("tidal-model: ready, {}×{}×{} field on {}, model hash {:016x}\n", size.x, size.y,
               size.z, options.field_topic, service.hash());
    std::fflush(stdout);
    service.run(stop_requested);
    const auto& counters = service.counters();
    fmt::print(stderr,
               "tidal-model: stopped after {} fields ({} extrapolated, {} on held surrogate "
               "values); skipped {} samples whose field would not be finite and {} for want of "
               "a free slot; {} samples missed\n",
               counters.fields_published, counters.extrapolated, counters.surrogate_held,
               counters.skipped_not_finite, counters.skipped_no_slot, counters.missed);
    return 0;
  } catch (const std::exception& error) {  // ModelServiceError, bus::Error: they say what to do
    fmt::print(stderr, "tidal-model: {}\n", error.what());
    return 1;
  }
}
