// `${name}` and `${env:NAME}` in the strings of a launch file.
//
//   const Arguments args{{"size", "64"}};
//   substitute("--size ${size} in ${env:HOME}", args)   // "--size 64 in /root"
//
// `${env:NAME:-fallback}` gives the fallback where NAME is unset or empty, and `$$` is a
// literal `$`. What cannot be substituted is said in the words a launch-file error uses.
#pragma once

#include <map>
#include <string>
#include <string_view>

#include "base/result.hpp"

namespace tidal::launch {

// Values by argument name.
using Arguments = std::map<std::string, std::string, std::less<>>;

// `text` with every `${...}` replaced; a failure names the argument or variable and what to do.
Result<std::string> substitute(std::string_view text, const Arguments& args);

// "true"/"false" (also "1"/"0", "yes"/"no", and "" for false), or a comparison "A == B" /
// "A != B" of two words ("${spirometer} == modbus"), as `if` and `unless` read it.
Result<bool> truth_of(std::string_view text);

}  // namespace tidal::launch
