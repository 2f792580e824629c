// Prints CDR test vectors for cdr.mjs, one JSON line per message: for every message type
// (the station's and the test package's) and several seeds, a message filled by walking its
// descriptor with deterministic values that reach the edges (extreme integers, random float
// bit patterns, empty and full strings and arrays), as
//   {"type", "schema_text", "schema_hash", "value" (msg::to_json), "cdr_hex" (msg::encode_cdr)}.
#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <iostream>

#include "msg/all.hpp"
#include "msg/buffer.hpp"
#include "msg/cdr.hpp"
#include "msg/json.hpp"
#include "support/message_filler.hpp"
#include "test_msgs/all.hpp"

namespace {

using namespace tidal::msg;

constexpr int kSeeds = 6;
using tidal::testing::fill_message;
using tidal::testing::kFillTrailingCapacity;
using tidal::testing::Random;

std::string hex(const std::vector<std::byte>& bytes) {
  std::string out;
  for (const std::byte b : bytes) out += fmt::format("{:02x}", std::to_integer<unsigned>(b));
  return out;
}

}  // namespace

int main() {
  std::vector<const Descriptor*> types;
  for (const Descriptor* type : all_descriptors()) types.push_back(type);
  for (const Descriptor* type : test::all_descriptors()) types.push_back(type);
  for (const Descriptor* type : types) {
    for (int seed = 0; seed < kSeeds; ++seed) {
      Buffer buffer(*type, kFillTrailingCapacity);
      // Seed 0 of each type stays at its defaults: the .msg default values go on the wire.
      Random random(fnv1a_64(type->type_name) + static_cast<std::uint64_t>(seed));
      if (seed > 0) fill_message(*type, static_cast<std::byte*>(buffer.data()), seed, random);
      const Json line = {
          {"type", type->type_name},
          {"seed", seed},
          {"schema_text", type->schema_text},
          {"schema_hash", fmt::format("{:#018x}", type->schema_hash)},
          {"value", to_json(*type, buffer.data())},
          {"cdr_hex", hex(encode_cdr(*type, buffer.data()))},
      };
      std::cout << line.dump() << '\n';
    }
  }
  return 0;
}
