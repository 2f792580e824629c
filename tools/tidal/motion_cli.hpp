// What the volume and motion verbs (model, warp, field) share: turning library errors into
// CLI failures, progress on stderr, and the picture written next to each output.
#pragma once

#include <fmt/format.h>
#include <filesystem>
#include <new>
#include <string>

#include "cli.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {

// Runs `work`; the errors of the libraries (file I/O, field algebra, model fit) already say
// what failed and what to do, so they end the command as failures with their own message.
template <typename Work>
void run_reporting_failures(Work&& work) {
  try {
    work();
  } catch (const Failure&) {
    throw;
  } catch (const BadUsage&) {
    throw;
  } catch (const CLI::Error&) {
    throw;
  } catch (const std::bad_alloc&) {
    throw Failure("out of memory; try a smaller grid or close other programs");
  } catch (const std::runtime_error& error) {
    throw Failure(error.what());
  }
}

// Steps of a long command on stderr: a rewritten line on a terminal, nothing otherwise (logs
// and tests get the summary the command prints when done).
class Progress {
 public:
  Progress(std::string task, std::size_t steps);
  ~Progress();
  void advance(std::size_t done, const std::string& what = {});

 private:
  std::string task_;
  std::size_t steps_;
  bool terminal_;
  bool drawn_ = false;
};

// Where the picture of an output goes: the same name with .png for its extension
// (ct.nii.gz → ct.png, patient.vdb → patient.png).
std::filesystem::path picture_beside(const std::filesystem::path& output);

// Draws the figure, writes it and says where on stderr; a picture that cannot be written is a
// failure like any other output.
void write_picture(const std::filesystem::path& output, const volume::Figure& figure);

// The names of the phantom's tissues (labels.json), for the legend of a label overlay.
volume::LabelNames tissue_label_names();

// A panel of a label map on its own: labels over black, with their legend.
volume::Panel labels_panel(const volume::Labels& labels, std::string label);

}  // namespace tidal::cli
