// A Cyclone DDS type whose samples are CDR bytes as they are, encapsulation header included,
// the way rmw_cyclonedds publishes and takes pre-serialized ROS 2 messages: no IDL and no
// (de)serializer in Cyclone, so the bytes on the wire are exactly the bytes Tidal encoded.
//
//   CdrTopic info = create_cdr_topic(participant, "rt/model/info", "tidal_msgs::…", qos);
//   ddsi_serdata* sample = make_cdr_sample(info.type, size);  // fill cdr_bytes(sample) …
//   dds_writecdr(writer, sample);                             // … which takes the reference
//
//   ddsi_serdata* taken; dds_sample_info_t info;
//   if (dds_takecdr(reader, &taken, 1, &info, DDS_ANY_STATE) == 1) {
//     use(cdr_bytes(taken));
//     ddsi_serdata_unref(taken);
//   }
//
// The type has no key (one instance per topic, as in ROS 2). Cyclone calls the type's
// functions from any of its threads; they touch only the sample they are given.
#pragma once

#include <dds/dds.h>

#include <cstddef>
#include <span>
#include <string>

struct ddsi_serdata;
struct ddsi_sertype;

namespace tidal::services::bridge {

struct CdrTopic {
  dds_entity_t topic;        // Cyclone's negative return code when it could not be created
  const ddsi_sertype* type;  // the type Cyclone uses: valid while the topic, or a reader or
                             // writer of it, exists
};

// A topic of `type_name` on `participant` whose samples are CDR bytes.
CdrTopic create_cdr_topic(dds_entity_t participant, const std::string& topic_name,
                          const std::string& type_name, const dds_qos_t* qos);

// A sample of the CDR type `type` holding `size` zero bytes, one reference held by the caller
// (dds_writecdr takes it over).
ddsi_serdata* make_cdr_sample(const ddsi_sertype* type, std::size_t size);

// The bytes of a sample of the CDR type (made here, or taken from a reader of such a topic).
std::span<std::byte> cdr_bytes(ddsi_serdata* sample);
std::span<const std::byte> cdr_bytes(const ddsi_serdata* sample);

}  // namespace tidal::services::bridge
