// tidal-igtlink's clients (services/igtlink/client.cpp): headers told from garbage, incoming
// messages skipped by their body size however the bytes arrive, and the drop policy of the
// send queue on a socket pair whose far end does not read.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <igtlMessageHeader.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "services/igtlink/client.hpp"
#include "services/igtlink/messages.hpp"

namespace tidal::services::igtlink {
namespace {

std::vector<std::byte> bytes_of(std::span<const std::byte> bytes) {
  return {bytes.begin(), bytes.end()};
}

// A well-formed message of any type and body, packed by hand as a foreign client would.
std::vector<std::byte> message(const char* type, std::size_t body_bytes,
                               std::uint16_t version = 1) {
  igtl_header header{};
  header.version = version;
  std::memcpy(header.name, type, std::min(std::strlen(type), sizeof header.name));
  std::memcpy(header.device_name, "Client", 6);
  header.body_size = body_bytes;
  igtl_header_convert_byte_order(&header);
  std::vector<std::byte> bytes(sizeof header + body_bytes, std::byte{0xAB});
  std::memcpy(bytes.data(), &header, sizeof header);
  return bytes;
}

std::span<const std::byte, 58> header(const std::vector<std::byte>& bytes) {
  return std::span<const std::byte, 58>(bytes.data(), 58);
}

TEST(HeaderProblem, IsNoneForOpenIgtLinkVersionsOneAndTwo) {
  EXPECT_EQ(header_problem(header(message("TRANSFORM", 48))), "");
  EXPECT_EQ(header_problem(header(message("GET_TRANS", 0))), "");
  EXPECT_EQ(header_problem(header(message("TIDAL_NEW", 10, 2))), "");
  MessagePacker packer;
  EXPECT_EQ(header_problem(header(bytes_of(packer.string("A", "b", 0)))), "");
}

TEST(HeaderProblem, NamesAWrongVersionTypeDeviceOrSize) {
  EXPECT_EQ(header_problem(header(message("TRANSFORM", 48, 0))),
            "header version 0 (OpenIGTLink has 1 and 2)");
  EXPECT_EQ(header_problem(header(message("TRANSFORM", 48, 3))),
            "header version 3 (OpenIGTLink has 1 and 2)");
  EXPECT_EQ(header_problem(header(message("", 48))),
            "a message type that is not a name of printable ASCII");
  EXPECT_EQ(header_problem(header(message("TRANS\x01", 48))),
            "a message type that is not a name of printable ASCII");
  std::vector<std::byte> bad_device = message("STRING", 4);
  bad_device[2 + 12 + 3] = std::byte{0xFF};
  EXPECT_EQ(header_problem(header(bad_device)),
            "a STRING message whose device name is not printable ASCII");
  igtl_header big{};
  big.version = 1;
  std::memcpy(big.name, "IMAGE", 5);
  big.body_size = kMaxBodyBytes + 1;
  igtl_header_convert_byte_order(&big);
  std::array<std::byte, 58> raw;
  std::memcpy(raw.data(), &big, 58);
  EXPECT_EQ(header_problem(raw),
            "a IMAGE message of 1073741825 bytes (at most 1073741824 are taken)");
}

TEST(IncomingStream, SkipsEveryMessageByItsBodySizeHoweverTheBytesAreCut) {
  std::vector<std::byte> stream;
  for (const auto& m : {message("GET_TRANS", 0), message("TIDAL_NEW", 5000), message("STATUS", 30),
                        message("IMAGE", 70000, 2), message("GET_STATUS", 0)})
    stream.insert(stream.end(), m.begin(), m.end());
  for (std::size_t cut :
       {std::size_t(1), std::size_t(7), std::size_t(58), std::size_t(4096), stream.size()}) {
    IncomingStream incoming;
    for (std::size_t at = 0; at < stream.size(); at += cut)
      ASSERT_EQ(incoming.consume(std::span(stream).subspan(at, std::min(cut, stream.size() - at))),
                "")
          << "cut " << cut << " at " << at;
    EXPECT_EQ(incoming.messages(), 5u) << "cut " << cut;
    EXPECT_EQ(incoming.last_type(), "GET_STATUS");
  }
}

TEST(IncomingStream, EndsAtAHeaderThatIsGarbage) {
  std::vector<std::byte> stream = message("TIDAL_NEW", 100);
  const char garbage[] = "GET / HTTP/1.1\r\nHost: localhost:18944\r\n\r\n......................";
  for (char c : garbage) stream.push_back(std::byte(c));
  IncomingStream incoming;
  EXPECT_EQ(incoming.consume(stream), "header version 18245 (OpenIGTLink has 1 and 2)");
  EXPECT_EQ(incoming.messages(), 1u);
}

// A connected pair: the client's end non-blocking with a small send buffer, the far end ours.
struct SocketPair {
  SocketPair() {
    int fds[2];
    EXPECT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK, 0, fds), 0);
    const int size = 4096;
    ::setsockopt(fds[0], SOL_SOCKET, SO_SNDBUF, &size, sizeof size);
    ours = fds[1];
    client = std::make_unique<Client>(fds[0], "pair");
  }
  ~SocketPair() { ::close(ours); }
  // Everything the far end has been sent so far.
  std::vector<std::byte> read_all() {
    std::vector<std::byte> all;
    std::byte chunk[8192];
    while (true) {
      const ssize_t n = ::recv(ours, chunk, sizeof chunk, MSG_DONTWAIT);
      if (n <= 0) return all;
      all.insert(all.end(), chunk, chunk + n);
    }
  }
  std::unique_ptr<Client> client;
  int ours = -1;
};

// The TRANSFORMs in a byte stream, each checked whole with its CRC: their x translations.
std::vector<float> transforms_in(const std::vector<std::byte>& stream) {
  std::vector<float> xs;
  std::size_t at = 0;
  while (at + IGTL_HEADER_SIZE <= stream.size()) {
    auto header = igtl::MessageHeader::New();
    header->InitPack();
    std::memcpy(header->GetPackPointer(), stream.data() + at, IGTL_HEADER_SIZE);
    header->Unpack();
    const std::size_t body = std::size_t(header->GetBodySizeToRead());
    EXPECT_LE(at + IGTL_HEADER_SIZE + body, stream.size()) << "a message cut short";
    if (at + IGTL_HEADER_SIZE + body > stream.size()) break;
    auto transform = igtl::TransformMessage::New();
    transform->SetMessageHeader(header);
    transform->AllocatePack();
    std::memcpy(transform->GetPackBodyPointer(), stream.data() + at + IGTL_HEADER_SIZE, body);
    EXPECT_TRUE(transform->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) << "CRC";
    igtl::Matrix4x4 m;
    transform->GetMatrix(m);
    xs.push_back(m[0][3]);
    at += IGTL_HEADER_SIZE + body;
  }
  EXPECT_EQ(at, stream.size()) << "bytes after the last whole message";
  return xs;
}

std::vector<std::byte> transform_with_x(MessagePacker& packer, float x) {
  Matrix m{};
  for (int i = 0; i < 4; ++i) m[i][i] = 1;
  m[0][3] = x;
  return bytes_of(packer.transform("NeedleToReference", m, 0));
}

TEST(Client, SendsEverythingInOrderToAClientThatReads) {
  SocketPair pair;
  MessagePacker packer;
  std::vector<float> received;
  for (int i = 1; i <= 100; ++i) {
    pair.client->queue(Stream::needle, transform_with_x(packer, float(i)));
    ASSERT_TRUE(pair.client->send_some());
    for (float x : transforms_in(pair.read_all())) received.push_back(x);
  }
  ASSERT_EQ(received.size(), 100u);
  for (int i = 1; i <= 100; ++i) EXPECT_EQ(received[std::size_t(i - 1)], float(i));
  EXPECT_EQ(pair.client->replaced(), 0u);
  EXPECT_FALSE(pair.client->has_unsent());
}

TEST(Client, GivesAClientThatDoesNotReadTheNewestValueLateInWholeMessages) {
  SocketPair pair;
  MessagePacker packer;
  constexpr int kCount = 5000;  // far more than the socket holds
  for (int i = 1; i <= kCount; ++i) {
    pair.client->queue(Stream::needle, transform_with_x(packer, float(i)));
    ASSERT_TRUE(pair.client->send_some());
  }
  EXPECT_TRUE(pair.client->has_unsent());
  EXPECT_GT(pair.client->replaced(), 0u);
  EXPECT_EQ(pair.client->queued(), std::uint64_t(kCount));
  // The far end reads at last: whole messages with valid CRCs, in order, ending in the newest.
  std::vector<float> received;
  for (int round = 0; round < 100 && pair.client->has_unsent(); ++round) {
    for (float x : transforms_in(pair.read_all())) received.push_back(x);
    ASSERT_TRUE(pair.client->send_some());
  }
  for (float x : transforms_in(pair.read_all())) received.push_back(x);
  ASSERT_FALSE(received.empty());
  EXPECT_EQ(received.back(), float(kCount));
  EXPECT_TRUE(std::is_sorted(received.begin(), received.end()));
  EXPECT_EQ(received.size() + pair.client->replaced(), std::size_t(kCount));
}

TEST(Client, SendsTheStreamsInTheOrderTheyWereQueued) {
  SocketPair pair;
  MessagePacker packer;
  pair.client->queue(Stream::breathing, bytes_of(packer.string("BreathingState", "a", 0)));
  pair.client->queue(Stream::needle, transform_with_x(packer, 1));
  ASSERT_TRUE(pair.client->send_some());
  const std::vector<std::byte> sent = pair.read_all();
  auto header = igtl::MessageHeader::New();
  header->InitPack();
  std::memcpy(header->GetPackPointer(), sent.data(), IGTL_HEADER_SIZE);
  header->Unpack();
  EXPECT_STREQ(header->GetDeviceType(), "STRING");
}

TEST(Client, FailsReceivingWhenThePeerClosesOrSendsGarbageAndSkipsTheRest) {
  SocketPair pair;
  const std::vector<std::byte> unknown = message("TIDAL_NEW", 3000);
  ASSERT_EQ(::send(pair.ours, unknown.data(), unknown.size(), 0), ssize_t(unknown.size()));
  EXPECT_TRUE(pair.client->receive_some());
  EXPECT_EQ(pair.client->incoming().messages(), 1u);
  EXPECT_FALSE(pair.client->sent_garbage());
  const char garbage[64] = "\xff\xff this is not OpenIGTLink";
  ASSERT_EQ(::send(pair.ours, garbage, sizeof garbage, 0), ssize_t(sizeof garbage));
  EXPECT_FALSE(pair.client->receive_some());
  EXPECT_TRUE(pair.client->sent_garbage());
  EXPECT_EQ(pair.client->problem(), "sent garbage: header version 65535 (OpenIGTLink has 1 and 2)");

  SocketPair closed;
  ::shutdown(closed.ours, SHUT_WR);
  EXPECT_FALSE(closed.client->receive_some());
  EXPECT_FALSE(closed.client->sent_garbage());
  EXPECT_EQ(closed.client->problem(), "closed the connection");
}

}  // namespace
}  // namespace tidal::services::igtlink
