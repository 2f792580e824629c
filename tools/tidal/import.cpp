// tidal import dicom DIR --out CT.nii.gz: a CT series from a scanner or PACS export as one
// volume file in HU, LPS, that every other verb reads, with a coronal picture beside it.
#include <fmt/format.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include <optional>

#include "cli.hpp"
#include "motion_cli.hpp"
#include "volume/dicom.hpp"
#include "volume/io.hpp"
#include "volume/picture.hpp"

namespace tidal::cli {
namespace {

void import_dicom(const std::string& folder, const std::string& out) {
  run_reporting_failures([&] {
    std::optional<Progress> progress;  // the number of files is known only once listed
    const volume::DicomSeries series =
        volume::read_dicom_series(folder, [&](std::size_t read, std::size_t files) {
          if (!progress) progress.emplace("reading slices", files);
          progress->advance(read);
        });
    progress.reset();
    volume::write_image(out, series.ct);
    write_picture(
        out, {.title = fmt::format("CT of DICOM series {}, middle coronal slice",
                                   series.series_description.empty() ? series.series_instance_uid
                                                                     : series.series_description),
              .panels = {volume::grey_panel(series.ct, series.ct.geometry.describe(), "HU")},
              .source = folder});
    const volume::Geometry& g = series.ct.geometry;
    std::printf(
        "%s\n",
        fmt::format("{}: {} slices of series {}{}{} → {} ({}, origin {:g} {:g} {:g} mm LPS)",
                    folder, g.size.z, series.series_instance_uid,
                    series.series_description.empty() ? "" : " ", series.series_description, out,
                    g.describe(), g.origin_mm.x, g.origin_mm.y, g.origin_mm.z)
            .c_str());
    if (series.skipped_files > 0)
      std::printf("%zu other files in the folder are not DICOM images and were left out\n",
                  series.skipped_files);
  });
}

void add_import_commands(CLI::App& app) {
  auto* import = app.add_subcommand("import", "Bring volumes made elsewhere into Tidal's files");
  import->require_subcommand(1);
  auto* dicom = import->add_subcommand(
      "dicom",
      "A DICOM CT series (the files of one folder) as one NIfTI or MetaImage volume in HU");
  static std::string folder, out;
  dicom->add_option("DIR", folder, "Folder holding the series' slices (subfolders are not read)")
      ->required()
      ->check(CLI::ExistingDirectory);
  dicom->add_option("-o,--out", out, "Volume to write: .nii.gz, .nii, .mha or .mhd")
      ->required()
      ->check(volume_file());
  dicom->callback([] { import_dicom(folder, out); });
}

const Verb import_verb{"import", add_import_commands};

}  // namespace
}  // namespace tidal::cli
