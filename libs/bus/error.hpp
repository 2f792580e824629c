#pragma once

#include <string>

#include "base/error.hpp"

namespace tidal::bus {

// Thrown by constructors and by set-up calls only, never on a hot path. The message says
// what failed, on which topic or file, and what to do.
class Error : public tidal::Error {
 public:
  using tidal::Error::Error;
};

}  // namespace tidal::bus
