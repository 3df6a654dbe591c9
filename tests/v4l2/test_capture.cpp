// V4L2 capture against a fake device at the ioctl boundary: a driver model that negotiates
// formats, grants buffers, fills queued buffers when the test "exposes" a frame, and fails on
// demand (missing device, wrong kind of device, no usable format, silence, disappearance).
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <catch2/catch.hpp>
#include <cerrno>
#include <cstring>
#include <deque>
#include <vector>

#include "egoflow/v4l2/capture.hpp"

using namespace egoflow::v4l2;

namespace {

class FakeDevice final : public Device {
 public:
  // Driver model.
  std::vector<std::uint32_t> formats = {V4L2_PIX_FMT_YUYV};
  std::uint32_t caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  std::uint32_t padding = 64;  // bytes per line beyond the pixels
  std::uint32_t granted_fps = 30;
  std::uint32_t ts_flag = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
  bool exists = true;
  // State seen by the test.
  int open_fds = 0, mapped = 0, streamoff = 0, qbuf = 0;
  bool streaming = false;
  int dqbuf_errno = 0;  // non-zero: DQBUF fails with it
  double now_s = 100.0;

  // The test exposes a frame: the oldest queued buffer is filled and becomes ready.
  void expose(std::uint32_t seq, double t_s, bool corrupt = false) {
    REQUIRE(!queued_.empty());
    const std::uint32_t i = queued_.front();
    queued_.pop_front();
    auto& mem = buffers_[i];
    for (std::uint32_t y = 0; y < fmt_.height; ++y)
      for (std::uint32_t x = 0; x < fmt_.width; ++x) {
        const std::uint8_t Y = luma(x, y, seq);
        if (fmt_.pixelformat == V4L2_PIX_FMT_YUYV) {
          mem[y * fmt_.bytesperline + 2 * x] = Y;
          mem[y * fmt_.bytesperline + 2 * x + 1] = 0x80;  // chroma
        } else {
          mem[y * fmt_.bytesperline + x] = Y;
        }
      }
    Ready r{i, seq, t_s, corrupt};
    ready_.push_back(r);
  }
  static std::uint8_t luma(std::uint32_t x, std::uint32_t y, std::uint32_t seq) {
    return static_cast<std::uint8_t>((x * 3 + y * 7 + seq * 11) & 0xff);
  }

  int open(const char*, int) override {
    if (!exists) {
      errno = ENOENT;
      return -1;
    }
    ++open_fds;
    return 7;
  }
  int close(int) override {
    --open_fds;
    return 0;
  }
  void* mmap(std::size_t length, int, off_t offset) override {
    const std::size_t i = std::size_t(offset) / kStride;
    if (i >= buffers_.size() || length != buffers_[i].size()) {
      errno = EINVAL;
      return MAP_FAILED;
    }
    ++mapped;
    return buffers_[i].data();
  }
  int munmap(void*, std::size_t) override {
    --mapped;
    return 0;
  }
  int poll(struct pollfd* fds, nfds_t, int) override {
    if (dqbuf_errno == ENODEV) {
      fds[0].revents = POLLERR;
      return 1;
    }
    fds[0].revents = ready_.empty() ? 0 : POLLIN;
    return ready_.empty() ? 0 : 1;  // a real poll would wait timeout_ms first
  }
  double monotonic_s() override { return now_s; }

  int ioctl(int, unsigned long req, void* arg) override {
    switch (req) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        std::memset(c, 0, sizeof *c);
        std::strcpy(reinterpret_cast<char*>(c->card), "fake camera");
        c->capabilities = caps | V4L2_CAP_DEVICE_CAPS;
        c->device_caps = caps;
        return 0;
      }
      case VIDIOC_ENUM_FMT: {
        auto* d = static_cast<v4l2_fmtdesc*>(arg);
        if (d->index >= formats.size()) return fail(EINVAL);
        d->pixelformat = formats[d->index];
        return 0;
      }
      case VIDIOC_S_FMT: {
        auto* f = static_cast<v4l2_format*>(arg);
        // Like a driver: an unsupported format is replaced by the device's first one.
        bool ok = false;
        for (auto x : formats) ok = ok || x == f->fmt.pix.pixelformat;
        if (!ok) f->fmt.pix.pixelformat = formats[0];
        const std::uint32_t bpp = f->fmt.pix.pixelformat == V4L2_PIX_FMT_YUYV ? 2 : 1;
        f->fmt.pix.bytesperline = f->fmt.pix.width * bpp + padding;
        f->fmt.pix.sizeimage = f->fmt.pix.bytesperline * f->fmt.pix.height * (bpp == 1 ? 3 : 2) / 2;
        if (ok) fmt_ = f->fmt.pix;
        return 0;
      }
      case VIDIOC_S_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        p->parm.capture.timeperframe = {1, granted_fps};
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->memory != V4L2_MEMORY_MMAP) return fail(EINVAL);
        buffers_.assign(r->count, std::vector<std::uint8_t>(fmt_.sizeimage, 0));
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= buffers_.size()) return fail(EINVAL);
        b->length = static_cast<std::uint32_t>(buffers_[b->index].size());
        b->m.offset = b->index * std::uint32_t(kStride);
        return 0;
      }
      case VIDIOC_QBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= buffers_.size()) return fail(EINVAL);
        queued_.push_back(b->index);
        ++qbuf;
        return 0;
      }
      case VIDIOC_DQBUF: {
        if (dqbuf_errno) return fail(dqbuf_errno);
        if (ready_.empty()) return fail(EAGAIN);
        const Ready r = ready_.front();
        ready_.pop_front();
        auto* b = static_cast<v4l2_buffer*>(arg);
        b->index = r.index;
        b->sequence = r.seq;
        b->flags = ts_flag | (r.corrupt ? V4L2_BUF_FLAG_ERROR : 0u);
        const double whole = std::floor(r.t_s);
        b->timestamp.tv_sec = static_cast<time_t>(whole);
        b->timestamp.tv_usec = static_cast<suseconds_t>(std::lround((r.t_s - whole) * 1e6));
        return 0;
      }
      case VIDIOC_STREAMON:
        streaming = true;
        return 0;
      case VIDIOC_STREAMOFF:
        streaming = false;
        ++streamoff;
        return 0;
    }
    return fail(ENOTTY);
  }

 private:
  static constexpr std::size_t kStride = 1 << 24;  // mmap offset per buffer
  struct Ready {
    std::uint32_t index, seq;
    double t_s;
    bool corrupt;
  };
  std::vector<std::vector<std::uint8_t>> buffers_;
  std::deque<std::uint32_t> queued_;
  std::deque<Ready> ready_;
  v4l2_pix_format fmt_{};
  static int fail(int e) {
    errno = e;
    return -1;
  }
};

CaptureOptions options() {
  CaptureOptions o;
  o.path = "/dev/video9";
  o.width_px = 64;
  o.height_px = 48;
  o.clock_origin_s = 1000.0;
  return o;
}

void check_frame(const GreyFrame& f, std::uint32_t seq) {
  REQUIRE(f.width_px == 64);
  REQUIRE(f.height_px == 48);
  std::size_t wrong = 0;
  for (std::uint32_t y = 0; y < 48; ++y)
    for (std::uint32_t x = 0; x < 64; ++x) wrong += f.pixels[y * 64 + x] != FakeDevice::luma(x, y, seq);
  CHECK(wrong == 0);
}

}  // namespace

TEST_CASE("YUYV camera: format negotiation, luma with padded lines, timestamps, buffer recycling", "[v4l2]") {
  auto dev = std::make_shared<FakeDevice>();
  dev->granted_fps = 15;  // the driver cannot do 30
  {
    Capture cap(options(), dev);
    CHECK(cap.format() == "YUYV");  // GREY refused, YUYV taken
    CHECK(cap.width_px() == 64);
    CHECK(cap.fps() == Approx(15));
    CHECK(dev->streaming);
    CHECK(dev->mapped == 4);
    GreyFrame f;
    for (std::uint32_t k = 0; k < 10; ++k) {  // more frames than buffers: buffers come back
      dev->expose(k, 1000.5 + k / 30.0);
      REQUIRE(cap.next(f) == CaptureStatus::ok);
      check_frame(f, k);
      CHECK(f.sequence == k);
      CHECK(f.driver_timestamp);
      CHECK(f.t_s == Approx(0.5 + k / 30.0).margin(2e-6));
    }
  }
  // Destruction stops streaming, unmaps every buffer, closes the device.
  CHECK(dev->streamoff == 1);
  CHECK(dev->mapped == 0);
  CHECK(dev->open_fds == 0);
}

TEST_CASE("GREY and planar YUV cameras give their luma plane", "[v4l2]") {
  for (std::uint32_t f4 : {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUV420, V4L2_PIX_FMT_NV12}) {
    auto dev = std::make_shared<FakeDevice>();
    dev->formats = {V4L2_PIX_FMT_MJPEG, f4};
    Capture cap(options(), dev);
    GreyFrame f;
    dev->expose(3, 1001.0);
    REQUIRE(cap.next(f) == CaptureStatus::ok);
    check_frame(f, 3);
  }
}

TEST_CASE("Device errors are clear: missing, not a camera, no usable format", "[v4l2][errors]") {
  auto missing = std::make_shared<FakeDevice>();
  missing->exists = false;
  CHECK_THROWS_WITH(Capture(options(), missing), "cannot open /dev/video9: No such file or directory");
  auto output_only = std::make_shared<FakeDevice>();
  output_only->caps = V4L2_CAP_VIDEO_OUTPUT | V4L2_CAP_STREAMING;
  CHECK_THROWS_WITH(Capture(options(), output_only), Catch::Contains("(fake camera) is not a video capture device"));
  CHECK(output_only->open_fds == 0);  // closed again
  auto mjpeg = std::make_shared<FakeDevice>();
  mjpeg->formats = {V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_H264};
  CHECK_THROWS_WITH(Capture(options(), mjpeg), Catch::Contains("the device offers MJPG, H264"));
  CHECK(mjpeg->open_fds == 0);
  CaptureOptions bad = options();
  bad.buffers = 1;
  CHECK_THROWS_WITH(Capture(bad, std::make_shared<FakeDevice>()), Catch::Contains("options out of range"));
}

TEST_CASE("A device that stops delivering, flags a corrupt frame, then vanishes", "[v4l2][errors]") {
  auto dev = std::make_shared<FakeDevice>();
  Capture cap(options(), dev);
  GreyFrame f;
  CHECK(cap.next(f) == CaptureStatus::timeout);
  CHECK_THAT(cap.message(), Catch::Contains("no frame for 1000 ms"));
  dev->expose(0, 1001.0, /*corrupt=*/true);
  CHECK(cap.next(f) == CaptureStatus::timeout);  // dropped, with the reason
  CHECK_THAT(cap.message(), Catch::Contains("frame 0 as corrupted"));
  dev->expose(1, 1001.1);
  REQUIRE(cap.next(f) == CaptureStatus::ok);  // delivering again
  check_frame(f, 1);
  dev->dqbuf_errno = ENODEV;
  CHECK(cap.next(f) == CaptureStatus::device_lost);
  CHECK_THAT(cap.message(), Catch::Contains("/dev/video9"));
}

TEST_CASE("Without a monotonic driver timestamp the read time is used, and said", "[v4l2]") {
  auto dev = std::make_shared<FakeDevice>();
  dev->ts_flag = V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN;
  dev->now_s = 1002.25;
  Capture cap(options(), dev);
  GreyFrame f;
  dev->expose(0, 5.0);
  REQUIRE(cap.next(f) == CaptureStatus::ok);
  CHECK_FALSE(f.driver_timestamp);
  CHECK(f.t_s == Approx(2.25));
}
