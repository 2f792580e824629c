// The raw-CDR Cyclone type (services/bridge/cdr_sertype.cpp): bytes written with dds_writecdr
// arrive byte for byte through dds_takecdr, over the network in fragments too. Two Cyclone
// domains of this process appear as one on the network (ExternalDomainId) on 127.0.0.1, so
// samples go through Cyclone's UDP path, not its in-process shortcut.
#include <gtest/gtest.h>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <random>
#include <thread>
#include <vector>

#include "services/bridge/cdr_sertype.hpp"

namespace tidal::services::bridge {
namespace {

using namespace std::chrono_literals;

class CdrSertype : public ::testing::Test {
 protected:
  void SetUp() override {
    // Ports follow the external domain id: one of this process's own, away from domain 0.
    const int external = 100 + ::getpid() % 100;
    const std::string config = fmt::format(
        "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/>"
        "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
        "<ExternalDomainId>{}</ExternalDomainId><ParticipantIndex>auto</ParticipantIndex><Peers>"
        "<Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>",
        external);
    for (const dds_domainid_t id : {dds_domainid_t(1), dds_domainid_t(2)}) {
      domains_.push_back(dds_create_domain(id, config.c_str()));
      ASSERT_GT(domains_.back(), 0) << dds_strretcode(domains_.back());
    }
    writer_participant_ = dds_create_participant(1, nullptr, nullptr);
    reader_participant_ = dds_create_participant(2, nullptr, nullptr);
    ASSERT_GT(writer_participant_, 0);
    ASSERT_GT(reader_participant_, 0);
    dds_qos_t* qos = dds_create_qos();
    dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(10));
    dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
    const CdrTopic out =
        create_cdr_topic(writer_participant_, "rt/test/raw", "test::Raw_", nullptr);
    const CdrTopic in = create_cdr_topic(reader_participant_, "rt/test/raw", "test::Raw_", nullptr);
    ASSERT_GT(out.topic, 0);
    ASSERT_GT(in.topic, 0);
    type_ = out.type;
    writer_ = dds_create_writer(writer_participant_, out.topic, qos, nullptr);
    reader_ = dds_create_reader(reader_participant_, in.topic, qos, nullptr);
    dds_delete_qos(qos);
    ASSERT_GT(writer_, 0);
    ASSERT_GT(reader_, 0);
    // Discovery over UDP: wait until the writer sees the reader.
    dds_publication_matched_status_t matched{};
    for (int i = 0; i < 200 && matched.current_count == 0; ++i) {
      dds_get_publication_matched_status(writer_, &matched);
      std::this_thread::sleep_for(25ms);
    }
    ASSERT_EQ(matched.current_count, 1u) << "the reader's domain was not discovered over lo";
  }
  void TearDown() override {
    for (const dds_entity_t domain : domains_) dds_delete(domain);
  }

  // Writes `bytes` as one sample and returns the bytes of the sample the reader takes.
  std::vector<std::byte> round_trip(const std::vector<std::byte>& bytes) {
    ddsi_serdata* sample = make_cdr_sample(type_, bytes.size());
    std::memcpy(cdr_bytes(sample).data(), bytes.data(), bytes.size());
    EXPECT_EQ(dds_writecdr(writer_, sample), DDS_RETCODE_OK);
    for (int i = 0; i < 400; ++i) {
      ddsi_serdata* taken = nullptr;
      dds_sample_info_t info;
      if (dds_takecdr(reader_, &taken, 1, &info, DDS_ANY_STATE) == 1) {
        const std::span<const std::byte> got = cdr_bytes(taken);
        std::vector<std::byte> copy(got.begin(), got.end());
        ddsi_serdata_unref(taken);
        if (info.valid_data) return copy;
      }
      std::this_thread::sleep_for(10ms);
    }
    ADD_FAILURE() << "no sample of " << bytes.size() << " bytes arrived";
    return {};
  }

  std::vector<dds_entity_t> domains_;
  dds_entity_t writer_participant_ = 0, reader_participant_ = 0, writer_ = 0, reader_ = 0;
  const ddsi_sertype* type_ = nullptr;
};

std::vector<std::byte> random_bytes(std::size_t size, unsigned seed) {
  std::mt19937 random(seed);
  std::vector<std::byte> bytes(size);
  for (std::byte& b : bytes) b = std::byte(random() & 0xff);
  if (size >= 4) bytes[0] = std::byte{0}, bytes[1] = std::byte{1};  // a CDR header
  return bytes;
}

TEST_F(CdrSertype, CarriesBytesAsTheyAreOfEverySize) {
  // Sizes that are no multiple of 4, and ones that Cyclone cuts into fragments (1344 bytes
  // each by default), one of them at a fragment boundary. RTPS pads an unfragmented payload to
  // a multiple of 4: a reader gets the bytes written, then up to 3 zero bytes (which CDR
  // decoders skip).
  unsigned seed = 1;
  for (const std::size_t size : {4u, 5u, 7u, 84u, 1343u, 1344u, 1345u, 2688u, 100'003u}) {
    const std::vector<std::byte> bytes = random_bytes(size, seed++);
    const std::vector<std::byte> got = round_trip(bytes);
    ASSERT_GE(got.size(), size);
    EXPECT_LE(got.size(), (size + 3) / 4 * 4) << size << " bytes";
    EXPECT_TRUE(std::equal(bytes.begin(), bytes.end(), got.begin())) << size << " bytes";
    EXPECT_TRUE(std::all_of(got.begin() + std::ptrdiff_t(size), got.end(),
                            [](std::byte b) { return b == std::byte{0}; }))
        << size << " bytes";
  }
}

}  // namespace
}  // namespace tidal::services::bridge
