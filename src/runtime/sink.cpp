#include "egoflow/runtime/sink.hpp"

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/pipeline.hpp"

namespace egoflow::runtime {

namespace {

class CsvSink final : public Sink {
 public:
  CsvSink(const std::string& path, bool flush_each) : flush_each_(flush_each) {
    if (path == "-" || path == "stdout") {
      f_ = stdout;
    } else {
      f_ = std::fopen(path.c_str(), "wb");
      if (!f_) throw SourceError(path + ": cannot create (" + std::strerror(errno) + ")");
      owned_ = true;
    }
    write_estimate_header(f_);
    if (flush_each_) std::fflush(f_);
  }
  ~CsvSink() override { close(); }
  void write(const EgoMotionEstimate& e) override {
    if (!f_) return;
    char row[512];
    const std::size_t n = format_estimate_row(row, sizeof row, e);
    if (std::fwrite(row, 1, n, f_) != n) ++errors_;
    if (flush_each_) std::fflush(f_);  // one line per frame, as it happens
  }
  void close() override {
    if (!f_) return;
    if (owned_ ? std::fclose(f_) != 0 : std::fflush(f_) != 0) ++errors_;
    f_ = nullptr;
  }
  std::size_t errors() const override { return errors_; }

 private:
  bool flush_each_;
  std::FILE* f_ = nullptr;
  bool owned_ = false;
  std::size_t errors_ = 0;
};

class UdpSink final : public Sink {
 public:
  explicit UdpSink(const std::string& hostport) {
    const auto c = hostport.rfind(':');
    if (c == std::string::npos) throw SourceError("output udp '" + hostport + "': expected host:port");
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    addrinfo* res = nullptr;
    const int rc = getaddrinfo(hostport.substr(0, c).c_str(), hostport.substr(c + 1).c_str(), &hints, &res);
    if (rc != 0 || !res) throw SourceError("output udp '" + hostport + "': " + gai_strerror(rc));
    fd_ = ::socket(res->ai_family, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    std::memcpy(&addr_, res->ai_addr, res->ai_addrlen);
    len_ = res->ai_addrlen;
    freeaddrinfo(res);
    if (fd_ < 0) throw SourceError("output udp '" + hostport + "': socket: " + std::strerror(errno));
  }
  ~UdpSink() override {
    if (fd_ >= 0) ::close(fd_);
  }
  void write(const EgoMotionEstimate& e) override {
    char row[512];
    const std::size_t n = format_estimate_row(row, sizeof row, e);
    if (::sendto(fd_, row, n, MSG_DONTWAIT, reinterpret_cast<const sockaddr*>(&addr_), len_) != ssize_t(n)) ++errors_;
  }
  std::size_t errors() const override { return errors_; }

 private:
  int fd_ = -1;
  sockaddr_storage addr_{};
  socklen_t len_ = 0;
  std::size_t errors_ = 0;
};

}  // namespace

std::unique_ptr<Sink> csv_sink(const std::string& path, bool flush_each) { return std::make_unique<CsvSink>(path, flush_each); }

std::unique_ptr<Sink> udp_sink(const std::string& host_port) { return std::make_unique<UdpSink>(host_port); }

void add_standard_sinks(SinkRegistry& reg, bool flush_each) {
  auto csv = [flush_each](const std::string& path, const OpenContext&, const auto&) { return csv_sink(path, flush_each); };
  reg.outputs.add("csv", "csv:PATH", csv);
  reg.outputs.add("stdout", "stdout",
                  [csv](const std::string&, const OpenContext& ctx, const auto& hook) { return csv("-", ctx, hook); });
  reg.outputs.add("udp", "udp:HOST:PORT", [](const std::string& hp, const OpenContext&, const auto&) { return udp_sink(hp); });
}

std::unique_ptr<Sink> open_sink(const std::string& uri, bool flush_each) {
  SinkRegistry reg;
  add_standard_sinks(reg, flush_each);
  return reg.outputs.open(uri, OpenContext{});
}

}  // namespace egoflow::runtime
