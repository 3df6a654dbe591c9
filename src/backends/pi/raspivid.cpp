#include "egoflow/pi/raspivid.hpp"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "egoflow/clock.hpp"

namespace egoflow::pi {

namespace {

class RaspividSource final : public runtime::MotionSource {
 public:
  RaspividSource(const RaspividOptions& opt, const CameraModel<double>& cam)
      : opt_(opt), layout_(InlineVectorLayout::h264(cam.width_px, cam.height_px)), buf_(layout_.bytes_per_frame()) {
    // FIFOs open without waiting for their writer (raspivid opens them in its own order); the
    // first read of each waits for data instead.
    fd_ = opt.vectors_path == "-" ? 0 : ::open(opt.vectors_path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd_ < 0) throw runtime::SourceError(opt.vectors_path + ": cannot open the vector stream: " + std::strerror(errno));
    if (!opt.pts_path.empty()) {
      pts_fd_ = ::open(opt.pts_path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
      if (pts_fd_ < 0) throw runtime::SourceError(opt.pts_path + ": cannot open the pts stream: " + std::strerror(errno));
    }
  }
  ~RaspividSource() override {
    if (fd_ > 0) ::close(fd_);
    if (pts_)
      std::fclose(pts_);
    else if (pts_fd_ >= 0)
      ::close(pts_fd_);
  }

  bool next(runtime::MotionFrame& out) override {
    out = runtime::MotionFrame{};
    double t = 0;
    if (index_ > 0 || !opt_.pts_path.empty()) {
      // Frame 0 has no vectors; with a pts stream its time comes from there.
      if (index_ > 0 && !read_block()) return false;
      if (!opt_.pts_path.empty()) {
        if (!read_pts(t)) return false;
      } else {
        t = monotonic_s() - opt_.clock_origin_s;
      }
    } else {
      // No pts: frame 0 is the first block's arrival (its vectors, referring to a frame before
      // the stream, are not used).
      if (!read_block()) return false;
      t = monotonic_s() - opt_.clock_origin_s;
    }
    out.t_s = t;
    if (index_ == 0)
      out.no_field_reason = Status::first_frame;
    else
      out.inline_records = buf_.data();
    ++index_;
    return true;
  }

  std::vector<std::string> warnings() const override { return warnings_; }

 private:
  // Waits until the stream has data (or its writer came and went), then makes it blocking.
  static bool wait_readable(int fd) {
    pollfd p{fd, POLLIN, 0};
    while (true) {
      const int r = ::poll(&p, 1, -1);
      if (r > 0) break;
      if (r < 0) return false;  // a signal (Ctrl-C): stop
    }
    const int fl = fcntl(fd, F_GETFL);
    return fl >= 0 && fcntl(fd, F_SETFL, fl & ~O_NONBLOCK) == 0;
  }

  bool read_block() {
    if (!vectors_ready_ && !(vectors_ready_ = wait_readable(fd_))) return false;
    std::size_t got = 0;
    while (got < buf_.size()) {
      const ssize_t n = ::read(fd_, buf_.data() + got, buf_.size() - got);
      if (n > 0) {
        got += std::size_t(n);
        continue;
      }
      if (n < 0 && errno == EINTR) return false;  // a signal (Ctrl-C): stop
      if (n < 0) warnings_.push_back(opt_.vectors_path + ": read failed: " + std::strerror(errno));
      if (got > 0)
        warnings_.push_back(opt_.vectors_path + ": byte offset " + std::to_string(offset_) +
                            ": the stream ended inside a frame (" + std::to_string(got) + " of " + std::to_string(buf_.size()) +
                            " bytes)");
      return false;
    }
    offset_ += buf_.size();
    return true;
  }

  bool read_pts(double& t) {
    if (!pts_) {
      if (!wait_readable(pts_fd_) || !(pts_ = fdopen(pts_fd_, "rb"))) return false;
    }
    char line[128];
    while (std::fgets(line, sizeof line, pts_)) {
      ++pts_line_;
      char* end = nullptr;
      if (line[0] == '#' || line[0] == '\n' || line[0] == '\r') continue;
      const double ms = std::strtod(line, &end);
      if (end == line || !std::isfinite(ms)) {
        warnings_.push_back(opt_.pts_path + ":" + std::to_string(pts_line_) + ": expected a time in ms, found '" + line + "'");
        return false;
      }
      if (index_ == 0 && opt_.align_pts_to_arrival) opt_.pts_offset_s += monotonic_s() - opt_.clock_origin_s - ms / 1000.0;
      t = ms / 1000.0 + opt_.pts_offset_s;
      return true;
    }
    return false;
  }

  RaspividOptions opt_;
  InlineVectorLayout layout_;
  std::vector<std::uint8_t> buf_;
  int fd_ = -1, pts_fd_ = -1;
  bool vectors_ready_ = false;
  std::FILE* pts_ = nullptr;
  std::size_t index_ = 0, offset_ = 0, pts_line_ = 0;
  std::vector<std::string> warnings_;
};

}  // namespace

std::unique_ptr<runtime::MotionSource> open_raspivid(const RaspividOptions& opt, const CameraModel<double>& cam) {
  return std::make_unique<RaspividSource>(opt, cam);
}

}  // namespace egoflow::pi
