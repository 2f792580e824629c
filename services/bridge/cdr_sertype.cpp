#include "services/bridge/cdr_sertype.hpp"

#include <dds/ddsi/ddsi_serdata.h>
#include <dds/ddsi/ddsi_sertype.h>
#include <dds/ddsi/q_radmin.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <vector>

namespace tidal::services::bridge {

namespace {

// A sample: its bytes, padded with zeros to a multiple of 4 (Cyclone may copy up to there).
struct CdrSample : ddsi_serdata {
  CdrSample(const ddsi_sertype* type, ddsi_serdata_kind kind, std::size_t bytes)
      : size(bytes), data((bytes + 3) / 4 * 4) {
    ddsi_serdata_init(this, type, kind);
  }
  std::size_t size;
  std::vector<std::byte> data;
};

CdrSample* sample_of(ddsi_serdata* d) {
  return static_cast<CdrSample*>(d);
}
const CdrSample* sample_of(const ddsi_serdata* d) {
  return static_cast<const CdrSample*>(d);
}

// ROS 2 types have no key: every sample is of the one instance.
bool equal_keys(const ddsi_serdata*, const ddsi_serdata*) {
  return true;
}

uint32_t size_of(const ddsi_serdata* d) {
  return static_cast<uint32_t>(sample_of(d)->size);
}

void free_sample(ddsi_serdata* d) {
  delete sample_of(d);
}

// Received: the fragments of one sample, which may overlap, in order of their offsets.
ddsi_serdata* from_fragments(const ddsi_sertype* type, ddsi_serdata_kind kind,
                             const nn_rdata* fragment, size_t size) {
  auto* d = new CdrSample(type, kind, size);
  std::uint32_t done = 0;
  for (; fragment != nullptr && done < size; fragment = fragment->nextfrag) {
    if (fragment->maxp1 <= done) continue;
    const auto* payload = NN_RMSG_PAYLOADOFF(fragment->rmsg, NN_RDATA_PAYLOAD_OFF(fragment));
    const std::uint32_t end = std::min<std::uint32_t>(fragment->maxp1, std::uint32_t(size));
    std::memcpy(d->data.data() + done, payload + (done - fragment->min), end - done);
    done = end;
  }
  return d;
}

ddsi_serdata* from_iovecs(const ddsi_sertype* type, ddsi_serdata_kind kind,
                          ddsrt_msg_iovlen_t count, const ddsrt_iovec_t* iov, size_t size) {
  auto* d = new CdrSample(type, kind, size);
  std::size_t done = 0;
  for (ddsrt_msg_iovlen_t i = 0; i < count && done < size; ++i) {
    const std::size_t n = std::min<std::size_t>(iov[i].iov_len, size - done);
    std::memcpy(d->data.data() + done, iov[i].iov_base, n);
    done += n;
  }
  return d;
}

ddsi_serdata* from_keyhash(const ddsi_sertype* type, const ddsi_keyhash*) {
  return new CdrSample(type, SDK_KEY, 0);
}

// Only a key (for dispose and unregister), which these types do not have; application samples
// are written as bytes with dds_writecdr, never as C structures.
ddsi_serdata* from_application_sample(const ddsi_sertype* type, ddsi_serdata_kind kind,
                                      const void*) {
  return kind == SDK_KEY ? new CdrSample(type, SDK_KEY, 0) : nullptr;
}

void to_bytes(const ddsi_serdata* d, size_t offset, size_t size, void* out) {
  std::memcpy(out, sample_of(d)->data.data() + offset, size);
}

ddsi_serdata* to_bytes_reference(const ddsi_serdata* d, size_t offset, size_t size,
                                 ddsrt_iovec_t* reference) {
  reference->iov_base = const_cast<std::byte*>(sample_of(d)->data.data() + offset);
  reference->iov_len = static_cast<ddsrt_iov_len_t>(size);
  return ddsi_serdata_ref(d);
}

void release_bytes_reference(ddsi_serdata* d, const ddsrt_iovec_t*) {
  ddsi_serdata_unref(d);
}

bool to_application_sample(const ddsi_serdata*, void*, void**, void*) {
  return false;  // read with dds_takecdr, never as a C structure
}

ddsi_serdata* to_untyped(const ddsi_serdata* d) {
  auto* key = new CdrSample(d->type, SDK_KEY, 0);
  key->type = nullptr;
  return key;
}

bool untyped_to_application_sample(const ddsi_sertype*, const ddsi_serdata*, void*, void**, void*) {
  return true;  // no key fields to fill
}

size_t print(const ddsi_sertype*, const ddsi_serdata* d, char* out, size_t size) {
  const CdrSample* sample = sample_of(d);
  return static_cast<size_t>(std::snprintf(out, size, "%zu CDR bytes", sample->size));
}

void keyhash(const ddsi_serdata*, ddsi_keyhash* out, bool) {
  std::memset(out, 0, sizeof(*out));
}

const ddsi_serdata_ops kSampleOps = {
    .eqkey = equal_keys,
    .get_size = size_of,
    .from_ser = from_fragments,
    .from_ser_iov = from_iovecs,
    .from_keyhash = from_keyhash,
    .from_sample = from_application_sample,
    .to_ser = to_bytes,
    .to_ser_ref = to_bytes_reference,
    .to_ser_unref = release_bytes_reference,
    .to_sample = to_application_sample,
    .to_untyped = to_untyped,
    .untyped_to_sample = untyped_to_application_sample,
    .free = free_sample,
    .print = print,
    .get_keyhash = keyhash,
    .get_sample_size = nullptr,  // iceoryx shared memory: not used
    .from_iox_buffer = nullptr,
};

void free_type(ddsi_sertype* type) {
  ddsi_sertype_fini(type);
  delete type;
}

// There are no application samples of these types to allocate, zero or free.
void zero_samples(const ddsi_sertype*, void*, size_t) {}
void realloc_samples(void** pointers, const ddsi_sertype*, void*, size_t, size_t count) {
  std::fill(pointers, pointers + count, nullptr);
}
void free_samples(const ddsi_sertype*, void**, size_t, dds_free_op_t) {}

// Called only when the names and operations already agree: those are the whole type.
bool equal_types(const ddsi_sertype*, const ddsi_sertype*) {
  return true;
}
uint32_t hash_type(const ddsi_sertype*) {
  return 0;
}

size_t serialized_size(const ddsi_sertype*, const void*) {
  return SIZE_MAX;  // no application samples (SIZE_MAX is the error value)
}
bool serialize_into(const ddsi_sertype*, const void*, void*, size_t) {
  return false;
}

const ddsi_sertype_ops kTypeOps = {
    .version = ddsi_sertype_v0,
    .arg = nullptr,
    .free = free_type,
    .zero_samples = zero_samples,
    .realloc_samples = realloc_samples,
    .free_samples = free_samples,
    .equal = equal_types,
    .hash = hash_type,
    .type_id = nullptr,  // no XTypes type information: peers match by type name, as ROS 2 does
    .type_map = nullptr,
    .type_info = nullptr,
    .derive_sertype = nullptr,
    .get_serialized_size = serialized_size,
    .serialize_into = serialize_into,
};

}  // namespace

CdrTopic create_cdr_topic(dds_entity_t participant, const std::string& topic_name,
                          const std::string& type_name, const dds_qos_t* qos) {
  auto* type = new ddsi_sertype;
  ddsi_sertype_init_flags(type, type_name.c_str(), &kTypeOps, &kSampleOps,
                          DDSI_SERTYPE_FLAG_TOPICKIND_NO_KEY);
  type->allowed_data_representation = DDS_DATA_REPRESENTATION_FLAG_XCDR1;
  ddsi_sertype* used = type;
  const dds_entity_t topic =
      dds_create_topic_sertype(participant, topic_name.c_str(), &used, qos, nullptr, nullptr);
  if (topic < 0) {
    free_type(type);  // Cyclone takes the type only when it returns a topic
    return {topic, nullptr};
  }
  return {topic, used};
}

ddsi_serdata* make_cdr_sample(const ddsi_sertype* type, std::size_t size) {
  return new CdrSample(type, SDK_DATA, size);
}

std::span<std::byte> cdr_bytes(ddsi_serdata* sample) {
  CdrSample* d = sample_of(sample);
  return {d->data.data(), d->size};
}

std::span<const std::byte> cdr_bytes(const ddsi_serdata* sample) {
  const CdrSample* d = sample_of(sample);
  return {d->data.data(), d->size};
}

}  // namespace tidal::services::bridge
