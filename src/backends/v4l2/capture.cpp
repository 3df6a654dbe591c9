// V4L2 capture with memory-mapped streaming buffers (the V4L2 API's "streaming I/O, memory
// mapping" method): QUERYCAP → S_FMT (GREY, else YUYV, else YU12, else NV12) → S_PARM →
// REQBUFS/QUERYBUF/mmap → QBUF all → STREAMON; each frame: poll → DQBUF → copy luma → QBUF.
#include "egoflow/v4l2/capture.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>

#include "egoflow/clock.hpp"

namespace egoflow::v4l2 {

const char* to_string(CaptureStatus s) noexcept {
  switch (s) {
    case CaptureStatus::ok:
      return "ok";
    case CaptureStatus::timeout:
      return "timeout";
    case CaptureStatus::device_lost:
      return "device_lost";
  }
  return "unknown";
}

namespace {

class SystemDevice final : public Device {
 public:
  int open(const char* path, int flags) override { return ::open(path, flags); }
  int close(int fd) override { return ::close(fd); }
  int ioctl(int fd, unsigned long request, void* arg) override {
    int r;
    do r = ::ioctl(fd, request, arg);
    while (r == -1 && errno == EINTR);
    return r;
  }
  void* mmap(std::size_t length, int fd, off_t offset) override {
    return ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset);
  }
  int munmap(void* addr, std::size_t length) override { return ::munmap(addr, length); }
  int poll(struct pollfd* fds, nfds_t n, int timeout_ms) override { return ::poll(fds, n, timeout_ms); }
  double monotonic_s() override { return egoflow::monotonic_s(); }
};

std::string fourcc(std::uint32_t f) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) s[std::size_t(i)] = static_cast<char>((f >> (8 * i)) & 0xff);
  return s;
}

}  // namespace

std::shared_ptr<Device> system_device() { return std::make_shared<SystemDevice>(); }

struct Capture::Impl {
  CaptureOptions opt;
  std::shared_ptr<Device> dev;
  int fd = -1;
  struct Buffer {
    void* data = nullptr;
    std::size_t length = 0;
  };
  std::vector<Buffer> buffers;
  v4l2_pix_format pix{};
  double fps = 0;
  bool streaming = false;
  std::string message;

  std::string what(const char* call) const { return opt.path + ": " + call + " failed: " + std::strerror(errno); }
  int xioctl(unsigned long request, void* arg) { return dev->ioctl(fd, request, arg); }

  void start() {
    fd = dev->open(opt.path.c_str(), O_RDWR | O_NONBLOCK);
    if (fd < 0) throw Error("cannot open " + opt.path + ": " + std::strerror(errno));
    v4l2_capability cap{};
    if (xioctl(VIDIOC_QUERYCAP, &cap) < 0)
      throw Error(opt.path + " is not a V4L2 device (VIDIOC_QUERYCAP: " + std::strerror(errno) + ")");
    const std::uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
      throw Error(opt.path + " (" + reinterpret_cast<const char*>(cap.card) + ") is not a video capture device");
    if (!(caps & V4L2_CAP_STREAMING)) throw Error(opt.path + " does not support streaming I/O");
    negotiate_format();
    set_rate();
    map_buffers();
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(VIDIOC_STREAMON, &type) < 0) throw Error(what("VIDIOC_STREAMON"));
    streaming = true;
  }

  void negotiate_format() {
    std::string offered;
    for (std::uint32_t want : {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_YUV420, V4L2_PIX_FMT_NV12}) {
      v4l2_format fmt{};
      fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      fmt.fmt.pix.width = static_cast<std::uint32_t>(opt.width_px);
      fmt.fmt.pix.height = static_cast<std::uint32_t>(opt.height_px);
      fmt.fmt.pix.pixelformat = want;
      fmt.fmt.pix.field = V4L2_FIELD_NONE;
      if (xioctl(VIDIOC_S_FMT, &fmt) < 0) {
        if (errno == EBUSY) throw Error(opt.path + " is busy (another program is capturing)");
        continue;
      }
      if (fmt.fmt.pix.pixelformat == want) {
        pix = fmt.fmt.pix;
        if (pix.bytesperline == 0) pix.bytesperline = want == V4L2_PIX_FMT_YUYV ? 2 * pix.width : pix.width;
        const std::size_t min_line = want == V4L2_PIX_FMT_YUYV ? 2u * pix.width : pix.width;
        if (pix.width == 0 || pix.height == 0 || pix.bytesperline < min_line)
          throw Error(opt.path + ": the driver returned an inconsistent format (" + std::to_string(pix.width) + "x" +
                      std::to_string(pix.height) + ", " + std::to_string(pix.bytesperline) + " bytes per line)");
        return;
      }
    }
    // Say what the device offers instead.
    for (std::uint32_t i = 0;; ++i) {
      v4l2_fmtdesc d{};
      d.index = i;
      d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (xioctl(VIDIOC_ENUM_FMT, &d) < 0) break;
      offered += (offered.empty() ? "" : ", ") + fourcc(d.pixelformat);
    }
    throw Error(opt.path + ": no supported pixel format (need GREY, YUYV, YU12 or NV12; the device offers " +
                (offered.empty() ? std::string("none") : offered) + ")");
  }

  void set_rate() {
    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator = static_cast<std::uint32_t>(std::lround(opt.fps * 1000));
    // Not every driver can set the rate; the granted one is reported.
    if (xioctl(VIDIOC_S_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0)
      fps = double(parm.parm.capture.timeperframe.denominator) / double(parm.parm.capture.timeperframe.numerator);
  }

  void map_buffers() {
    v4l2_requestbuffers req{};
    req.count = static_cast<std::uint32_t>(opt.buffers);
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (xioctl(VIDIOC_REQBUFS, &req) < 0) throw Error(what("VIDIOC_REQBUFS (memory-mapped streaming)"));
    if (req.count < 2)
      throw Error(opt.path + ": the driver granted " + std::to_string(req.count) + " buffer(s); at least 2 are needed");
    for (std::uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      if (xioctl(VIDIOC_QUERYBUF, &b) < 0) throw Error(what("VIDIOC_QUERYBUF"));
      void* p = dev->mmap(b.length, fd, static_cast<off_t>(b.m.offset));
      if (p == MAP_FAILED) throw Error(what("mmap"));
      buffers.push_back({p, b.length});
      if (b.length < std::size_t(pix.bytesperline) * pix.height)
        throw Error(opt.path + ": buffer " + std::to_string(i) + " holds " + std::to_string(b.length) +
                    " bytes, the format needs " + std::to_string(std::size_t(pix.bytesperline) * pix.height));
      if (xioctl(VIDIOC_QBUF, &b) < 0) throw Error(what("VIDIOC_QBUF"));
    }
  }

  void stop() noexcept {
    if (fd < 0) return;
    if (streaming) {
      v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      dev->ioctl(fd, VIDIOC_STREAMOFF, &type);
    }
    for (auto& b : buffers) dev->munmap(b.data, b.length);
    buffers.clear();
    dev->close(fd);
    fd = -1;
  }

  CaptureStatus next(GreyFrame& out) {
    pollfd p{fd, POLLIN, 0};
    const int r = dev->poll(&p, 1, opt.timeout_ms);
    if (r == 0) {
      message = opt.path + ": no frame for " + std::to_string(opt.timeout_ms) + " ms (the device stopped delivering)";
      return CaptureStatus::timeout;
    }
    if (r < 0 || (p.revents & (POLLERR | POLLHUP | POLLNVAL))) {
      message = opt.path + ": " +
                (r < 0 ? std::string("poll failed: ") + std::strerror(errno) : std::string("device error or hang-up"));
      return CaptureStatus::device_lost;
    }
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    if (xioctl(VIDIOC_DQBUF, &b) < 0) {
      if (errno == EAGAIN) {
        message = opt.path + ": woken without a frame";
        return CaptureStatus::timeout;
      }
      message = what("VIDIOC_DQBUF");
      return CaptureStatus::device_lost;
    }
    const double read_time = dev->monotonic_s();
    if (b.index >= buffers.size()) {
      message = opt.path + ": the driver returned buffer " + std::to_string(b.index) + " of " + std::to_string(buffers.size());
      return CaptureStatus::device_lost;
    }
    const bool corrupt = b.flags & V4L2_BUF_FLAG_ERROR;
    copy_luma(static_cast<const std::uint8_t*>(buffers[b.index].data), out);
    out.sequence = b.sequence;
    out.driver_timestamp = (b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC &&
                           (b.timestamp.tv_sec != 0 || b.timestamp.tv_usec != 0);
    const double t = out.driver_timestamp ? double(b.timestamp.tv_sec) + 1e-6 * double(b.timestamp.tv_usec) : read_time;
    out.t_s = t - opt.clock_origin_s;
    if (xioctl(VIDIOC_QBUF, &b) < 0) {
      message = what("VIDIOC_QBUF");
      return CaptureStatus::device_lost;
    }
    if (corrupt) {
      message = opt.path + ": the driver flagged frame " + std::to_string(b.sequence) + " as corrupted";
      return CaptureStatus::timeout;  // dropped; the next one may be fine
    }
    message.clear();
    return CaptureStatus::ok;
  }

  void copy_luma(const std::uint8_t* src, GreyFrame& out) const {
    const int w = int(pix.width), h = int(pix.height);
    out.width_px = w;
    out.height_px = h;
    out.pixels.resize(std::size_t(w) * std::size_t(h));
    for (int y = 0; y < h; ++y) {
      const std::uint8_t* row = src + std::size_t(y) * pix.bytesperline;
      std::uint8_t* dst = out.pixels.data() + std::size_t(y) * std::size_t(w);
      if (pix.pixelformat == V4L2_PIX_FMT_YUYV) {
        for (int x = 0; x < w; ++x) dst[x] = row[2 * x];  // Y0 U Y1 V
      } else {
        std::memcpy(dst, row, std::size_t(w));  // GREY, or the Y plane of YU12 / NV12
      }
    }
  }
};

Capture::Capture(const CaptureOptions& opt, std::shared_ptr<Device> dev) : impl_(std::make_unique<Impl>()) {
  impl_->opt = opt;
  impl_->dev = std::move(dev);
  if (opt.width_px <= 0 || opt.height_px <= 0 || opt.fps <= 0 || opt.buffers < 2 || opt.timeout_ms <= 0)
    throw Error(opt.path + ": capture options out of range (size, fps, buffers >= 2, timeout)");
  try {
    impl_->start();
  } catch (...) {
    impl_->stop();
    throw;
  }
}
Capture::~Capture() { impl_->stop(); }
CaptureStatus Capture::next(GreyFrame& out) { return impl_->next(out); }
const std::string& Capture::message() const noexcept { return impl_->message; }
int Capture::width_px() const noexcept { return int(impl_->pix.width); }
int Capture::height_px() const noexcept { return int(impl_->pix.height); }
std::string Capture::format() const { return fourcc(impl_->pix.pixelformat); }
double Capture::fps() const noexcept { return impl_->fps; }

}  // namespace egoflow::v4l2
