// JSON view of any message, for the topic tools (`tidal topic echo --json`, `pub`) and tests.
// Objects keep the declaration order of the .msg file. Numbers stay exact: 64-bit integers
// are JSON integers (not strings), floats print with enough digits to read back the same.
// JSON has no NaN or infinity: those become null, and null reads back as NaN.
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>

#include "msg/descriptor.hpp"

namespace tidal::msg {

using Json = nlohmann::ordered_json;

// `message` as an object: nested messages as objects, arrays (in use) as arrays, strings
// as JSON strings. A string field holding invalid UTF-8 makes Json::dump() throw unless it
// is given an error handler (nlohmann::json::error_handler_t::replace).
Json to_json(const Descriptor& type, const void* message);

// Sets the fields of `message` (a valid message of `type`) named in `json`; fields it does
// not name keep their values. A trailing array takes at most the capacity_ the message
// already has. Returns nullopt on success, else the key path and what is wrong, e.g.
// "header.stamp_ns: expected an unsigned integer" or "headr: no such field in
// SurrogateSample". On failure the message is partly overwritten.
std::optional<std::string> from_json(const Descriptor& type, const Json& json, void* message);

template <Message T>
Json to_json(const T& message) {
  return to_json(T::descriptor(), &message);
}

}  // namespace tidal::msg
