#include "egoflow/runtime/timecode.hpp"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include "egoflow/clock.hpp"
#include "egoflow/runtime/source.hpp"

namespace egoflow::runtime {

TimecodeReader::TimecodeReader(TimecodeOptions opt) : opt_(std::move(opt)) {
  // A FIFO opens without waiting for its writer (rpicam-vid opens its outputs in its own order).
  fd_ = ::open(opt_.path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd_ < 0) throw SourceError(opt_.path + ": cannot open the frame times: " + std::strerror(errno));
}

TimecodeReader::~TimecodeReader() {
  if (f_)
    std::fclose(f_);
  else if (fd_ >= 0)
    ::close(fd_);
}

bool TimecodeReader::next(double& t_s) {
  if (!f_) {
    // Wait until the writer has written (or came and went), then read blocking.
    pollfd p{fd_, POLLIN, 0};
    while (::poll(&p, 1, -1) <= 0)
      if (errno != EINTR) return false;
    const int fl = fcntl(fd_, F_GETFL);
    if (fl < 0 || fcntl(fd_, F_SETFL, fl & ~O_NONBLOCK) != 0 || !(f_ = fdopen(fd_, "rb"))) return false;
  }
  char line[128];
  while (std::fgets(line, sizeof line, f_)) {
    ++line_;
    if (line[0] == '#' || line[0] == '\n' || line[0] == '\r') continue;
    char* end = nullptr;
    const double ms = std::strtod(line, &end);
    if (end == line || !std::isfinite(ms)) {
      line[std::strcspn(line, "\r\n")] = 0;
      warnings_.push_back(opt_.path + ":" + std::to_string(line_) + ": expected a frame time in milliseconds, found '" + line +
                          "'");
      return false;
    }
    const double t = ms * 1e-3;
    if (frames_ == 0 && opt_.align_to_arrival) offset_s_ = monotonic_s() - opt_.clock_origin_s - t;
    if (frames_ > 0 && !(t + offset_s_ > last_s_)) {
      warnings_.push_back(opt_.path + ":" + std::to_string(line_) + ": frame time " + std::to_string(ms) +
                          " ms does not increase");
      return false;
    }
    t_s = last_s_ = t + offset_s_;
    ++frames_;
    return true;
  }
  return false;
}

}  // namespace egoflow::runtime
