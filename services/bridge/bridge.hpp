// The bridge (docs/multi-host.md): chosen bus topics out to DDS and DDS topics into the bus,
// named as ROS 2 names them, so that another host's bridge, a ROS 2 node and `ros2 topic`
// read and write them. Samples cross as CDR bytes, the same bytes a Tidal log holds:
//
//   Bridge bridge(load_config("host-a.toml"));   // DDS participant, readers and writers
//   bridge.run(stop);                            // until `stop` is set
//
// The thread that calls run() prints a line whenever the number of DDS readers of an out
// topic, or writers of an in topic, changes ("tidal-bridge: in /model/info: 1 DDS writer").
// Out: one thread per topic reads every bus sample in order (futex wait, no polling), encodes
// it and writes it to its DDS writer; the bus's own publisher never waits for the bridge.
// In: Cyclone's own thread that delivers a DDS sample decodes it into a loaned bus slot and
// publishes it (a listener: no thread wakes up in between); samples that do not decode are
// counted, never published.
// Construction throws BridgeError (DDS) or bus::Error (a bus topic); run() never throws.
#pragma once

#include <dds/dds.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "base/error.hpp"
#include "services/bridge/config.hpp"

namespace tidal::services::bridge {

// The DDS side could not be set up: the message says what and what to do.
struct BridgeError : Error {
  using Error::Error;
};

class Bridge {
 public:
  explicit Bridge(const BridgeConfig& config);
  ~Bridge();
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  // Bridges until `stop` is set, which it sees within `wake_every`.
  void run(const std::atomic<bool>& stop,
           std::chrono::nanoseconds wake_every = std::chrono::milliseconds(100));

  // One line per topic, after run() returned: "out /breathing/surrogate → rt/breathing/surrogate:
  // 3000 written to DDS, …", and for topics in, the samples DDS reported lost.
  std::vector<std::string> summary() const;

 private:
  struct Topic;
  void forward_out(Topic& topic, const std::atomic<bool>& stop, std::chrono::nanoseconds wake);
  static void take_in(Topic& topic);
  void report_matches(Topic& topic);

  BridgeConfig config_;
  dds_entity_t participant_ = 0;
  std::vector<std::unique_ptr<Topic>> topics_;
};

}  // namespace tidal::services::bridge
