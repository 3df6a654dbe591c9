// libFuzzer target: the MAVLink parser over arbitrary bytes, fed whole and in pieces (the first
// byte picks the piece size). Both feedings must give the same packets; nothing may crash. Then
// the same bytes as what an autopilot said on a link: the connection's handling of every message
// (samples, TIMESYNC, the yaw it keeps for NED) must not crash and its yaw must be finite; once
// without a key, once with the key the seed corpus' signed stream (node-mavlink's) was signed
// with, the pieces coming from two addresses in turn (who is the autopilot, who is not).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include "egoflow/mavlink/connection.hpp"
#include "egoflow/mavlink/protocol.hpp"

namespace {
class OnceLink final : public egoflow::mavlink::Link {
 public:
  OnceLink(const std::uint8_t* d, std::size_t n, std::size_t piece) : d_(d), n_(n), piece_(piece) {}
  bool send(const std::uint8_t*, std::size_t) override { return true; }
  std::size_t receive(std::uint8_t* p, std::size_t n, egoflow::mavlink::Address& from) override {
    const std::size_t k = std::min({n, n_ - pos_, piece_});
    std::memcpy(p, d_ + pos_, k);
    pos_ += k;
    from.size = 4;
    from.bytes = {};
    from.bytes[0] = std::uint8_t(++count_ % 2);  // two peers, in turn
    return k;
  }

 private:
  const std::uint8_t* d_;
  std::size_t n_, piece_, pos_ = 0, count_ = 0;
};
}  // namespace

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
  for (const bool keyed : {false, true}) {
    egoflow::mavlink::ConnectionOptions co;
    if (keyed) co.signing_key = egoflow::mavlink::key_from_passphrase("egoflow signing test");
    egoflow::mavlink::Connection conn(std::make_unique<OnceLink>(data + 1, size - 1, 64 * piece), co);
    conn.on_gyro([](const egoflow::GyroSample&) {});
    conn.on_attitude([](const egoflow::AttitudeSample&) {});
    conn.on_range([](const egoflow::RangeSample&) {});
    for (int i = 0; i < 8; ++i) conn.poll();  // 8 × 64 pieces of at least 64 bytes: every byte
    for (double t : {-1e9, 0.0, 1.0, 1e3, 5e6}) {
      double yaw = 0;
      if (conn.autopilot_yaw(t, yaw) && !std::isfinite(yaw)) std::abort();
    }
    (void)egoflow::mavlink::describe(conn.health(), conn.now_s());
    (void)egoflow::mavlink::short_status(conn.health());
  }
  return 0;
}
