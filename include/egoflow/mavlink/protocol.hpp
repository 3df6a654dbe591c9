#pragma once
// egoflow::mavlink — MAVLink 2 framing for the messages egoflow sends and reads. No MAVLink C
// library is packaged for Debian, so the framing is written here (and checked in the tests against
// an independent implementation, node-mavlink): the wire layout of each message (fields sorted by
// type size, extensions last), the CRC-16/MCRF4XX (X.25) over header and payload plus the
// message's CRC_EXTRA, and MAVLink 2's truncation of trailing zero bytes in the payload.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace egoflow::mavlink {

namespace msg {
constexpr std::uint32_t heartbeat = 0, scaled_imu = 26, attitude = 30, attitude_quaternion = 31, optical_flow = 100,
                        vision_speed_estimate = 103, highres_imu = 105, optical_flow_rad = 106, timesync = 111,
                        distance_sensor = 132, odometry = 331;
}

/// CRC_EXTRA of a message this module knows (from common.xml), −1 for any other.
int crc_extra(std::uint32_t msgid) noexcept;
/// The payload's full (untruncated) length of a message this module knows, 0 for any other.
std::size_t payload_length(std::uint32_t msgid) noexcept;

/// CRC-16/MCRF4XX, the X.25 CRC MAVLink uses (poly 0x1021 reflected, init 0xFFFF, no final xor).
inline std::uint16_t crc_accumulate(std::uint8_t b, std::uint16_t crc) noexcept {
  std::uint8_t t = std::uint8_t(b ^ std::uint8_t(crc & 0xFF));
  t = std::uint8_t(t ^ std::uint8_t(t << 4));
  return std::uint16_t((crc >> 8) ^ (std::uint16_t(t) << 8) ^ (std::uint16_t(t) << 3) ^ (t >> 4));
}
inline std::uint16_t crc_x25(const std::uint8_t* p, std::size_t n, std::uint16_t crc = 0xFFFF) noexcept {
  for (std::size_t i = 0; i < n; ++i) crc = crc_accumulate(p[i], crc);
  return crc;
}

constexpr std::size_t kMaxPayload = 255;
constexpr std::size_t kMaxFrame = 10 + kMaxPayload + 2 + 13;  // header, payload, CRC, signature

/// A payload being written: little-endian fields at their wire offsets.
struct Payload {
  std::array<std::uint8_t, kMaxPayload> bytes{};
  std::size_t size = 0;  ///< the message's full length
  template <class T>
  void put(std::size_t offset, T v) noexcept {
    std::memcpy(bytes.data() + offset, &v, sizeof v);  // MAVLink is little-endian, as are x86 and ARM Linux
  }
  template <class T>
  T get(std::size_t offset) const noexcept {
    T v;
    std::memcpy(&v, bytes.data() + offset, sizeof v);
    return v;
  }
};
static_assert(sizeof(float) == 4, "MAVLink floats are IEEE 754 single precision");

/// Frames `payload` as MAVLink 2 into `out` (at least kMaxFrame bytes); returns the frame's length.
/// Trailing zero bytes of the payload are dropped (at least one byte stays).
std::size_t encode_v2(std::uint8_t* out, std::uint8_t seq, std::uint8_t sysid, std::uint8_t compid, std::uint32_t msgid,
                      const Payload& payload) noexcept;
class Signer;
/// The same, signed (signing.hpp): the signed flag in the header the CRC covers, then link id,
/// timestamp and signature; returns the frame's length (13 bytes more).
std::size_t encode_v2_signed(std::uint8_t* out, std::uint8_t seq, std::uint8_t sysid, std::uint8_t compid, std::uint32_t msgid,
                             const Payload& payload, Signer& signer, std::uint8_t link_id, std::uint64_t timestamp) noexcept;

/// One frame as parsed: the payload zero-extended to the message's full length.
struct Packet {
  int version = 2;
  std::uint8_t seq = 0, sysid = 0, compid = 0;
  std::uint32_t msgid = 0;
  Payload payload;
  std::size_t wire_length = 0;  ///< payload bytes on the wire (after truncation)
  /// A MAVLink 2 signature: none; present but not checked (the parser has no key); good; bad.
  enum class Signature { none, unchecked, good, bad } signature = Signature::none;
  std::uint8_t link_id = 0;          ///< of a signed frame
  std::uint64_t sign_timestamp = 0;  ///< of a signed frame: 10-µs units since 2015-01-01 UTC
};

/// What a parser met besides good frames.
struct ParseStats {
  std::uint64_t frames = 0;         ///< good frames of known messages
  std::uint64_t crc_errors = 0;     ///< a frame of a known message whose CRC did not match
  std::uint64_t unknown = 0;        ///< frames of messages this module does not know (CRC not checkable)
  std::uint64_t v1_frames = 0;      ///< MAVLink 1 frames (magic 0xFE): counted and skipped
  std::uint64_t signed_frames = 0;  ///< MAVLink 2 frames with a signature (checked when the parser has a key)
  std::uint64_t skipped_bytes = 0;  ///< bytes outside any frame (garbage, resync)
  std::uint64_t bad_length = 0;     ///< a known message longer than its definition
};

/// A byte-stream parser (a serial line, a datagram, a log file): feed bytes, get packets. Keeps at
/// most one partial frame between calls; never allocates.
class Parser {
 public:
  /// Consumes up to n bytes; each complete good packet goes to on_packet(const Packet&).
  template <class F>
  void feed(const std::uint8_t* p, std::size_t n, F&& on_packet) {
    while (n > 0) {
      const std::size_t take = std::min(n, buf_.size() - len_);
      std::memcpy(buf_.data() + len_, p, take);
      len_ += take;
      p += take;
      n -= take;
      std::size_t used = 0;
      while (true) {
        const std::size_t r = next(buf_.data() + used, len_ - used);
        if (r == 0) break;  // need more bytes
        used += r;
        if (have_) {
          have_ = false;
          on_packet(packet_);
        }
      }
      std::memmove(buf_.data(), buf_.data() + used, len_ - used);
      len_ -= used;
    }
  }
  const ParseStats& stats() const noexcept { return stats_; }
  /// Checks every signed frame's signature with `signer` from now on (null: not checked); the
  /// result is in Packet::signature. The signer must outlive the parser's use of it.
  void verify_with(Signer* signer) noexcept { signer_ = signer; }
  /// Bytes held of an incomplete frame (at the end of a file: a truncated frame).
  std::size_t pending() const noexcept { return len_; }

 private:
  // Looks at the start of p: returns bytes consumed (a frame, a skipped byte) or 0 for "need more".
  std::size_t next(const std::uint8_t* p, std::size_t n) noexcept;
  std::array<std::uint8_t, 2 * kMaxFrame> buf_{};
  std::size_t len_ = 0;
  Packet packet_;
  bool have_ = false;
  ParseStats stats_;
  Signer* signer_ = nullptr;
};

}  // namespace egoflow::mavlink
