// libFuzzer target: the MAVLink parser over arbitrary bytes, fed whole and in pieces (the first
// byte picks the piece size). Both feedings must give the same packets; nothing may crash. Then
// the same bytes as what an autopilot said on a link: the connection's handling of every message
// (samples, TIMESYNC, the yaw it keeps for NED) must not crash and its yaw must be finite.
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
  OnceLink(const std::uint8_t* d, std::size_t n) : d_(d), n_(n) {}
  bool send(const std::uint8_t*, std::size_t) override { return true; }
  std::size_t receive(std::uint8_t* p, std::size_t n, egoflow::mavlink::Address&) override {
    const std::size_t k = std::min(n, n_ - pos_);
    std::memcpy(p, d_ + pos_, k);
    pos_ += k;
    return k;
  }

 private:
  const std::uint8_t* d_;
  std::size_t n_, pos_ = 0;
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
  egoflow::mavlink::Connection conn(std::make_unique<OnceLink>(data + 1, size - 1), {});
  conn.on_gyro([](const egoflow::GyroSample&) {});
  conn.on_attitude([](const egoflow::AttitudeSample&) {});
  conn.on_range([](const egoflow::RangeSample&) {});
  for (int i = 0; i < 4; ++i) conn.poll();
  for (double t : {-1e9, 0.0, 1.0, 1e3, 5e6}) {
    double yaw = 0;
    if (conn.autopilot_yaw(t, yaw) && !std::isfinite(yaw)) std::abort();
  }
  (void)egoflow::mavlink::describe(conn.health(), conn.now_s());
  return 0;
}
