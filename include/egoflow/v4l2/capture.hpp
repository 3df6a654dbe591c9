#pragma once
// egoflow::v4l2 — grey frames from a Linux camera through V4L2 directly: memory-mapped streaming
// buffers, a grey or YUV format (GREY, YUYV, YU12/NV12; the luma plane is what the matcher uses),
// the requested size and rate, and the driver's buffer timestamps on the recording clock.
//
// Every system call goes through the small `Device` interface, so that the capture logic is
// tested against a fake device at the ioctl boundary (no camera exists on the build machines).
// Real cameras: see docs/v4l2.md.
#include <poll.h>
#include <sys/types.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace egoflow::v4l2 {

/// The operating-system boundary: the calls the capture makes, with the kernel's semantics
/// (−1 and errno on failure).
class Device {
 public:
  virtual ~Device() = default;
  virtual int open(const char* path, int flags) = 0;
  virtual int close(int fd) = 0;
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* mmap(std::size_t length, int fd, off_t offset) = 0;  ///< MAP_FAILED on failure
  virtual int munmap(void* addr, std::size_t length) = 0;
  virtual int poll(struct pollfd* fds, nfds_t n, int timeout_ms) = 0;
  virtual double monotonic_s() = 0;  ///< CLOCK_MONOTONIC
};
/// The real system calls.
std::shared_ptr<Device> system_device();

/// The device cannot be used (missing, not a camera, no usable format); the message says which
/// device and why.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct CaptureOptions {
  std::string path = "/dev/video0";
  int width_px = 640;
  int height_px = 480;
  double fps = 30.0;
  int buffers = 4;        ///< streaming buffers requested (the driver may grant more)
  int timeout_ms = 1000;  ///< next() reports a timeout after this long without a frame
  /// Recording clock: frame time = buffer timestamp (CLOCK_MONOTONIC) − clock_origin_s.
  double clock_origin_s = 0.0;
};

enum class CaptureStatus : std::uint8_t {
  ok = 0,
  timeout,      ///< no frame within timeout_ms (the device stopped delivering); try again
  device_lost,  ///< the device went away (unplugged, driver error); reopen to continue
};
const char* to_string(CaptureStatus s) noexcept;

struct GreyFrame {
  std::vector<std::uint8_t> pixels;  ///< width × height, reused between calls
  int width_px = 0, height_px = 0;
  double t_s = 0;                ///< on the recording clock
  std::uint32_t sequence = 0;    ///< the driver's frame counter (gaps = dropped frames)
  bool driver_timestamp = true;  ///< false: the driver gives no monotonic time; read time used
};

class Capture {
 public:
  /// Opens and configures the device and starts streaming. Throws Error.
  explicit Capture(const CaptureOptions& opt, std::shared_ptr<Device> dev = system_device());
  ~Capture();  ///< stops streaming, unmaps, closes
  Capture(const Capture&) = delete;
  Capture& operator=(const Capture&) = delete;

  /// The next frame's luma. On timeout or device_lost, `out` is untouched and message() says why.
  CaptureStatus next(GreyFrame& out);
  const std::string& message() const noexcept;

  int width_px() const noexcept;
  int height_px() const noexcept;
  std::string format() const;   ///< FourCC of the negotiated format, e.g. "YUYV"
  double fps() const noexcept;  ///< as granted by the driver (0 if it does not say)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace egoflow::v4l2
