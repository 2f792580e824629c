// tidal: the one command of the Tidal training station. Verbs are in the files beside this.
#include <algorithm>
#include <csignal>
#include <cstdio>
#include <exception>
#include <string>
#include <utility>
#include <vector>

#include "cli.hpp"

namespace tidal::cli {

std::atomic<bool> interrupted{false};

namespace {
std::vector<std::pair<std::string, void (*)(CLI::App&)>>& verbs() {
  static std::vector<std::pair<std::string, void (*)(CLI::App&)>> all;
  return all;
}
}  // namespace

Verb::Verb(const char* name, void (*add)(CLI::App&)) {
  verbs().emplace_back(name, add);
}

void add_registered_verbs(CLI::App& app) {
  std::sort(verbs().begin(), verbs().end());
  for (const auto& [name, add] : verbs()) add(app);
}

}  // namespace tidal::cli

int main(int argc, char** argv) {
  using namespace tidal::cli;
  CLI::App app{"Tidal: VR needle-puncture training on a breathing virtual patient", "tidal"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "tidal " TIDAL_VERSION);
  add_registered_verbs(app);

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
  } catch (
      const std::exception& e) {  // bus::Error, volume::IoError, …: their messages say what to do
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 1;
  }
  return 0;
}
