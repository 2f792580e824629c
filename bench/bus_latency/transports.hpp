// The transports bus_latency compares, each in its own file.
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <vector>

#include "harness.hpp"

namespace tidal::bench {

// How long a reader waits for one message before it calls the run failed.
inline constexpr std::chrono::seconds kReceiveTimeout{20};

std::unique_ptr<Transport> make_tidal_transport();
// Bytes of a MotionField before its trailing array: what tidal carries besides the payload.
std::size_t tidal_fixed_bytes();
std::unique_ptr<Transport> make_uds_transport();
// Starts a private RouDi with mempools for these payload sizes; stops it when destroyed.
std::unique_ptr<Transport> make_iceoryx_transport(const std::vector<std::size_t>& payload_sizes);

}  // namespace tidal::bench
