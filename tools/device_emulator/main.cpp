// tidal-device-emulator: a Modbus slave (libmodbus's server side) that serves a breathing
// trace through a register map, for testing tidal-spirometry and a lab's configuration without
// the device (docs/spirometry.md "Testing with the emulator").
//
//   tidal-device-emulator modbus (--rtu PTY [--baud B] | --tcp PORT) --trace CSV
//                        [--map STATION.toml | --address A --function F --type T ...]
//                        [--fault silent@5s+2s ...]
//   tidal-device-emulator haptic --pty PTY [--from X,Y,Z --to X,Y,Z --speed MM_S ...]
//                        (a force-feedback device: haptic.cpp, docs/haptics.md)
//
// The trace advances with real time from "ready" (zero-order hold, looping). Over RTU, every
// answer waits as long as the request and the answer take on a real line at the baud rate
// (10 bits a byte), which a pty does not. Prints "port=N" (TCP) and then "ready" once it listens.
#include <fcntl.h>
#include <fmt/format.h>
#include <modbus/modbus.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
#include <CLI/CLI.hpp>

#include <netinet/in.h>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#include "program/flags.hpp"
#include "program/output.hpp"
#include "spirometer/modbus_map.hpp"
#include "spirometer/trace.hpp"
#include "tools/device_emulator/faults.hpp"
#include "tools/device_emulator/haptic.hpp"

namespace {

using namespace tidal::spirometer;
using namespace tidal::tools::device_emulator;
using Clock = std::chrono::steady_clock;

std::atomic<bool> stop_requested{false};

// Modbus RTU's CRC-16 (polynomial 0xA001 reflected, initial 0xFFFF).
std::uint16_t modbus_crc16(const std::uint8_t* bytes, std::size_t count) {
  std::uint16_t crc = 0xffff;
  for (std::size_t i = 0; i < count; ++i) {
    crc ^= bytes[i];
    for (int bit = 0; bit < 8; ++bit) crc = (crc & 1) ? (crc >> 1) ^ 0xa001 : crc >> 1;
  }
  return crc;
}

struct Options {
  std::string rtu;
  int tcp_port = -1;
  int baud = 115200;
  char parity = 'N';
  int slave = 1;
  std::filesystem::path trace;
  ModbusSettings map;  // registers and quantity; the transport comes from the flags
  std::vector<Fault> faults;
};

class Emulator {
 public:
  explicit Emulator(const Options& options)
      : options_(options),
        trace_(read_trace(options.trace)),
        mapping_(modbus_mapping_new(0, 0, 65536, 65536)) {
    if (options.map.quantity == Quantity::flow && trace_.flow_ml_s.empty()) {
      // No flow column: the trace's own backward difference, so that integrating it gives back
      // the volumes.
      trace_.flow_ml_s.push_back(0);
      for (std::size_t i = 1; i < trace_.time_s.size(); ++i)
        trace_.flow_ml_s.push_back((trace_.volume_ml[i] - trace_.volume_ml[i - 1]) /
                                   (trace_.time_s[i] - trace_.time_s[i - 1]));
    }
  }
  ~Emulator() { modbus_mapping_free(mapping_); }

  int run() {
    start_ = Clock::now();
    return options_.tcp_port >= 0 ? serve_tcp() : serve_rtu();
  }

 private:
  std::chrono::milliseconds elapsed() const {
    return std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start_);
  }

  void update_registers() {
    const std::size_t row =
        trace_.row_at(std::chrono::duration<double>(Clock::now() - start_).count());
    const RegisterSpec& reg = options_.map.value;
    const double value =
        options_.map.quantity == Quantity::volume ? trace_.volume_ml[row] : trace_.flow_ml_s[row];
    const double raw = (value - reg.calibration.offset) / reg.calibration.scale;
    encode_register(reg, raw, table(reg) + reg.address);
    if (options_.map.status) table(*options_.map.status)[options_.map.status->address] = 0;
  }
  std::uint16_t* table(const RegisterSpec& reg) {
    return reg.function == 3 ? mapping_->tab_registers : mapping_->tab_input_registers;
  }

  // Answers one request, or does what the fault in effect says. False: drop the connection.
  bool answer(modbus_t* context, const std::uint8_t* query, int length, bool rtu) {
    const std::optional<Fault> fault = fault_at(options_.faults, elapsed());
    if (fault && (fault->kind == FaultKind::silent || fault->kind == FaultKind::disconnect))
      return !(fault->kind == FaultKind::disconnect && !rtu);
    update_registers();
    const int header = rtu ? 1 : 7;  // slave id, or the MBAP header
    const int function = query[header];
    const int quantity = query[header + 3] << 8 | query[header + 4];
    const int answer_bytes =
        (function == 3 || function == 4) ? header + 2 + 2 * quantity + (rtu ? 2 : 0) : length;
    if (rtu)  // the request and the answer on the line: 10 bits a byte (8N1 or 8E1 less stop)
      std::this_thread::sleep_for(std::chrono::microseconds(std::int64_t(length + answer_bytes) *
                                                            10 * 1'000'000 / options_.baud));
    if (fault && fault->kind == FaultKind::delay) std::this_thread::sleep_for(fault->delay);
    if (fault && fault->kind == FaultKind::garbage) {
      // Noise over a whole answer, shaped so that the master must reject it rather than by luck:
      // over RTU a read answer's own header with noise for data and a CRC that is off; over TCP
      // noise under a transaction id that is not the request's.
      std::vector<std::uint8_t> bytes(static_cast<std::size_t>(answer_bytes));
      for (auto& byte : bytes) byte = std::uint8_t(noise_());
      if (rtu && (function == 3 || function == 4)) {
        bytes[0] = query[0];
        bytes[1] = std::uint8_t(function);
        bytes[2] = std::uint8_t(2 * quantity);
        const std::uint16_t crc = modbus_crc16(bytes.data(), bytes.size() - 2) ^ 0x5a5a;
        bytes[bytes.size() - 2] = std::uint8_t(crc & 0xff);  // the CRC goes low byte first
        bytes[bytes.size() - 1] = std::uint8_t(crc >> 8);
      } else if (!rtu) {
        bytes[0] = std::uint8_t(~query[0]);
        bytes[1] = std::uint8_t(~query[1]);
      }
      return ::write(modbus_get_socket(context), bytes.data(), bytes.size()) >= 0;
    }
    return modbus_reply(context, query, length, mapping_) >= 0;
  }

  int serve_rtu() {
    modbus_t* context = modbus_new_rtu(options_.rtu.c_str(), options_.baud, options_.parity, 8, 1);
    if (!context || modbus_set_slave(context, options_.slave) != 0 ||
        modbus_connect(context) != 0) {
      fmt::print(stderr, "tidal-device-emulator: cannot open {}: {}\n", options_.rtu,
                 modbus_strerror(errno));
      return 1;
    }
    ready();
    std::uint8_t query[MODBUS_RTU_MAX_ADU_LENGTH];
    while (!stop_requested) {
      pollfd line{modbus_get_socket(context), POLLIN, 0};
      if (::poll(&line, 1, 20) <= 0) continue;
      const int length = modbus_receive(context, query);
      if (length > 0)
        answer(context, query, length, true);
      else if (length < 0)
        modbus_flush(context);  // a broken request: start afresh
    }
    modbus_close(context);
    modbus_free(context);
    return 0;
  }

  int serve_tcp() {
    int port = options_.tcp_port;
    bool first = true;
    while (!stop_requested) {
      modbus_t* context = modbus_new_tcp("127.0.0.1", port);
      int listener = context ? modbus_tcp_listen(context, 1) : -1;
      if (listener < 0) {
        fmt::print(stderr, "tidal-device-emulator: cannot listen on 127.0.0.1:{}: {}\n", port,
                   modbus_strerror(errno));
        if (context) modbus_free(context);
        return 1;
      }
      if (first) {
        sockaddr_in address{};
        socklen_t size = sizeof address;
        ::getsockname(listener, reinterpret_cast<sockaddr*>(&address), &size);
        port = ntohs(address.sin_port);  // the one the system chose for --tcp 0
        fmt::print("port={}\n", port);
        ready();
        first = false;
      }
      serve_connections(context, listener);
      ::close(listener);
      modbus_close(context);
      modbus_free(context);
      // Unplugged: nobody listens until the fault ends.
      while (!stop_requested) {
        const std::optional<Fault> fault = fault_at(options_.faults, elapsed());
        if (!fault || fault->kind != FaultKind::disconnect) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
    return 0;
  }

  // Until stopped or a disconnect fault begins.
  void serve_connections(modbus_t* context, int listener) {
    std::uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];
    const auto unplugged = [&] {
      const std::optional<Fault> fault = fault_at(options_.faults, elapsed());
      return fault && fault->kind == FaultKind::disconnect;
    };
    while (!stop_requested && !unplugged()) {
      pollfd waiting{listener, POLLIN, 0};
      if (::poll(&waiting, 1, 20) <= 0) continue;
      int socket = listener;
      if (modbus_tcp_accept(context, &socket) < 0) continue;
      while (!stop_requested && !unplugged()) {
        pollfd client{modbus_get_socket(context), POLLIN, 0};
        if (::poll(&client, 1, 20) <= 0) continue;
        const int length = modbus_receive(context, query);
        if (length < 0 || (length > 0 && !answer(context, query, length, false))) break;
      }
      modbus_close(context);  // the client's socket; the listener stays
    }
  }

  void ready() {
    start_ = Clock::now();
    fmt::print("ready\n");
    std::fflush(stdout);
  }

  Options options_;
  Trace trace_;
  modbus_mapping_t* mapping_;
  Clock::time_point start_{};
  std::minstd_rand noise_{12345};
};

// The modbus verb's flags, and the Options they make once parsed.
class ModbusFlags {
 public:
  explicit ModbusFlags(CLI::App& modbus);
  // The checks that need several flags, and the register map from --map or the flags. Throws
  // CLI::ValidationError (bad usage), FaultSpecError, ConfigError.
  Options options() const;

 private:
  Options given_;
  std::string parity_ = "N", type_ = "int16", word_order_ = "big", quantity_ = "volume";
  std::filesystem::path map_;
  std::vector<std::string> faults_;
  CLI::Option *rtu_, *tcp_, *slave_;
};

ModbusFlags::ModbusFlags(CLI::App& modbus) {
  namespace program = tidal::program;
  rtu_ = modbus.add_option("--rtu", given_.rtu, "serve on this serial port or pty");
  tcp_ = modbus
             .add_option("--tcp", given_.tcp_port,
                         "serve on 127.0.0.1:PORT (0: any free port, printed as port=N)")
             ->check(program::integer_in(0, 65535));
  rtu_->excludes(tcp_);
  modbus.add_option("--baud", given_.baud, "RTU baud rate, also the simulated line timing")
      ->check(program::integer_in(50, 4'000'000))
      ->capture_default_str();
  modbus.add_option("--parity", parity_, "RTU parity")
      ->check(CLI::IsMember({"N", "E", "O"}))
      ->capture_default_str();
  // The ranges tidal-spirometry's configuration allows: RTU slave ids 1 … 247, TCP unit ids
  // 0 … 255 (checked against the transport in options()).
  slave_ = modbus.add_option("--slave", given_.slave, "slave id (unit id over TCP)")
               ->check(program::integer_in(0, 255))
               ->capture_default_str();
  modbus.add_option("--trace", given_.trace, "CSV trace: time_s,volume_ml[,flow_ml_s]")->required();
  CLI::Option* map = modbus.add_option(
      "--map", map_, "a tidal-spirometry TOML whose [device.registers] to serve (and its slave)");
  RegisterSpec& reg = given_.map.value;
  const auto flag = [&](const char* name, auto& value, const char* help,
                        const CLI::Validator& check) {
    modbus.add_option(name, value, help)->excludes(map)->check(check)->capture_default_str();
  };
  flag("--address", reg.address, "register address (without --map)", program::integer_in(0, 65535));
  flag("--function", reg.function, "3: holding, 4: input registers (without --map)",
       CLI::IsMember({3, 4}));
  flag("--type", type_, "int16, uint16, int32, uint32 or float32 (without --map)",
       CLI::IsMember({"int16", "uint16", "int32", "uint32", "float32"}));
  flag("--word-order", word_order_, "big or little, for 32-bit types (without --map)",
       CLI::IsMember({"big", "little"}));
  flag("--scale", reg.calibration.scale, "ml (or ml/s) per device unit, not 0 (without --map)",
       program::number_in(-1e12, 1e12));
  flag("--offset", reg.calibration.offset, "ml (or ml/s) at device value 0 (without --map)",
       program::number_in(-1e12, 1e12));
  flag("--quantity", quantity_, "volume or flow (without --map)",
       CLI::IsMember({"volume", "flow"}));
  modbus.add_option("--fault", faults_,
                    "KIND[=DELAY]@START+DURATION: silent, delay=300ms, garbage, disconnect");
}

Options ModbusFlags::options() const {
  Options options = given_;
  if (rtu_->count() == 0 && tcp_->count() == 0)
    throw CLI::ValidationError("give --rtu PTY or --tcp PORT");
  if (rtu_->count() > 0 && slave_->count() > 0 && (options.slave < 1 || options.slave > 247))
    throw CLI::ValidationError("--slave",
                               fmt::format("is {}: give an RTU slave id 1 … 247", options.slave));
  options.parity = parity_[0];
  for (const std::string& spec : faults_) options.faults.push_back(parse_fault(spec));
  if (!map_.empty()) {
    options.map = read_modbus_device(map_);
    options.slave = options.map.slave;
    return options;
  }
  RegisterSpec& reg = options.map.value;
  if (reg.calibration.scale == 0)
    throw CLI::ValidationError("--scale", "is 0: every value would read 0 ml");
  const std::map<std::string, RegisterType> types = {{"int16", RegisterType::int16},
                                                     {"uint16", RegisterType::uint16},
                                                     {"int32", RegisterType::int32},
                                                     {"uint32", RegisterType::uint32},
                                                     {"float32", RegisterType::float32}};
  reg.type = types.at(type_);
  reg.word_order = word_order_ == "big" ? WordOrder::big : WordOrder::little;
  reg.name = quantity_;
  options.map.quantity = quantity_ == "volume" ? Quantity::volume : Quantity::flow;
  return options;
}

}  // namespace

int main(int argc, char** argv) {
  tidal::program::survive_lost_readers();  // ignores SIGPIPE too: a client gone mid-answer
  CLI::App app{"tidal-device-emulator: breathing and haptic devices for testing the station",
               "tidal-device-emulator"};
  app.require_subcommand(1);
  CLI::App* modbus = app.add_subcommand("modbus", "a Modbus RTU or TCP slave serving a trace");
  ModbusFlags flags(*modbus);
  HapticOptions haptic;
  CLI::App* haptic_verb = app.add_subcommand(
      "haptic", "a 3-axis force-feedback device on a pty (the serial haptic protocol)");
  add_haptic_flags(*haptic_verb, haptic);
  Options options;
  try {
    app.parse(argc, argv);
    if (modbus->parsed()) options = flags.options();
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;
  } catch (const FaultSpecError& error) {
    fmt::print(stderr, "tidal-device-emulator: {}\n", error.what());
    return 2;
  } catch (const tidal::config::ConfigError& error) {
    fmt::print(stderr, "tidal-device-emulator: {}\n", error.what());
    return 1;
  }
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  if (haptic_verb->parsed()) return run_haptic(haptic, stop_requested);
  try {
    Emulator emulator(options);
    return emulator.run();
  } catch (const TraceError& error) {
    fmt::print(stderr, "tidal-device-emulator: {}\n", error.what());
    return 1;
  }
}
