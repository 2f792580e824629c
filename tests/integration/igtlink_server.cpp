// tidal-igtlink as a real process on a private TIDAL_DOMAIN, its clients built on
// libopenigtlink (its socket, its messages, its CRC check) over real TCP on 127.0.0.1, and the
// needle and the breathing published on the bus by this test. Every value a client reads is
// checked against what the test published, matched by timestamp: the tip in RAS (x and y of
// LPS negated), the needle frame's +z the direction, the breathing text written out here.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <igtlClientSocket.h>
#include <igtlMessageHeader.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>

#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "base/clock.hpp"
#include "bus/publisher.hpp"
#include "msg/needle_state.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using msg::NeedleState;
using testing::ChildProcess;

// One message as a client read it.
struct Received {
  std::string type, device;
  std::uint64_t stamp_ns = 0;
  bool crc_ok = false;
  igtl::Matrix4x4 matrix{};
  std::string text;
};

// OpenIGTLink's 32.32 time in nanoseconds, rounded to the nearest (the protocol's definition).
std::uint64_t nanoseconds_of(const igtl::MessageHeader::Pointer& header) {
  unsigned int seconds = 0, fraction = 0;
  header->GetTimeStamp(&seconds, &fraction);
  return std::uint64_t(seconds) * 1'000'000'000 +
         ((std::uint64_t(fraction) * 1'000'000'000 + (1ull << 31)) >> 32);
}

// The body of a message whose header was read, unpacked with its CRC checked.
void unpack_body(const igtl::MessageHeader::Pointer& header, const void* body, Received& out) {
  out.type = header->GetDeviceType();
  out.device = header->GetDeviceName();
  out.stamp_ns = nanoseconds_of(header);
  const std::size_t size = std::size_t(header->GetBodySizeToRead());
  if (out.type == "TRANSFORM") {
    auto transform = igtl::TransformMessage::New();
    transform->SetMessageHeader(header);
    transform->AllocatePack();
    if (std::size_t(transform->GetPackBodySize()) != size) return;
    std::memcpy(transform->GetPackBodyPointer(), body, size);
    out.crc_ok = transform->Unpack(1) & igtl::MessageHeader::UNPACK_BODY;
    transform->GetMatrix(out.matrix);
  } else if (out.type == "STRING") {
    auto text = igtl::StringMessage::New();
    text->SetMessageHeader(header);
    text->AllocatePack();
    if (std::size_t(text->GetPackBodySize()) != size) return;
    std::memcpy(text->GetPackBodyPointer(), body, size);
    out.crc_ok = text->Unpack(1) & igtl::MessageHeader::UNPACK_BODY;
    out.text = text->GetString();
  }
}

// A client as 3D Slicer's OpenIGTLinkIF is one: libopenigtlink's socket and messages.
class Client {
 public:
  explicit Client(int port) : socket_(igtl::ClientSocket::New()) {
    connected_ = socket_->ConnectToServer("127.0.0.1", port) == 0;
    socket_->SetReceiveTimeout(10'000);
  }
  bool connected() const { return connected_; }
  bool closed_by_server() const { return closed_; }

  // The next message; nothing when the server closed the connection or 10 s passed.
  std::optional<Received> next() {
    auto header = igtl::MessageHeader::New();
    header->InitPack();
    const int got = socket_->Receive(header->GetPackPointer(), header->GetPackSize());
    if (got != header->GetPackSize()) {
      closed_ = got == 0;
      return std::nullopt;
    }
    header->Unpack();
    std::vector<std::byte> body(std::size_t(header->GetBodySizeToRead()));
    if (!body.empty() && socket_->Receive(body.data(), int(body.size())) != int(body.size()))
      return std::nullopt;
    Received message;
    unpack_body(header, body.data(), message);
    return message;
  }
  // The next TRANSFORM (STRINGs in between are skipped), or nothing.
  std::optional<Received> next_transform() {
    while (auto message = next())
      if (message->type == "TRANSFORM") return message;
    return std::nullopt;
  }
  bool send(const std::vector<std::byte>& bytes) {
    return socket_->Send(bytes.data(), int(bytes.size())) == 1;
  }

 private:
  igtl::ClientSocket::Pointer socket_;
  bool connected_ = false;
  bool closed_ = false;
};

// The needle state number i: a tip that moves and a direction that turns, in LPS.
NeedleState needle_number(std::uint64_t i, std::uint64_t stamp_ns) {
  NeedleState state;
  state.header = {stamp_ns, i};
  const double t = double(i);
  state.tip_patient_mm = {-60 + 0.01 * t, -100 + 0.02 * t, -60 + 5 * std::sin(t / 100)};
  state.tip_mm = {0, 0, 0};  // the tip in the reference image: not what NeedleToReference is
  const double a = t / 300, length = std::hypot(std::sin(a), std::cos(a), 0.3);
  state.direction = {std::sin(a) / length, std::cos(a) / length, 0.3 / length};
  return state;
}

// `got` is `published` in Slicer's RAS: the tip's x and y negated, the frame's +z along the
// needle, a rotation; the CRC valid and the device NeedleToReference.
void expect_needle(const Received& got, const NeedleState& published) {
  EXPECT_TRUE(got.crc_ok) << "CRC";
  EXPECT_EQ(got.device, "NeedleToReference");
  EXPECT_EQ(got.stamp_ns, published.header.stamp_ns);
  EXPECT_EQ(got.matrix[0][3], float(-published.tip_patient_mm[0]));
  EXPECT_EQ(got.matrix[1][3], float(-published.tip_patient_mm[1]));
  EXPECT_EQ(got.matrix[2][3], float(published.tip_patient_mm[2]));
  EXPECT_NEAR(got.matrix[0][2], -published.direction[0], 1e-6);
  EXPECT_NEAR(got.matrix[1][2], -published.direction[1], 1e-6);
  EXPECT_NEAR(got.matrix[2][2], published.direction[2], 1e-6);
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      double dot = 0;
      for (int row = 0; row < 3; ++row) dot += double(got.matrix[row][a]) * got.matrix[row][b];
      EXPECT_NEAR(dot, a == b ? 1 : 0, 1e-6);
    }
  EXPECT_EQ(got.matrix[3][3], 1.0f);
}

// A message of any type, packed by hand as a foreign client would: an unknown type to the
// server, with `body_bytes` of filler.
std::vector<std::byte> foreign_message(const char* type, std::size_t body_bytes,
                                       std::uint16_t version = 1) {
  igtl_header header{};
  header.version = version;
  std::memcpy(header.name, type, std::min(std::strlen(type), sizeof header.name));
  std::memcpy(header.device_name, "Probe", 5);
  header.body_size = body_bytes;
  igtl_header_convert_byte_order(&header);
  std::vector<std::byte> bytes(sizeof header + body_bytes, std::byte{0x5A});
  std::memcpy(bytes.data(), &header, sizeof header);
  return bytes;
}

class IgtlinkServer : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    config_ = std::filesystem::temp_directory_path() /
              fmt::format("tidal-igtlink-{}-{}.toml", ::getpid(), domain_);
  }
  void TearDown() override {
    needles_.reset();
    surrogate_.reset();
    std::filesystem::remove(config_);
    PrivateDomain::TearDown();
  }

  // Starts tidal-igtlink on a free port of 127.0.0.1 with these extra keys; port_ is its port.
  std::unique_ptr<ChildProcess> start(const std::string& keys = "") {
    std::ofstream(config_) << "address = \"127.0.0.1\"\nport = 0\n" << keys;
    auto server = std::make_unique<ChildProcess>(
        std::vector<std::string>{TIDAL_IGTLINK_EXE, "--config", config_.string()},
        ChildProcess::Stderr::IntoStdout);
    while (auto line = server->read_line()) {
      if (!line->starts_with("tidal-igtlink: ready, OpenIGTLink on 127.0.0.1:")) continue;
      port_ = std::stoi(line->substr(line->find("127.0.0.1:") + 10));
      return server;
    }
    ADD_FAILURE() << "tidal-igtlink did not say it was ready";
    return server;
  }
  // Stops it with SIGINT: its exit code must be 0; returns what it printed.
  std::string stop(ChildProcess& server) {
    server.signal(SIGINT);
    std::string output = server.read_all();
    EXPECT_EQ(server.wait(), 0) << output;
    return output;
  }

  NeedleState publish_needle(std::uint64_t i, std::uint64_t stamp_ns) {
    if (!needles_) needles_ = std::make_unique<bus::Publisher<NeedleState>>("/haptics/needle");
    const NeedleState state = needle_number(i, stamp_ns);
    EXPECT_NE(needles_->publish(state), 0u);
    return state;
  }
  void publish_surrogate(const msg::SurrogateSample& sample) {
    if (!surrogate_)
      surrogate_ = std::make_unique<bus::Publisher<msg::SurrogateSample>>("/breathing/surrogate");
    EXPECT_NE(surrogate_->publish(sample), 0u);
  }

  std::filesystem::path config_;
  int port_ = 0;
  std::unique_ptr<bus::Publisher<NeedleState>> needles_;
  std::unique_ptr<bus::Publisher<msg::SurrogateSample>> surrogate_;
};

// A made-up stamp for needle number i, 1 ms apart.
std::uint64_t stamp_of(std::uint64_t i) {
  return 1'700'000'000'000'000'000 + i * 1'000'000;
}

TEST_F(IgtlinkServer, SendsNeedleToReferenceAtFiftyHertzOrMoreWithTheValuesPublished) {
  auto server = start();  // rate_hz = 100
  Client client(port_);
  ASSERT_TRUE(client.connected());
  // 3 s of the needle at 1 kHz, as tidal-haptics publishes it, stamped with the wall clock.
  std::mutex mutex;
  std::map<std::uint64_t, NeedleState> published;
  std::atomic<std::uint64_t> last_stamp{0};
  std::thread publisher([&] {
    auto deadline = std::chrono::steady_clock::now();
    for (std::uint64_t i = 1; i <= 3000; ++i) {
      const NeedleState state = publish_needle(i, realtime_ns());
      {
        const std::lock_guard lock(mutex);
        published[state.header.stamp_ns] = state;
      }
      if (i == 3000) last_stamp = state.header.stamp_ns;
      std::this_thread::sleep_until(deadline += 1ms);
    }
  });
  std::vector<Received> received;
  while (auto message = client.next_transform()) {
    received.push_back(*message);
    if (last_stamp != 0 && message->stamp_ns == last_stamp) break;  // the last one came too
  }
  publisher.join();
  ASSERT_GE(received.size(), 2u);
  EXPECT_EQ(received.back().stamp_ns, last_stamp.load()) << "the last state did not arrive";
  for (std::size_t k = 0; k < received.size(); ++k) {
    const auto found = published.find(received[k].stamp_ns);
    ASSERT_NE(found, published.end()) << "message " << k << " matches no published stamp";
    expect_needle(received[k], found->second);
    if (k > 0) {
      EXPECT_GT(received[k].stamp_ns, received[k - 1].stamp_ns) << "out of order";
    }
  }
  // The rate in the publisher's own time: messages per second of the stamps they carry.
  const double span_s = double(received.back().stamp_ns - received.front().stamp_ns) * 1e-9;
  EXPECT_GE(span_s, 2.0);
  const double rate_hz = double(received.size() - 1) / span_s;
  EXPECT_GE(rate_hz, 50) << received.size() << " messages over " << span_s << " s";
  EXPECT_LE(rate_hz, 100 * 1.05) << "more than rate_hz";
  fmt::print("NeedleToReference: {} messages over {:.2f} s of stamps: {:.1f} Hz\n", received.size(),
             span_s, rate_hz);
  const std::string output = stop(*server);
  EXPECT_TRUE(testing::contains(output, "tidal-igtlink: stopped after 1 clients")) << output;
}

TEST_F(IgtlinkServer, SendsTheBreathingAsTextAndTheNewestValuesToALateClientAtOnce) {
  auto server = start();
  Client client(port_);
  ASSERT_TRUE(client.connected());
  msg::SurrogateSample sample;
  sample.header = {1'700'000'000'500'000'000, 1};
  sample.volume_ml = 512.5;
  sample.flow_ml_s = -120;
  publish_surrogate(sample);
  std::optional<Received> got = client.next();
  ASSERT_TRUE(got);
  EXPECT_EQ(got->type, "STRING");
  EXPECT_EQ(got->device, "BreathingState");
  EXPECT_TRUE(got->crc_ok);
  EXPECT_EQ(got->stamp_ns, sample.header.stamp_ns);
  EXPECT_EQ(got->text, "volume_ml=512.5 flow_ml_s=-120.0 phase=exhale quality=good seq=1");

  sample.header = {1'700'000'000'520'000'000, 2};
  sample.volume_ml = 100.25;
  sample.flow_ml_s = 250;
  sample.quality = msg::SurrogateSample::QUALITY_OUT_OF_RANGE;
  publish_surrogate(sample);
  got = client.next();
  ASSERT_TRUE(got);
  EXPECT_EQ(got->text, "volume_ml=100.2 flow_ml_s=250.0 phase=inhale quality=out-of-range seq=2");
  const NeedleState needle = publish_needle(7, stamp_of(7));
  got = client.next();
  ASSERT_TRUE(got);
  expect_needle(*got, needle);

  // A client that comes now is sent both newest values before anything new is published.
  Client late(port_);
  ASSERT_TRUE(late.connected());
  std::map<std::string, Received> first;
  for (int k = 0; k < 2; ++k)
    if (auto message = late.next()) first[message->type] = *message;
  ASSERT_EQ(first.size(), 2u);
  expect_needle(first["TRANSFORM"], needle);
  EXPECT_EQ(first["STRING"].stamp_ns, sample.header.stamp_ns);
  stop(*server);
}

TEST_F(IgtlinkServer, AClientSendingUnknownTypesAndGarbageDisturbsNoOther) {
  auto server = start("rate_hz = 1000\n");
  Client good(port_), bad(port_);
  ASSERT_TRUE(good.connected());
  ASSERT_TRUE(bad.connected());
  // What the bad client sends, a piece at each step: unknown types (one in OpenIGTLink 3's
  // header version 2), a header-only query, a message cut across steps; later garbage.
  std::vector<std::byte> unknown;
  for (const auto& m : {foreign_message("TIDAL_THING", 10'000), foreign_message("GET_TRANS", 0),
                        foreign_message("COMMAND", 300, 2), foreign_message("IMAGE", 70'000)})
    unknown.insert(unknown.end(), m.begin(), m.end());
  const std::size_t piece = unknown.size() / 7 + 1;
  std::vector<std::byte> garbage(200);
  for (std::size_t k = 0; k < garbage.size(); ++k) garbage[k] = std::byte((k * 131 + 7) % 251);
  garbage[0] = std::byte{0x47}, garbage[1] = std::byte{0x45};  // "GE": no header version

  // In lock step: the good client must get every state, in order, whatever the bad one does.
  std::vector<std::uint64_t> want, got;
  for (std::uint64_t i = 1; i <= 60; ++i) {
    const NeedleState state = publish_needle(i, stamp_of(i));
    want.push_back(state.header.stamp_ns);
    const std::optional<Received> message = good.next_transform();
    ASSERT_TRUE(message) << "the good client got nothing after state " << i;
    expect_needle(*message, state);
    got.push_back(message->stamp_ns);
    if (i >= 10 && i < 17) {  // the unknown messages, in 7 pieces
      const std::size_t at = (i - 10) * piece;
      ASSERT_TRUE(
          bad.send({unknown.begin() + std::ptrdiff_t(std::min(at, unknown.size())),
                    unknown.begin() + std::ptrdiff_t(std::min(at + piece, unknown.size()))}));
    }
    if (i == 25) {  // still connected after the unknown types: it is sent the needle
      std::optional<Received> latest;
      while (auto message = bad.next_transform()) {
        latest = message;
        if (message->stamp_ns == state.header.stamp_ns) break;
      }
      ASSERT_TRUE(latest) << "the client that sent unknown types was dropped";
      EXPECT_EQ(latest->stamp_ns, state.header.stamp_ns);
    }
    if (i == 30) {
      ASSERT_TRUE(bad.send(garbage));
    }
  }
  EXPECT_EQ(got, want);
  while (bad.next()) {
  }
  EXPECT_TRUE(bad.closed_by_server()) << "the client that sent garbage is still connected";
  const std::string output = stop(*server);
  EXPECT_TRUE(testing::contains(output, "sent garbage: header version 18245")) << output;
  EXPECT_TRUE(testing::contains(output, "(1 dropped for garbage")) << output;
  EXPECT_TRUE(testing::contains(output, "; 4 incoming messages skipped")) << output;
}

// A socket that connects with a small receive buffer and is never read, until drain().
class SilentClient {
 public:
  explicit SilentClient(int port) : fd_(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0)) {
    const int size = 4096;
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &size, sizeof size);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(std::uint16_t(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0;
  }
  ~SilentClient() { ::close(fd_); }
  bool connected() const { return connected_; }
  // Reads at last, until a TRANSFORM stamped `last_stamp` arrives (or 10 s of silence), every
  // message unpacked by libopenigtlink from the byte stream.
  std::vector<Received> drain(std::uint64_t last_stamp) {
    std::vector<Received> messages;
    std::vector<std::byte> bytes;
    std::size_t at = 0;
    pollfd ready{fd_, POLLIN, 0};
    while (::poll(&ready, 1, 10'000) == 1) {
      std::byte chunk[65536];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n <= 0) break;
      bytes.insert(bytes.end(), chunk, chunk + n);
      while (bytes.size() - at >= IGTL_HEADER_SIZE) {
        auto header = igtl::MessageHeader::New();
        header->InitPack();
        std::memcpy(header->GetPackPointer(), bytes.data() + at, IGTL_HEADER_SIZE);
        header->Unpack();
        const std::size_t size = std::size_t(header->GetBodySizeToRead());
        if (bytes.size() - at < IGTL_HEADER_SIZE + size) break;
        Received message;
        unpack_body(header, bytes.data() + at + IGTL_HEADER_SIZE, message);
        messages.push_back(message);
        at += IGTL_HEADER_SIZE + size;
        if (message.type == "TRANSFORM" && message.stamp_ns == last_stamp) return messages;
      }
    }
    return messages;
  }

 private:
  int fd_;
  bool connected_ = false;
};

TEST_F(IgtlinkServer, AClientThatNeverReadsStallsNoOtherAndGetsTheNewestValueWhenItReads) {
  auto server = start("rate_hz = 1000\n");
  SilentClient silent(port_);
  ASSERT_TRUE(silent.connected());
  Client good(port_);
  ASSERT_TRUE(good.connected());
  // Far more than the silent client's socket buffers hold (~40 KB, ~400 transforms).
  constexpr std::uint64_t kStates = 1000;
  std::vector<std::uint64_t> want, got;
  NeedleState last;
  for (std::uint64_t i = 1; i <= kStates; ++i) {
    last = publish_needle(i, stamp_of(i));
    want.push_back(last.header.stamp_ns);
    const std::optional<Received> message = good.next_transform();
    ASSERT_TRUE(message) << "the good client got nothing after state " << i;
    expect_needle(*message, last);
    got.push_back(message->stamp_ns);
  }
  EXPECT_EQ(got, want);
  // The silent client reads at last: whole messages with valid CRCs, in order, ending with the
  // newest state; the ones it could not take were replaced, not queued without end.
  const std::vector<Received> late = silent.drain(last.header.stamp_ns);
  ASSERT_FALSE(late.empty());
  expect_needle(late.back(), last);
  for (std::size_t k = 0; k < late.size(); ++k) {
    EXPECT_TRUE(late[k].crc_ok) << k;
    if (k > 0) {
      EXPECT_GT(late[k].stamp_ns, late[k - 1].stamp_ns) << k;
    }
  }
  EXPECT_LT(late.size(), kStates) << "nothing was replaced: the client was never stalled";
  const std::string output = stop(*server);
  const std::string replaced = fmt::format("; {} replaced unsent", kStates - late.size());
  EXPECT_TRUE(testing::contains(output, replaced)) << output;
}

TEST_F(IgtlinkServer, RefusesClientsBeyondMaxClientsAndServesTheOthers) {
  auto server = start("max_clients = 1\n");
  Client first(port_);
  ASSERT_TRUE(first.connected());
  publish_needle(1, stamp_of(1));
  ASSERT_TRUE(first.next_transform());
  Client second(port_);
  ASSERT_TRUE(second.connected());  // the kernel accepts; the server closes it at once
  EXPECT_FALSE(second.next());
  EXPECT_TRUE(second.closed_by_server());
  const NeedleState state = publish_needle(2, stamp_of(2));
  const std::optional<Received> message = first.next_transform();
  ASSERT_TRUE(message);
  expect_needle(*message, state);
  const std::string output = stop(*server);
  EXPECT_TRUE(testing::contains(output, "1 refused beyond max_clients")) << output;
}

TEST_F(IgtlinkServer, SaysThatATopicOfAnotherTypeCannotBeReadAndServesTheOther) {
  auto server = start();
  Client client(port_);
  ASSERT_TRUE(client.connected());
  bus::Publisher<msg::SurrogateSample> wrong("/haptics/needle");  // not a NeedleState
  msg::SurrogateSample sample;
  sample.header = {1'700'000'000'000'000'001, 1};
  EXPECT_NE(wrong.publish(sample), 0u);
  publish_surrogate(sample);
  const std::optional<Received> got = client.next();
  ASSERT_TRUE(got);
  EXPECT_EQ(got->type, "STRING");
  const std::string output = stop(*server);
  EXPECT_TRUE(testing::contains(output, "tidal-igtlink: cannot read /haptics/needle: ")) << output;
  EXPECT_TRUE(testing::contains(output, " 0 NeedleToReference and 1 BreathingState")) << output;
}

TEST_F(IgtlinkServer, ExitsOneForABadFileOrATakenPortAndTwoForBadUsage) {
  std::ofstream(config_) << "port = 70000\n";
  testing::Result result = testing::run({TIDAL_IGTLINK_EXE, "--config", config_.string()});
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_TRUE(testing::contains(result.output, config_.string() + ":1:8: key \"port\""))
      << result.output;

  auto server = start();
  std::ofstream(config_) << fmt::format("address = \"127.0.0.1\"\nport = {}\n", port_);
  result = testing::run({TIDAL_IGTLINK_EXE, "--config", config_.string()});
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_TRUE(testing::contains(
      result.output, fmt::format("port {}: cannot listen: Address already in use", port_)))
      << result.output;
  stop(*server);

  result = testing::run({TIDAL_IGTLINK_EXE});
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(testing::contains(result.output, "--config")) << result.output;
}

}  // namespace
}  // namespace tidal
