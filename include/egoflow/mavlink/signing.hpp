#pragma once
// MAVLink 2 message signing (mavlink.io, "Message Signing"): a signed frame carries the
// incompatibility flag 0x01 and 13 more bytes — the link id, a 48-bit timestamp in 10-µs units
// since 2015-01-01 00:00 UTC, and the first 48 bits of SHA-256(key + header + payload + CRC + link id
// + timestamp). SHA-256 is GNU Nettle's (libnettle, GnuTLS's crypto library: on every Debian and
// Raspberry Pi OS system, and a quarter of a megabyte where OpenSSL's libcrypto added 1.5 MB to the
// tool's resident memory), not written here. What a receiver accepts (replay protection per
// stream) is the Connection's.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

struct sha256_ctx;  // Nettle's, kept out of this header

namespace egoflow::mavlink {

/// The shared secret: 32 bytes.
struct SigningKey {
  std::array<std::uint8_t, 32> bytes{};
};
/// The key Mission Planner, MAVProxy and node-mavlink make from a passphrase: its SHA-256.
SigningKey key_from_passphrase(const std::string& passphrase);
/// A key file: `hex:` and 64 hex digits, or a passphrase (the whole text, one final newline
/// dropped). Throws runtime::SourceError naming the file when it cannot be read, is readable or
/// writable by anyone but its owner, is empty, or has bad hex.
SigningKey read_signing_key(const std::string& path);

constexpr std::size_t kSignatureBlock = 13;          ///< link id, timestamp, signature
constexpr std::uint64_t kSigningTicksPerS = 100000;  ///< 10-µs units
/// The wall clock (CLOCK_REALTIME) on the signing timescale.
std::uint64_t signing_clock_now() noexcept;

/// Signs and checks frames under one key: the digest's state after the key, copied for each frame
/// (no allocation per frame). Not thread-safe (the Connection holds it under its lock).
class Signer {
 public:
  explicit Signer(const SigningKey& key);
  ~Signer();
  Signer(const Signer&) = delete;
  Signer& operator=(const Signer&) = delete;
  /// Appends the signature block to an unsigned-length frame of n bytes (from encode_v2 with the
  /// signed flag set) in place; returns the signed frame's length, n + 13.
  std::size_t sign(std::uint8_t* frame, std::size_t n, std::uint8_t link_id, std::uint64_t timestamp) noexcept;
  /// True when the last 6 bytes of a signed frame of n bytes are its signature under this key.
  bool verify(const std::uint8_t* frame, std::size_t n) noexcept;

 private:
  void digest48(const std::uint8_t* frame, std::size_t n_signed, std::uint8_t out[6]) const noexcept;
  std::unique_ptr<sha256_ctx> keyed_;  // SHA-256's state after the 32 key bytes
};

}  // namespace egoflow::mavlink
