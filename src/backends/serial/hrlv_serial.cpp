#include "egoflow/serial/hrlv_serial.hpp"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

#include "egoflow/core/sonar/hrlv.hpp"

namespace egoflow::serial {

HrlvSerial::HrlvSerial(const HrlvSerialOptions& opt) : opt_(opt) {
  open_port();
  if (fd_ < 0) throw Error(message_);
}

HrlvSerial::~HrlvSerial() {
  if (fd_ >= 0) ::close(fd_);
}

void HrlvSerial::open_port() {
  last_open_s_ = monotonic_s();
  const int fd = ::open(opt_.path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    message_ = opt_.path + ": cannot open: " + std::strerror(e) +
               (e == EACCES   ? " (add the user to the dialout group)"
                : e == ENOENT ? " (on a Pi: enable_uart=1, and no serial console on it)"
                              : "");
    return;
  }
  termios t{};
  if (tcgetattr(fd, &t) != 0) {
    message_ = opt_.path + ": not a serial port (tcgetattr: " + std::strerror(errno) + ")";
    ::close(fd);
    return;
  }
  cfmakeraw(&t);  // 8 data bits, no parity, no echo, no line editing
  t.c_cflag &= ~tcflag_t(CSTOPB | CRTSCTS);
  t.c_cflag |= CLOCAL | CREAD;
  cfsetispeed(&t, B9600);
  cfsetospeed(&t, B9600);
  if (tcsetattr(fd, TCSANOW, &t) != 0) {
    message_ = opt_.path + ": cannot set 9600 8N1: " + std::strerror(errno);
    ::close(fd);
    return;
  }
  tcflush(fd, TCIFLUSH);  // a partial line from before is not a reading
  fd_ = fd;
  buf_.clear();
  message_.clear();
}

bool HrlvSerial::take_line(double t_arrival, RangeSample& out) {
  const auto cr = buf_.find('\r');
  if (cr == std::string::npos) {
    // A line longer than any reading is noise on the line: keep only its tail.
    if (buf_.size() > 32) buf_.erase(0, buf_.size() - 16);
    return false;
  }
  last_line_ = buf_.substr(0, cr);
  buf_.erase(0, cr + 1);
  double m = 0;
  out.status = sonar::parse_hrlv_line(last_line_.data(), last_line_.size(), m);
  out.range_m = m;
  out.t_s = t_arrival - opt_.latency_s - opt_.clock_origin_s;
  if (out.status == RangeStatus::garbled) message_ = opt_.path + ": garbled line '" + last_line_ + "' (expected R and 4 digits)";
  return true;
}

RangeSample HrlvSerial::read() {
  RangeSample out;
  out.status = RangeStatus::timeout;
  const double start = monotonic_s();
  out.t_s = start - opt_.clock_origin_s;
  if (take_line(last_arrival_s_, out)) return out;  // a second line came in the same chunk
  if (fd_ < 0) {
    if (start - last_open_s_ >= opt_.reopen_interval_s) open_port();
    if (fd_ < 0) return out;
  }
  const double deadline = start + opt_.timeout_s;
  while (true) {
    const double now = monotonic_s();
    if (now >= deadline) {
      message_ = opt_.path + ": no reading for " + std::to_string(opt_.timeout_s) + " s";
      out.t_s = now - opt_.clock_origin_s;
      return out;
    }
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, int(std::ceil((deadline - now) * 1000)));
    if (r < 0 && errno == EINTR) continue;
    if (r == 0) continue;
    char chunk[64];
    const ssize_t n = r > 0 ? ::read(fd_, chunk, sizeof chunk) : -1;
    last_arrival_s_ = monotonic_s();
    if (n <= 0) {
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      // EOF or EIO: the port went away (adapter unplugged, pty closed). Reopen later.
      message_ =
          opt_.path + ": the port went away (" + (n == 0 ? std::string("end of file") : std::string(std::strerror(errno))) + ")";
      ::close(fd_);
      fd_ = -1;
      out.t_s = last_arrival_s_ - opt_.clock_origin_s;
      return out;
    }
    buf_.append(chunk, std::size_t(n));
    if (take_line(last_arrival_s_, out)) return out;
  }
}

}  // namespace egoflow::serial
