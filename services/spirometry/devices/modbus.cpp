#include "services/spirometry/devices/modbus.hpp"

#include <fmt/format.h>
#include <modbus/modbus.h>

#include <algorithm>
#include <cerrno>

#include "msg/surrogate_sample.hpp"
#include "services/spirometry/devices/paced.hpp"

namespace tidal::services::spirometry {

ModbusDevice::ModbusDevice(const ModbusSettings& settings) : settings_(settings) {}

ModbusDevice::~ModbusDevice() {
  close();
}

void ModbusDevice::open() {
  close();
  context_ = settings_.tcp
                 ? modbus_new_tcp(settings_.host.c_str(), settings_.tcp_port)
                 : modbus_new_rtu(settings_.port.c_str(), settings_.baud, settings_.parity,
                                  settings_.data_bits, settings_.stop_bits);
  if (!context_)
    throw DeviceError(
        fmt::format("{}: {}: check the [device] settings", describe(), modbus_strerror(errno)));
  modbus_set_slave(context_, settings_.slave);
  const int timeout_us = settings_.timeout_ms * 1000;
  modbus_set_response_timeout(context_, std::uint32_t(timeout_us / 1'000'000),
                              std::uint32_t(timeout_us % 1'000'000));
  if (modbus_connect(context_) != 0) {
    const int error = errno;
    close();
    throw DeviceError(
        fmt::format("{}: cannot connect: {}: {}", describe(), modbus_strerror(error),
                    settings_.tcp ? "check that the device is on and listens on that host and port"
                                  : "check that the adapter is plugged in and the port is right"));
  }
  modbus_flush(context_);  // what a faulty answer left in the line must not start the next one
  next_poll_ = std::chrono::steady_clock::now();
}

void ModbusDevice::close() noexcept {
  if (!context_) return;
  modbus_close(context_);
  modbus_free(context_);
  context_ = nullptr;
}

Status ModbusDevice::read_words(const RegisterSpec& reg, std::uint16_t* words) {
  const int count = reg.function == 3
                        ? modbus_read_registers(context_, reg.address, reg.words(), words)
                        : modbus_read_input_registers(context_, reg.address, reg.words(), words);
  if (count != reg.words())
    return Failed{fmt::format(
        "{}: reading {} (function {}, register {}) failed: {}: check {}, the {} id and the "
        "register map",
        describe(), reg.name, reg.function, reg.address,
        count < 0 ? modbus_strerror(errno) : "short answer",
        settings_.tcp ? "that the device is on the network" : "the wiring and the baud rate",
        settings_.tcp ? "unit" : "slave")};
  return {};
}

Result<std::optional<Reading>> ModbusDevice::read(std::chrono::milliseconds timeout) {
  if (!context_) return Failed{describe() + ": read before open"};
  if (!wait_until_due(next_poll_, timeout)) return std::nullopt;
  // A fixed grid of polls; after a slow transaction the next poll is due at once, not in a burst.
  const auto now = std::chrono::steady_clock::now();
  next_poll_ = std::max(next_poll_ + period_of(settings_.poll_hz), now);
  // RTU answers carry no transaction id: answers still in the line (to requests that timed
  // out, or a backlog a returning device answers at once) would pair with this poll's requests,
  // each a poll or more old. Dropping them before asking keeps every answer this poll's.
  if (!settings_.tcp) modbus_flush(context_);
  Reading reading;
  reading.stamp_ns = realtime_ns();
  std::uint16_t words[2] = {};
  if (const Status read = read_words(settings_.value, words); !read) return Failed{read.error()};
  reading.raw = decode_register(settings_.value, words);
  if (settings_.status) {
    if (const Status read = read_words(*settings_.status, words); !read)
      return Failed{read.error()};
    if (decode_register(*settings_.status, words) != 0)
      reading.quality |= msg::SurrogateSample::QUALITY_DEVICE_ERROR;  // the device says so
  }
  return reading;
}

std::string ModbusDevice::describe() const {
  if (settings_.tcp)
    return fmt::format("modbus-tcp {}:{} unit {}", settings_.host, settings_.tcp_port,
                       settings_.slave);
  return fmt::format("modbus-rtu {} slave {}", settings_.port, settings_.slave);
}

}  // namespace tidal::services::spirometry
