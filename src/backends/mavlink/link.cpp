#include "egoflow/mavlink/link.hpp"

#include <fcntl.h>
#include <netdb.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <mutex>

#include "egoflow/runtime/registry.hpp"

namespace egoflow::mavlink {

using runtime::SourceError;

namespace {

class UdpLink final : public Link {
 public:
  UdpLink(const std::string& uri, const std::string& hostport, bool listen) : listen_(listen) {
    const auto c = hostport.rfind(':');
    if (c == std::string::npos) throw SourceError("mavlink '" + uri + "': expected HOST:PORT");
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    if (listen) hints.ai_flags = AI_PASSIVE;
    addrinfo* res = nullptr;
    const std::string host = hostport.substr(0, c);
    const int rc = getaddrinfo(host.empty() ? nullptr : host.c_str(), hostport.substr(c + 1).c_str(), &hints, &res);
    if (rc != 0 || !res) throw SourceError("mavlink '" + uri + "': " + gai_strerror(rc));
    fd_ = ::socket(res->ai_family, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (fd_ < 0) {
      freeaddrinfo(res);
      throw SourceError("mavlink '" + uri + "': socket: " + std::strerror(errno));
    }
    if (listen) {
      const int one = 1;
      ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
      if (::bind(fd_, res->ai_addr, res->ai_addrlen) != 0) {
        const std::string why = std::strerror(errno);
        freeaddrinfo(res);
        ::close(fd_);
        throw SourceError("mavlink '" + uri + "': bind: " + why);
      }
    } else {
      std::memcpy(&peer_, res->ai_addr, res->ai_addrlen);
      peer_len_ = res->ai_addrlen;
    }
    freeaddrinfo(res);
  }
  ~UdpLink() override { ::close(fd_); }
  bool send(const std::uint8_t* p, std::size_t n) override {
    sockaddr_storage to;
    socklen_t to_len;
    {
      std::lock_guard<std::mutex> l(peer_m_);
      to = peer_;
      to_len = peer_len_;
    }
    if (to_len == 0) return false;  // udpin: nobody has spoken yet
    return ::sendto(fd_, p, n, MSG_DONTWAIT, reinterpret_cast<const sockaddr*>(&to), to_len) == ssize_t(n);
  }
  std::size_t receive(std::uint8_t* p, std::size_t n, Address& from_address) override {
    sockaddr_storage from{};
    socklen_t len = sizeof from;
    const ssize_t got = ::recvfrom(fd_, p, n, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &len);
    if (got <= 0) return 0;
    from_address.size = std::uint8_t(std::min<std::size_t>(len, from_address.bytes.size()));
    std::memcpy(from_address.bytes.data(), &from, from_address.size);
    std::lock_guard<std::mutex> l(peer_m_);
    if (listen_ && !pinned_) {  // reply to whoever sent last (what MAVProxy and mavlink-router do)
      peer_ = from;
      peer_len_ = len;
    }
    return std::size_t(got);
  }
  void send_only_to(const Address& to) override {
    if (!listen_ || to.size == 0) return;
    std::lock_guard<std::mutex> l(peer_m_);
    peer_ = sockaddr_storage{};
    std::memcpy(&peer_, to.bytes.data(), to.size);
    peer_len_ = to.size;
    pinned_ = true;
  }

 private:
  int fd_ = -1;
  bool listen_, pinned_ = false;
  std::mutex peer_m_;  // the peer: receive() and send() run on the reader's and the sink's threads
  sockaddr_storage peer_{};
  socklen_t peer_len_ = 0;
};

speed_t baud_constant(long baud) {
  switch (baud) {
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 500000:
      return B500000;
    case 576000:
      return B576000;
    case 921600:
      return B921600;
    default:
      return 0;
  }
}

class FdLink final : public Link {
 public:
  explicit FdLink(int fd, bool readable) : fd_(fd), readable_(readable) {}
  ~FdLink() override { ::close(fd_); }
  bool send(const std::uint8_t* p, std::size_t n) override {
    std::size_t done = 0;
    while (done < n) {
      const ssize_t w = ::write(fd_, p + done, n - done);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) return false;  // a full serial buffer drops the frame rather than stall the pipeline
      done += std::size_t(w);
    }
    return true;
  }
  std::size_t receive(std::uint8_t* p, std::size_t n, Address& from) override {
    from.size = 0;  // one peer
    if (!readable_) return 0;
    const ssize_t got = ::read(fd_, p, n);
    return got > 0 ? std::size_t(got) : 0;
  }

 private:
  int fd_;
  bool readable_;
};

}  // namespace

std::string to_string(const Address& a) {
  if (a.size == 0) return "";
  sockaddr_storage ss{};
  std::memcpy(&ss, a.bytes.data(), a.size);
  char host[NI_MAXHOST], port[NI_MAXSERV];
  if (getnameinfo(reinterpret_cast<const sockaddr*>(&ss), a.size, host, sizeof host, port, sizeof port,
                  NI_NUMERICHOST | NI_NUMERICSERV) != 0)
    return "an unprintable address";
  return ss.ss_family == AF_INET6 ? "[" + std::string(host) + "]:" + port : std::string(host) + ":" + port;
}

bool listens_on_all_interfaces(const std::string& uri) {
  const auto [scheme, rest] = runtime::split_uri(uri);
  if (scheme != "udpin") return false;
  const auto c = rest.rfind(':');
  const std::string host = c == std::string::npos ? rest : rest.substr(0, c);
  return host.empty() || host == "0.0.0.0" || host == "::" || host == "[::]" || host == "*";
}

std::unique_ptr<Link> open_link(const std::string& uri) {
  const auto [scheme, rest] = runtime::split_uri(uri);
  if (scheme == "udp") return std::make_unique<UdpLink>(uri, rest, false);
  if (scheme == "udpin") return std::make_unique<UdpLink>(uri, rest, true);
  if (scheme == "file") {
    const int fd = ::open(rest.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) throw SourceError("mavlink '" + uri + "': " + rest + ": cannot create (" + std::strerror(errno) + ")");
    return std::make_unique<FdLink>(fd, false);
  }
  if (scheme == "serial") {
    const auto c = rest.rfind(':');
    const std::string dev = c == std::string::npos ? rest : rest.substr(0, c);
    const long baud = c == std::string::npos ? 57600 : std::strtol(rest.substr(c + 1).c_str(), nullptr, 10);
    const speed_t speed = baud_constant(baud);
    if (!speed) throw SourceError("mavlink '" + uri + "': baud " + std::to_string(baud) + ": expected 57600–921600");
    const int fd = ::open(dev.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) throw SourceError("mavlink '" + uri + "': " + dev + ": cannot open (" + std::strerror(errno) + ")");
    termios t{};
    if (::tcgetattr(fd, &t) != 0) {
      ::close(fd);
      throw SourceError("mavlink '" + uri + "': " + dev + ": not a serial port");
    }
    ::cfmakeraw(&t);  // 8N1, no flow control, no echo
    t.c_cflag |= CLOCAL | CREAD;
    t.c_cflag &= ~tcflag_t(CRTSCTS | CSTOPB | PARENB);
    ::cfsetispeed(&t, speed);
    ::cfsetospeed(&t, speed);
    ::tcsetattr(fd, TCSANOW, &t);
    return std::make_unique<FdLink>(fd, true);
  }
  throw SourceError("mavlink '" + uri + "': expected udp:HOST:PORT, udpin:HOST:PORT, serial:DEV:BAUD or file:PATH");
}

}  // namespace egoflow::mavlink
