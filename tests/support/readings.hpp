// A breathing device's read in a test that expects it to succeed: the reading (or nullopt when
// none came in time), with a test failure naming the message when the read failed.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <optional>

#include "services/spirometry/device.hpp"

namespace tidal::testing {

inline std::optional<services::spirometry::Reading> read_ok(services::spirometry::Device& device,
                                                            std::chrono::milliseconds timeout) {
  auto read = device.read(timeout);
  if (!read) {
    ADD_FAILURE() << "the read failed: " << read.error();
    return std::nullopt;
  }
  return *read;
}

}  // namespace tidal::testing
