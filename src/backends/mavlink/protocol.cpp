#include "egoflow/mavlink/protocol.hpp"

#include <algorithm>

#include "egoflow/mavlink/signing.hpp"

namespace egoflow::mavlink {

namespace {
struct Def {
  std::uint32_t id;
  std::uint8_t crc_extra;
  std::uint8_t length;  // full payload length, extensions included
};
// From common.xml / minimal.xml (message id, CRC_EXTRA, payload length with extensions).
constexpr Def kDefs[] = {
    {msg::heartbeat, 50, 9},      {msg::scaled_imu, 170, 24},
    {msg::attitude, 39, 28},      {msg::attitude_quaternion, 246, 48},
    {msg::optical_flow, 175, 34}, {msg::vision_speed_estimate, 208, 57},
    {msg::highres_imu, 93, 63},   {msg::optical_flow_rad, 138, 44},
    {msg::timesync, 34, 18},      {msg::distance_sensor, 85, 39},
    {msg::odometry, 91, 233},
};
const Def* find(std::uint32_t id) noexcept {
  for (const Def& d : kDefs)
    if (d.id == id) return &d;
  return nullptr;
}
}  // namespace

int crc_extra(std::uint32_t msgid) noexcept {
  const Def* d = find(msgid);
  return d ? d->crc_extra : -1;
}

std::size_t payload_length(std::uint32_t msgid) noexcept {
  const Def* d = find(msgid);
  return d ? d->length : 0;
}

namespace {
std::size_t frame_v2(std::uint8_t* out, std::uint8_t seq, std::uint8_t sysid, std::uint8_t compid, std::uint32_t msgid,
                     const Payload& payload, std::uint8_t incompat_flags) noexcept {
  std::size_t len = std::min(payload.size, kMaxPayload);
  while (len > 1 && payload.bytes[len - 1] == 0) --len;  // MAVLink 2 payload truncation
  out[0] = 0xFD;
  out[1] = std::uint8_t(len);
  out[2] = incompat_flags;  // 0x01: signed
  out[3] = 0;               // compat flags
  out[4] = seq;
  out[5] = sysid;
  out[6] = compid;
  out[7] = std::uint8_t(msgid & 0xFF);
  out[8] = std::uint8_t((msgid >> 8) & 0xFF);
  out[9] = std::uint8_t((msgid >> 16) & 0xFF);
  std::memcpy(out + 10, payload.bytes.data(), len);
  std::uint16_t crc = crc_x25(out + 1, 9 + len);
  const int extra = crc_extra(msgid);
  crc = crc_accumulate(std::uint8_t(extra < 0 ? 0 : extra), crc);
  out[10 + len] = std::uint8_t(crc & 0xFF);
  out[11 + len] = std::uint8_t(crc >> 8);
  return 12 + len;
}
}  // namespace

std::size_t encode_v2(std::uint8_t* out, std::uint8_t seq, std::uint8_t sysid, std::uint8_t compid, std::uint32_t msgid,
                      const Payload& payload) noexcept {
  return frame_v2(out, seq, sysid, compid, msgid, payload, 0);
}

std::size_t encode_v2_signed(std::uint8_t* out, std::uint8_t seq, std::uint8_t sysid, std::uint8_t compid, std::uint32_t msgid,
                             const Payload& payload, Signer& signer, std::uint8_t link_id, std::uint64_t timestamp) noexcept {
  return signer.sign(out, frame_v2(out, seq, sysid, compid, msgid, payload, 0x01), link_id, timestamp);
}

std::size_t Parser::next(const std::uint8_t* p, std::size_t n) noexcept {
  if (n == 0) return 0;
  if (p[0] != 0xFD && p[0] != 0xFE) {
    ++stats_.skipped_bytes;
    return 1;
  }
  const bool v2 = p[0] == 0xFD;
  const std::size_t header = v2 ? 10 : 6;
  if (n < 2) return 0;
  const std::size_t len = p[1];
  const bool is_signed = v2 && n >= 3 && (p[2] & 0x01);
  const std::size_t total = header + len + 2 + (is_signed ? 13 : 0);
  if (n < 3 || n < total) return n >= kMaxFrame ? (++stats_.skipped_bytes, 1) : 0;
  const std::uint32_t id = v2 ? std::uint32_t(p[7]) | std::uint32_t(p[8]) << 8 | std::uint32_t(p[9]) << 16 : p[5];
  const int extra = crc_extra(id);
  const std::uint16_t got = std::uint16_t(p[header + len] | (p[header + len + 1] << 8));
  if (extra < 0) {
    // Not a message we know: its CRC cannot be checked, so a false start is possible. Skip one
    // byte and resynchronise unless the frame is followed by another start of frame (wait for
    // that byte: a stream fed in pieces must parse as the same bytes fed at once).
    if (n == total) return 0;
    const bool followed = p[total] == 0xFD || p[total] == 0xFE;
    if (!followed) {
      ++stats_.skipped_bytes;
      return 1;
    }
    ++stats_.unknown;
    return total;
  }
  const std::uint16_t crc = crc_accumulate(std::uint8_t(extra), crc_x25(p + 1, header - 1 + len));
  if (crc != got) {
    ++stats_.crc_errors;
    return 1;  // a damaged frame or a false start: look for the next magic byte after this one
  }
  if (!v2) {
    ++stats_.v1_frames;
    return total;
  }
  const std::size_t full = payload_length(id);
  if (len > full) {
    ++stats_.bad_length;
    return total;
  }
  packet_ = Packet{};
  packet_.version = 2;
  packet_.seq = p[4];
  packet_.sysid = p[5];
  packet_.compid = p[6];
  packet_.msgid = id;
  packet_.payload.size = full;
  packet_.wire_length = len;
  std::memcpy(packet_.payload.bytes.data(), p + header, len);
  if (is_signed) {
    const std::uint8_t* sig = p + header + len + 2;
    packet_.link_id = sig[0];
    for (int i = 5; i >= 0; --i) packet_.sign_timestamp = packet_.sign_timestamp << 8 | sig[1 + i];
    packet_.signature = !signer_                    ? Packet::Signature::unchecked
                        : signer_->verify(p, total) ? Packet::Signature::good
                                                    : Packet::Signature::bad;
  }
  stats_.signed_frames += is_signed;
  ++stats_.frames;
  have_ = true;
  return total;
}

}  // namespace egoflow::mavlink
