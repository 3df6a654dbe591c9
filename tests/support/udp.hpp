#pragma once
// Test helper: a UDP socket bound to an ephemeral loopback port (the far end of a link under test).
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

namespace egoflow::testing {

struct LoopbackSocket {
  int fd = -1;
  sockaddr_in addr{};  ///< 127.0.0.1 and the port it got
  int port() const { return ntohs(addr.sin_port); }
};

/// fd < 0 when the socket could not be made (the caller REQUIREs it).
inline LoopbackSocket bind_loopback_udp() {
  LoopbackSocket s;
  s.fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  s.addr.sin_family = AF_INET;
  s.addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof s.addr;
  if (s.fd < 0 || ::bind(s.fd, reinterpret_cast<sockaddr*>(&s.addr), sizeof s.addr) != 0 ||
      ::getsockname(s.fd, reinterpret_cast<sockaddr*>(&s.addr), &len) != 0) {
    if (s.fd >= 0) ::close(s.fd);
    s.fd = -1;
  }
  return s;
}

/// A port that was free a moment ago (bound, then released), for a component that binds itself.
inline int free_udp_port() {
  const LoopbackSocket s = bind_loopback_udp();
  if (s.fd >= 0) ::close(s.fd);
  return s.port();
}

}  // namespace egoflow::testing
