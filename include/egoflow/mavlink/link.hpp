#pragma once
// The byte links to the autopilot (a transport, apart from the messages): UDP out and in, a
// serial port, a file; and where a datagram came from, for telling the autopilot from others.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace egoflow::mavlink {

/// Where received bytes came from: a socket address's bytes; empty on a serial line or a file,
/// which have one peer.
struct Address {
  std::array<std::uint8_t, 28> bytes{};  // a sockaddr_in6 fits
  std::uint8_t size = 0;
  bool operator==(const Address& o) const noexcept {
    return size == o.size && std::equal(bytes.begin(), bytes.begin() + size, o.bytes.begin());
  }
  bool operator!=(const Address& o) const noexcept { return !(*this == o); }
};
/// "127.0.0.1:14550", "[::1]:14550"; "" for the empty address.
std::string to_string(const Address& a);

/// A byte link to the autopilot from a URI: udp:HOST:PORT (send to), udpin:HOST:PORT (listen;
/// reply to whoever sent last until send_only_to), serial:DEV:BAUD (8N1, 57600–921600),
/// file:PATH (the raw stream).
class Link {
 public:
  virtual ~Link() = default;
  /// Sends one frame; false when it could not go (counted by the sink, never blocking).
  virtual bool send(const std::uint8_t* p, std::size_t n) = 0;
  /// Reads what has arrived, without waiting; returns the byte count (0: nothing) and, in `from`,
  /// who sent it.
  virtual std::size_t receive(std::uint8_t* p, std::size_t n, Address& from) = 0;
  /// From now on, sends to `to` only (the autopilot once its HEARTBEAT is heard); no-op on links
  /// with one peer.
  virtual void send_only_to(const Address& to) { (void)to; }
};
/// True for a udpin: URI that listens on every interface (0.0.0.0, ::, or no host).
bool listens_on_all_interfaces(const std::string& uri);
/// Throws runtime::SourceError naming the URI and what was expected.
std::unique_ptr<Link> open_link(const std::string& uri);

}  // namespace egoflow::mavlink
