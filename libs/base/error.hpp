// The one base of every exception Tidal throws. Its message is the whole story in one line:
// what failed, where (file:line:key, topic, device, flag) and what to do, so that a main can
// print it as it is and exit 1:
//
//   struct IoError : tidal::Error { using Error::Error; };
//   throw IoError(fmt::format("{}: truncated after {} bytes: write it again", file, size));
//
//   catch (const tidal::Error& error) { fmt::print(stderr, "tidal: {}\n", error.what()); }
//
// Exceptions are for set-up and for commands; paths that must not throw (a device read per
// sample, publish, per-voxel code) return a tidal::Result instead (base/result.hpp).
#pragma once

#include <stdexcept>

namespace tidal {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace tidal
