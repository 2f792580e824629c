#pragma once

#include <stdexcept>
#include <string>

namespace tidal::bus {

// Thrown by constructors and by set-up calls only, never on a hot path. The message says
// what failed, on which topic or file, and what to do.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace tidal::bus
