#include "services/spirometry/devices/hid.hpp"

#include <fmt/format.h>

#include <bit>
#include <cctype>
#include <cmath>
#include <fstream>
#include <thread>
#include <utility>

#include "base/clock.hpp"
#include "msg/surrogate_sample.hpp"

namespace tidal::services::spirometry {

namespace {

struct RecordedReport {
  std::chrono::nanoseconds offset;
  std::vector<std::uint8_t> bytes;
};

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

class RecordedTransport final : public HidTransport {
 public:
  explicit RecordedTransport(std::filesystem::path recording) : file_(std::move(recording)) {}

  void open() override {
    reports_ = load();
    next_ = 0;
    opened_ = std::chrono::steady_clock::now();
  }

  Result<std::size_t> read_report(std::span<std::uint8_t> report,
                                  std::chrono::milliseconds timeout) override {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    if (next_ >= reports_.size() || opened_ + reports_[next_].offset > deadline) {
      std::this_thread::sleep_until(deadline);
      return 0;
    }
    std::this_thread::sleep_until(opened_ + reports_[next_].offset);
    const auto& bytes = reports_[next_++].bytes;
    // Like hid_read: a report longer than the buffer is cut to it.
    const std::size_t count = std::min(bytes.size(), report.size());
    std::copy_n(bytes.begin(), count, report.begin());
    return count;
  }

  void close() noexcept override { reports_.clear(); }

 private:
  std::vector<RecordedReport> load() const {
    std::ifstream in(file_);
    if (!in)
      throw DeviceError(
          fmt::format("hid recording {}: cannot open it; check the file named by "
                      "`recording`",
                      file_.string()));
    std::vector<RecordedReport> reports;
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
      const auto fail = [&](std::string_view what) {
        return DeviceError(
            fmt::format("{}:{}: {}; a line is `<milliseconds> <report bytes in "
                        "hex>`, e.g. `20.0 01 2c 01`",
                        file_.string(), number, what));
      };
      if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
      std::size_t at = line.find_first_not_of(" \t\r");
      if (at == std::string::npos) continue;
      const std::size_t end = line.find_first_of(" \t", at);
      if (end == std::string::npos) throw fail("no report bytes after the time");
      double offset_ms = 0;
      try {
        std::size_t used = 0;
        offset_ms = std::stod(line.substr(at, end - at), &used);
        if (used != end - at) throw std::invalid_argument("trailing");
      } catch (const std::exception&) {
        throw fail(fmt::format("`{}` is not a time in milliseconds", line.substr(at, end - at)));
      }
      if (!std::isfinite(offset_ms) || offset_ms < 0) throw fail("the time must be >= 0");
      const auto offset = std::chrono::nanoseconds(std::llround(offset_ms * 1e6));
      if (!reports.empty() && offset < reports.back().offset)
        throw fail("the time goes backwards; reports must be in recorded order");
      RecordedReport report{offset, {}};
      int high = -1;
      for (at = end; at < line.size(); ++at) {
        const char c = line[at];
        if (c == ' ' || c == '\t' || c == '\r') {
          if (high >= 0) throw fail("a hex byte needs two digits");
          continue;
        }
        const int digit = hex_digit(c);
        if (digit < 0) throw fail(fmt::format("`{}` is not a hex digit", c));
        if (high < 0) {
          high = digit;
        } else {
          report.bytes.push_back(static_cast<std::uint8_t>(high * 16 + digit));
          high = -1;
        }
      }
      if (high >= 0) throw fail("a hex byte needs two digits");
      if (report.bytes.empty()) throw fail("no report bytes after the time");
      reports.push_back(std::move(report));
    }
    if (reports.empty())
      throw DeviceError(fmt::format("hid recording {}: holds no report", file_.string()));
    return reports;
  }

  std::filesystem::path file_;
  std::vector<RecordedReport> reports_;
  std::size_t next_ = 0;
  std::chrono::steady_clock::time_point opened_;
};

}  // namespace

std::optional<std::string> hid_settings_problem(const HidSettings& settings) {
  const std::size_t value_end = settings.byte_offset + hid::value_bytes(settings.type);
  if (settings.report_id != 0 && settings.byte_offset == 0)
    return fmt::format(
        "byte_offset = 0 is the report id byte (report_id = {}); the value starts "
        "at 1 or later",
        settings.report_id);
  if (settings.report_size_bytes == 0 || value_end > settings.report_size_bytes)
    return fmt::format(
        "the value (byte_offset = {}, type = {}: bytes {}..{}) does not fit in "
        "report_size = {}",
        settings.byte_offset, hid::value_type_name(settings.type), settings.byte_offset,
        value_end - 1, settings.report_size_bytes);
  if (!(settings.rate_hz > 0)) return fmt::format("rate_hz = {} must be > 0", settings.rate_hz);
  return std::nullopt;
}

HidDevice::HidDevice(HidSettings settings, std::unique_ptr<HidTransport> transport)
    : settings_(std::move(settings)),
      transport_(std::move(transport)),
      report_(settings_.report_size_bytes) {}

void HidDevice::open() {
  if (auto problem = hid_settings_problem(settings_))
    throw DeviceError(fmt::format("{}: {}", describe(), *problem));
  transport_->open();
}

Result<std::optional<Reading>> HidDevice::read(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    const Result<std::size_t> got =
        transport_->read_report(report_, std::max(left, std::chrono::milliseconds{0}));
    if (!got) return Failed{got.error()};
    const std::size_t count = *got;
    if (count == 0) return std::nullopt;
    // Other reports of the same device (buttons, battery) are not the value.
    if (settings_.report_id != 0 && report_[0] != settings_.report_id) {
      if (left.count() <= 0) return std::nullopt;
      continue;
    }
    const std::size_t value_end = settings_.byte_offset + hid::value_bytes(settings_.type);
    if (count < value_end)
      return Failed{fmt::format(
          "{}: a report of {} bytes cannot hold the value at bytes {}..{}; check byte_offset, "
          "type and report_id against the device's report descriptor",
          describe(), count, settings_.byte_offset, value_end - 1)};
    Reading reading;
    reading.stamp_ns = realtime_ns();
    const double value = hid::decode_value(std::span(report_).subspan(settings_.byte_offset),
                                           settings_.type, settings_.byte_order);
    if (std::isfinite(value)) {
      reading.raw = last_good_raw_ = value;
    } else {
      reading.raw = last_good_raw_;
      reading.quality = msg::SurrogateSample::QUALITY_OUT_OF_RANGE;
    }
    return reading;
  }
}

void HidDevice::close() noexcept {
  transport_->close();
}

std::string HidDevice::describe() const {
  const bool named =
      !settings_.path.empty() || settings_.vendor_id != 0 || settings_.product_id != 0;
  std::string text = named || settings_.recording.empty()
                         ? fmt::format("hid {}", hid_device_name(settings_))
                         : "hid";
  if (settings_.report_id != 0) text += fmt::format(" report {}", settings_.report_id);
  if (!settings_.recording.empty())
    text += fmt::format(" (recording {})", settings_.recording.string());
  return text;
}

std::string hid_device_name(const HidSettings& settings) {
  if (!settings.path.empty()) return settings.path;
  return fmt::format("{:04x}:{:04x}", settings.vendor_id, settings.product_id);
}

std::unique_ptr<HidTransport> make_recorded_hid_transport(std::filesystem::path recording) {
  return std::make_unique<RecordedTransport>(std::move(recording));
}

std::unique_ptr<Device> make_hid_device(const HidSettings& settings) {
  auto transport = settings.recording.empty() ? make_hidapi_transport(settings)
                                              : make_recorded_hid_transport(settings.recording);
  return std::make_unique<HidDevice>(settings, std::move(transport));
}

}  // namespace tidal::services::spirometry
