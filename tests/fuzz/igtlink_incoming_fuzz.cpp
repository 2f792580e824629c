// libFuzzer target for what tidal-igtlink reads from a client (services/igtlink/client.cpp):
// any bytes are skipped message by message by their headers' body sizes, or end at a header it
// names as garbage; never a crash or a hang. The same bytes cut into pieces (the sizes taken
// from the input) give the same messages and the same problem as in one piece.
// Built with Clang only (CMakeLists.txt). Seeds: tests/fuzz/corpus/igtlink_incoming.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <string>

#include "services/igtlink/client.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using tidal::services::igtlink::IncomingStream;
  const std::span<const std::byte> bytes(reinterpret_cast<const std::byte*>(data), size);
  IncomingStream whole;
  const std::string whole_problem = whole.consume(bytes);

  IncomingStream pieces;
  std::string pieces_problem;
  const std::size_t cut = size > 0 ? std::size_t(data[0]) % 97 + 1 : 1;
  for (std::size_t at = 0; at < size && pieces_problem.empty(); at += cut)
    pieces_problem = pieces.consume(bytes.subspan(at, std::min(cut, size - at)));
  if (pieces_problem != whole_problem || pieces.messages() != whole.messages()) std::abort();
  return 0;
}
