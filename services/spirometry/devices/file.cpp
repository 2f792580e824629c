#include "services/spirometry/devices/file.hpp"

#include <thread>

#include "services/spirometry/devices/paced.hpp"

namespace tidal::services::spirometry {

FileDevice::FileDevice(const FileSettings& settings)
    : settings_(settings), trace_(read_trace(settings.path)) {}

void FileDevice::open() {
  // Reopening (after a fault the file cannot have) goes on from the current row.
  start_ = std::chrono::steady_clock::now() -
           std::chrono::duration_cast<std::chrono::steady_clock::duration>(
               std::chrono::duration<double>(trace_.time_s[row_] - trace_.time_s.front()));
}

Result<std::optional<Reading>> FileDevice::read(std::chrono::milliseconds timeout) {
  if (row_ == trace_.time_s.size()) {
    if (!settings_.loop) {  // played to the end: nothing more comes (the service flags stale)
      std::this_thread::sleep_for(timeout);
      return std::nullopt;
    }
    row_ = 0;
    start_ += std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(trace_.duration_s()));
  }
  const auto due =
      start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                   std::chrono::duration<double>(trace_.time_s[row_] - trace_.time_s.front()));
  if (!wait_until_due(due, timeout)) return std::nullopt;
  return Reading{trace_.volume_ml[row_++], realtime_ns(), 0};
}

std::string FileDevice::describe() const {
  return "file " + settings_.path.string();
}

}  // namespace tidal::services::spirometry
