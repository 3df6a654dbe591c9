// Raw I420 frames into the block matcher:
//   rpicam-yuv:FRAMES:PTS  rpicam-vid's `--codec yuv420 -o FRAMES --save-pts PTS` (FIFOs, pipes or
//                          files): each frame's lines OpenContext::frame_stride_px apart (libcamera
//                          chooses the stride; 0: the width), its time from PTS;
//   i420[:FILE]            a recording's frames.i420 (what a live run of rpicam-yuv: records: the
//                          frames packed to the width), timed by its frames.pts.
// Luma only goes to the matcher (as `frames` takes the grey of a decoded video).
#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "egoflow/opencv/frame_source.hpp"
#include "egoflow/runtime/timecode.hpp"

namespace egoflow::opencv {

namespace {

class I420Source final : public runtime::MotionSource {
 public:
  /// pts empty: the frame times are the context's (a recording's frames.pts).
  I420Source(std::string path, const std::string& pts, int stride_px, const runtime::OpenContext& ctx,
             const BlockMatcherOptions& opt)
      : path_(std::move(path)),
        w_(ctx.camera->width_px),
        h_(ctx.camera->height_px),
        stride_(stride_px > 0 ? stride_px : w_),
        matcher_(opt),
        listed_(ctx.frame_times_s) {
    if (stride_ < w_)
      throw runtime::SourceError(path_ + ": a line stride of " + std::to_string(stride_) + " px is below the width " +
                                 std::to_string(w_));
    if (w_ % 2 || h_ % 2)
      throw runtime::SourceError(path_ + ": I420 needs an even width and height, the camera calibration says " +
                                 std::to_string(w_) + "x" + std::to_string(h_));
    if (matcher_.configure(w_, h_) != Status::ok)
      throw runtime::SourceError(path_ + ": the camera's image size " + std::to_string(w_) + "x" + std::to_string(h_) +
                                 " is too small for block matching");
    if (!pts.empty())
      times_ = std::make_unique<runtime::TimecodeReader>(runtime::TimecodeOptions{pts, ctx.clock_origin_s, ctx.pts_on_arrival});
    fd_ = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd_ < 0) throw runtime::SourceError(path_ + ": cannot open the frames: " + std::strerror(errno));
    frame_.resize(std::size_t(stride_) * std::size_t(h_) * 3 / 2);
    vectors_.resize(matcher_.blocks());
    if (!ctx.record_dir.empty()) {
      const std::string copy = ctx.record_dir + "/frames.i420";
      record_ = std::fopen(copy.c_str(), "wb");
      if (!record_) throw runtime::SourceError(copy + ": cannot create the recording's frames: " + std::strerror(errno));
    }
  }
  ~I420Source() override {
    if (fd_ >= 0) ::close(fd_);
    if (record_) std::fclose(record_);
  }
  bool next(runtime::MotionFrame& out) override {
    if (!read_frame()) return false;
    out = runtime::MotionFrame{};
    if (times_) {
      if (!times_->next(out.t_s)) {
        notes_.push_back(path_ + ": frame " + std::to_string(index_) + " has no time in the frame times (stream cut?)");
        return false;
      }
    } else if (index_ < listed_.size()) {
      out.t_s = listed_[index_];
    } else {
      notes_.push_back(path_ + ": holds more frames than the " + std::to_string(listed_.size()) +
                       " frames.pts lists: those are not replayed");
      return false;
    }
    ++index_;
    if (record_) write_packed();
    const Status s = matcher_.push(GreyImage{frame_.data(), w_, h_, stride_}, Span<MotionVector<float>>(vectors_));
    if (s != Status::ok) {
      out.no_field_reason = s;
    } else {
      out.vectors = vectors_.data();
      out.count = vectors_.size();
    }
    return true;
  }
  std::vector<std::string> warnings() const override {
    std::vector<std::string> w = notes_;
    if (times_) w.insert(w.end(), times_->warnings().begin(), times_->warnings().end());
    return w;
  }

 private:
  // One whole frame, or false at the end (a partial last frame is said, with its byte offset).
  bool read_frame() {
    if (!ready_) {
      // Wait until the writer has written (a FIFO opens before rpicam-vid runs), then read blocking.
      pollfd p{fd_, POLLIN, 0};
      while (::poll(&p, 1, -1) <= 0)
        if (errno != EINTR) return false;
      const int fl = fcntl(fd_, F_GETFL);
      if (fl < 0 || fcntl(fd_, F_SETFL, fl & ~O_NONBLOCK) != 0) return false;
      ready_ = true;
    }
    std::size_t got = 0;
    while (got < frame_.size()) {
      const ssize_t n = ::read(fd_, frame_.data() + got, frame_.size() - got);
      if (n > 0) {
        got += std::size_t(n);
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) notes_.push_back(path_ + ": read failed: " + std::strerror(errno));
      if (got > 0)
        notes_.push_back(path_ + ": byte offset " + std::to_string(offset_) + ": the stream ends inside a frame (" +
                         std::to_string(got) + " of " + std::to_string(frame_.size()) + " bytes of a " + std::to_string(w_) +
                         "x" + std::to_string(h_) + " I420 frame with lines " + std::to_string(stride_) + " px apart)");
      return false;
    }
    offset_ += frame_.size();
    return true;
  }
  // The frame into the recording, its lines packed to the width (luma, then the two chroma planes).
  void write_packed() {
    const std::uint8_t* p = frame_.data();
    for (int y = 0; y < h_; ++y) std::fwrite(p + std::size_t(y) * std::size_t(stride_), 1, std::size_t(w_), record_);
    p += std::size_t(stride_) * std::size_t(h_);
    for (int plane = 0; plane < 2; ++plane, p += std::size_t(stride_ / 2) * std::size_t(h_ / 2))
      for (int y = 0; y < h_ / 2; ++y)
        std::fwrite(p + std::size_t(y) * std::size_t(stride_ / 2), 1, std::size_t(w_ / 2), record_);
    std::fflush(record_);
  }

  std::string path_;
  int w_, h_, stride_;
  BlockMatcher matcher_;
  std::vector<double> listed_;
  std::unique_ptr<runtime::TimecodeReader> times_;
  int fd_ = -1;
  bool ready_ = false;
  std::FILE* record_ = nullptr;
  std::vector<std::uint8_t> frame_;
  std::vector<MotionVector<float>> vectors_;
  std::size_t index_ = 0, offset_ = 0;
  std::vector<std::string> notes_;
};

}  // namespace

void add_i420_sources(runtime::SourceRegistry& reg, const BlockMatcherOptions& opt) {
  reg.motion.add(
      "rpicam-yuv", "rpicam-yuv:FRAMES:PTS", [opt](const std::string& rest, const runtime::OpenContext& ctx, const auto&) {
        const auto c = rest.rfind(':');
        if (c == std::string::npos || c == 0 || c + 1 == rest.size())
          throw runtime::SourceError("motion source 'rpicam-yuv:" + rest +
                                     "': expected rpicam-yuv:FRAMES:PTS (rpicam-vid --codec yuv420's -o and --save-pts outputs)");
        if (!ctx.camera) throw runtime::SourceError("motion source 'rpicam-yuv:" + rest + "': no camera model");
        return std::unique_ptr<runtime::MotionSource>(
            new I420Source(rest.substr(0, c), rest.substr(c + 1), ctx.frame_stride_px, ctx, opt));
      });
  reg.motion.add("i420", "i420[:FILE]", [opt](const std::string& file, const runtime::OpenContext& ctx, const auto&) {
    if (!ctx.camera || (ctx.frame_times_s.empty() && ctx.recording_dir.empty()))
      throw runtime::SourceError("motion source 'i420" + (file.empty() ? "" : ":" + file) +
                                 "': needs a recording's camera.yaml and frames.pts (egoflow replay)");
    const std::string path = file.empty() ? runtime::recording_file(ctx, "i420", "frames.i420") : file;
    runtime::OpenContext replay = ctx;
    replay.record_dir.clear();
    return std::unique_ptr<runtime::MotionSource>(new I420Source(path, "", 0, replay, opt));
  });
}

}  // namespace egoflow::opencv
