// tidal: the one command of the Tidal training station. Verbs are in the files beside this.
#include <csignal>
#include <cstdio>

#include "bus/error.hpp"
#include "cli.hpp"

namespace tidal::cli {
std::atomic<bool> interrupted{false};
}

int main(int argc, char** argv) {
  using namespace tidal::cli;
  CLI::App app{"Tidal: VR needle-puncture training on a breathing virtual patient", "tidal"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "tidal 0.1.0");
  add_topic_commands(app);
  add_doctor_command(app);

  std::signal(SIGINT, [](int) { interrupted = true; });
  std::signal(SIGTERM, [](int) { interrupted = true; });
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  } catch (const BadUsage& e) {
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 2;
  } catch (const Failure& e) {
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 1;
  } catch (const tidal::bus::Error& e) {
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 1;
  }
  return 0;
}
