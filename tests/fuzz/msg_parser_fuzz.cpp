// libFuzzer target for the .msg parser of tools/msggen: any text must give a message spec
// and diagnostics, never a crash, a hang or a read out of bounds; a spec that passes the
// package check must also go through the emitter. Built with Clang only (CMakeLists.txt).
// Seeds: tests/fuzz/corpus/msg_parser and messages/*.msg.
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "emit.hpp"
#include "parse.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tidal::msggen;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<Diagnostic> errors;
  std::vector<MessageSpec> messages;
  messages.push_back(parse_message("Fuzzed", "Fuzzed.msg", text, errors));
  // A second message that nests the first, so the package checks and the schema text have
  // a dependency to follow.
  messages.push_back(
      parse_message("Outer", "Outer.msg", "Fuzzed inner\nFuzzed[<=3] more\n", errors));
  if (!errors.empty()) return 0;
  check_package(messages, "fuzz_msgs", errors);
  if (!errors.empty()) return 0;
  for (const MessageSpec& spec : messages) (void)schema_text(spec, messages, "fuzz_msgs");
  (void)generate(messages, Options{});
  return 0;
}
