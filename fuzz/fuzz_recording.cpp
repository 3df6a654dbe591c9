// libFuzzer target over every parser of files and device data: the recording format, the core's
// handling of raw encoder vectors, trajectory files, egoflow.yaml, HRLV serial lines and the
// L3GD20H driver on arbitrary bus answers. The first byte picks the parser; the rest is the
// file's content, handed over through an in-memory file (memfd) so the real path-based readers
// run unchanged.
// Only FormatError may escape a reader; anything else (a crash, a sanitizer report, another
// exception) is a finding.
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "egoflow/core/sonar/hrlv.hpp"
#include "egoflow/egoflow.hpp"
#include "egoflow/i2c/l3gd20h.hpp"
#include "egoflow/live/live.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/sim/trajectory.hpp"

namespace {
// An I²C device whose every read returns the fuzzer's bytes (WHO_AM_I first, then whatever it
// says: FIFO levels, bursts, read-backs), and whose transfers fail when a byte says so.
class FuzzBus final : public egoflow::i2c::Device {
 public:
  FuzzBus(const std::uint8_t* d, std::size_t n) : d_(d), n_(n) {}
  int open(const char*, int) override { return 3; }
  int close(int) override { return 0; }
  double monotonic_s() override { return t_ += 0.003; }
  void sleep_s(double s) override { t_ += s; }
  int ioctl(int, unsigned long req, void* arg) override {
    if (req == I2C_FUNCS) {
      *static_cast<unsigned long*>(arg) = I2C_FUNC_I2C;
      return 0;
    }
    if (pos_ >= n_) return errno = ETIMEDOUT, -1;
    const std::uint8_t ctl = d_[pos_++];
    if (ctl == 0xEE) return errno = EREMOTEIO, -1;
    auto* x = static_cast<i2c_rdwr_ioctl_data*>(arg);
    for (unsigned m = 0; m < x->nmsgs; ++m)
      if (x->msgs[m].flags & I2C_M_RD)
        for (unsigned i = 0; i < x->msgs[m].len; ++i) x->msgs[m].buf[i] = pos_ < n_ ? d_[pos_++] : 0;
    return int(x->nmsgs);
  }

 private:
  const std::uint8_t* d_;
  std::size_t n_, pos_ = 0;
  double t_ = 0;
};

struct MemFile {
  int fd = -1;
  std::string path;
  MemFile(const std::uint8_t* data, std::size_t size) {
    fd = memfd_create("egoflow_fuzz", 0);
    if (fd >= 0 && size) {
      if (write(fd, data, size) != static_cast<ssize_t>(size)) {
        close(fd);
        fd = -1;
      }
    }
    path = "/proc/self/fd/" + std::to_string(fd);
  }
  ~MemFile() {
    if (fd >= 0) close(fd);
  }
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::uint8_t which = data[0] % 9;
  MemFile f(data + 1, size - 1);
  if (f.fd < 0) return 0;
  try {
    switch (which) {
      case 0:
        (void)egoflow::recorded::read_camera_yaml(f.path);
        break;
      case 1: {
        egoflow::recorded::Cut cut;  // the cut-tolerant reading first: its own errors only
        try {
          (void)egoflow::recorded::read_frames_pts(f.path, &cut);
        } catch (const egoflow::recorded::FormatError&) {
        }
        (void)egoflow::recorded::read_frames_pts(f.path);
        break;
      }
      case 2: {
        egoflow::recorded::Cut cut;
        try {
          egoflow::recorded::CsvReader r(f.path, egoflow::recorded::gyro_header(), &cut);
          std::vector<double> v;
          while (r.next(v)) {
          }
        } catch (const egoflow::recorded::FormatError&) {
        }
        egoflow::recorded::CsvReader r(f.path, egoflow::recorded::gyro_header());
        std::vector<double> v;
        while (r.next(v)) {
        }
        break;
      }
      case 3:
        (void)egoflow::recorded::read_truth(f.path);
        break;
      case 6:
        (void)egoflow::live::read_config(f.path);
        break;
      case 7: {
        // HRLV serial lines: every CR-terminated piece.
        const char* p = reinterpret_cast<const char*>(data + 1);
        std::size_t start = 0;
        double m = 0;
        for (std::size_t i = 0; i + 1 < size; ++i)
          if (p[i] == '\r') {
            (void)egoflow::sonar::parse_hrlv_line(p + start, i - start, m);
            start = i + 1;
          }
        break;
      }
      case 8: {
        // The gyro driver on arbitrary device answers.
        auto bus = std::make_shared<FuzzBus>(data + 1, size - 1);
        egoflow::i2c::L3gd20h g({}, bus);
        std::vector<egoflow::i2c::GyroReading> out;
        out.reserve(64);
        if (g.open() == egoflow::i2c::GyroStatus::ok)
          for (int k = 0; k < 50; ++k) {
            out.clear();
            (void)g.poll(out);
          }
        (void)g.temperature_c();
        break;
      }
      case 5: {
        // The simulator's trajectory files (by-name CSV columns, Hermite waypoints).
        const egoflow::sim::Trajectory t = egoflow::sim::load_trajectory(f.path);
        for (double tt : {-1.0, 0.0, 0.5 * t.duration_s(), t.duration_s() + 1.0}) (void)t.body_rate_rps(tt);
        break;
      }
      case 4: {
        // Arbitrary vector records through the reader, the inline view and the robust fit.
        const egoflow::InlineVectorLayout layout = egoflow::InlineVectorLayout::h264(96, 64);
        egoflow::recorded::Cut cut;  // a partial last frame is a cut here, not an error
        egoflow::recorded::InlineVectorReader r(f.path, layout, (data[0] / 9) % 2 ? &cut : nullptr);
        egoflow::FieldFitWorkspace<float> ws(layout.blocks());
        while (const std::uint8_t* frame = r.next()) {
          const egoflow::InlineVectorFieldView<float> view(frame, layout, 0.0);
          const auto res = egoflow::fit_field_se2(view, egoflow::RansacOptions{}, ws);
          if (res.ok() && !(std::isfinite(res.model.angle()) && res.model.translation().allFinite())) __builtin_trap();
        }
        break;
      }
    }
  } catch (const egoflow::recorded::FormatError&) {
  }
  return 0;
}
