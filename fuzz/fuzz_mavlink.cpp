// libFuzzer target: the MAVLink parser over arbitrary bytes, fed whole and in pieces (the first
// byte picks the piece size). Both feedings must give the same packets; nothing may crash.
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "egoflow/mavlink/protocol.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::size_t piece = std::size_t(data[0] % 64) + 1;
  using egoflow::mavlink::Packet;
  std::vector<std::uint32_t> whole, pieces;
  egoflow::mavlink::Parser a, b;
  a.feed(data + 1, size - 1, [&](const Packet& p) { whole.push_back(p.msgid); });
  for (std::size_t i = 1; i < size; i += piece)
    b.feed(data + i, std::min(piece, size - i), [&](const Packet& p) { pieces.push_back(p.msgid); });
  if (whole != pieces) std::abort();
  return 0;
}
