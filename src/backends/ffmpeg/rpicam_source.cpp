// `rpicam:VIDEO:PTS`: rpicam-vid's H.264 (`--codec h264 --inline -o VIDEO`) and its frame times
// (`--save-pts PTS`), from FIFOs, pipes or files: the vectors decoded as `h264:` decodes them, each
// frame at its time from PTS (runtime::TimecodeReader; OpenContext::pts_on_arrival puts
// rpicam-vid's zero at the first frame's arrival). With a recording, the stream's bytes are also
// written to its video.h264 as they are read, so the recording replays with `--source h264`.
#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <thread>

#include "egoflow/ffmpeg/replay_source.hpp"
#include "egoflow/runtime/timecode.hpp"

namespace egoflow::ffmpeg {

namespace {

// The stream's bytes, from `path` to a socket the decoder reads and to `copy`, in a thread of its
// own (a socket, not a pipe: a decoder that has stopped reading costs an EPIPE, not a SIGPIPE).
class StreamTee {
 public:
  StreamTee(const std::string& path, const std::string& copy) : path_(path) {
    in_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (in_ < 0) throw runtime::SourceError(path + ": cannot open the H.264 stream: " + std::strerror(errno));
    out_ = std::fopen(copy.c_str(), "wb");
    if (!out_) {
      ::close(in_);
      throw runtime::SourceError(copy + ": cannot create the recording's video: " + std::strerror(errno));
    }
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
      ::close(in_), std::fclose(out_);
      throw runtime::SourceError(path + ": socketpair: " + std::strerror(errno));
    }
    read_end_ = sv[0], write_end_ = sv[1];
    thread_ = std::thread([this] { run(); });
  }
  ~StreamTee() {
    stop_ = true;
    ::shutdown(read_end_, SHUT_RDWR);
    thread_.join();
    ::close(read_end_);
    ::close(in_);
    std::fclose(out_);
  }
  /// The URL the decoder reads.
  std::string url() const { return "pipe:" + std::to_string(read_end_); }

 private:
  void run() {
    char buf[65536];
    while (!stop_) {
      pollfd p{in_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      const ssize_t n = ::read(in_, buf, sizeof buf);
      if (n == 0 && !(p.revents & POLLIN) && (p.revents & POLLHUP)) break;  // the writer is gone
      if (n == 0) {
        // A FIFO without a writer yet reads as the end: wait for one, briefly.
        if (++empty_reads_ > 600) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
        continue;
      }
      if (n < 0) {
        if (errno == EAGAIN || errno == EINTR) continue;
        break;
      }
      empty_reads_ = 0;
      std::fwrite(buf, 1, std::size_t(n), out_);
      for (ssize_t sent = 0; sent < n;) {
        const ssize_t k = ::send(write_end_, buf + sent, std::size_t(n - sent), MSG_NOSIGNAL);
        if (k <= 0) {
          if (k < 0 && errno == EINTR) continue;
          stop_ = true;
          break;
        }
        sent += k;
      }
    }
    std::fflush(out_);
    ::close(write_end_);  // the decoder sees the end of the stream
  }
  std::string path_;
  int in_ = -1, read_end_ = -1, write_end_ = -1;
  std::FILE* out_ = nullptr;
  std::atomic<bool> stop_{false};
  int empty_reads_ = 0;
  std::thread thread_;
};

class RpicamSource final : public runtime::MotionSource {
 public:
  RpicamSource(std::string video, const std::string& pts, const runtime::OpenContext& ctx)
      : video_(std::move(video)),
        cam_w_(ctx.camera->width_px),
        cam_h_(ctx.camera->height_px),
        times_({pts, ctx.clock_origin_s, ctx.pts_on_arrival}) {
    if (!ctx.record_dir.empty()) tee_ = std::make_unique<StreamTee>(video_, ctx.record_dir + "/video.h264");
  }
  bool next(runtime::MotionFrame& out) override {
    if (!src_) open();
    if (!src_->next(frame_)) return false;
    out = runtime::MotionFrame{};
    if (!times_.next(out.t_s)) {
      notes_.push_back(video_ + ": frame " + std::to_string(frame_.index) + " has no time in the frame times (stream cut?)");
      return false;
    }
    if (frame_.status != Status::ok) {
      out.no_field_reason = frame_.status;
    } else {
      out.vectors = frame_.vectors.data();
      out.count = frame_.vectors.size();
    }
    return true;
  }
  std::vector<std::string> warnings() const override {
    std::vector<std::string> w = src_ ? src_->warnings() : std::vector<std::string>{};
    w.insert(w.end(), times_.warnings().begin(), times_.warnings().end());
    w.insert(w.end(), notes_.begin(), notes_.end());
    return w;
  }

 private:
  // At the first frame, not at open: the decoder reads the stream's headers, which a FIFO has only
  // once rpicam-vid runs.
  void open() {
    H264Options o;
    o.format = "h264";  // Annex B
    src_ = std::make_unique<H264VectorSource>(tee_ ? tee_->url() : video_, o);
    if (src_->info().width_px != cam_w_ || src_->info().height_px != cam_h_)
      throw runtime::SourceError(video_ + ": " + std::to_string(src_->info().width_px) + "x" +
                                 std::to_string(src_->info().height_px) + " frames, the camera calibration says " +
                                 std::to_string(cam_w_) + "x" + std::to_string(cam_h_));
  }
  std::string video_;
  int cam_w_, cam_h_;
  runtime::TimecodeReader times_;
  std::unique_ptr<StreamTee> tee_;
  std::unique_ptr<H264VectorSource> src_;
  VectorFrame frame_;
  std::vector<std::string> notes_;
};

}  // namespace

void add_rpicam_source(runtime::SourceRegistry& reg) {
  reg.motion.add("rpicam", "rpicam:VIDEO:PTS", [](const std::string& rest, const runtime::OpenContext& ctx, const auto&) {
    const auto c = rest.rfind(':');
    if (c == std::string::npos || c == 0 || c + 1 == rest.size())
      throw runtime::SourceError("motion source 'rpicam:" + rest +
                                 "': expected rpicam:VIDEO:PTS (rpicam-vid's -o and --save-pts outputs)");
    if (!ctx.camera) throw runtime::SourceError("motion source 'rpicam:" + rest + "': no camera model");
    return std::unique_ptr<runtime::MotionSource>(new RpicamSource(rest.substr(0, c), rest.substr(c + 1), ctx));
  });
}

}  // namespace egoflow::ffmpeg
