#include "egoflow/i2c/l3gd20h.hpp"

#include <fcntl.h>
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <thread>

#include "egoflow/clock.hpp"

namespace egoflow::i2c {

namespace {

// L3GD20H registers and bits (ST datasheet DocID023469, section 7).
constexpr std::uint8_t kWhoAmI = 0x0F, kCtrl1 = 0x20, kCtrl4 = 0x23, kCtrl5 = 0x24, kOutTemp = 0x26, kOutXL = 0x28,
                       kFifoCtrl = 0x2E, kFifoSrc = 0x2F, kLowOdr = 0x39;
constexpr std::uint8_t kAutoIncrement = 0x80;  // sub-address MSB: multi-byte read
constexpr std::uint8_t kIdL3gd20h = 0xD7, kIdL3gd20 = 0xD4;
constexpr std::uint8_t kFifoOvrn = 0x40, kFifoEmpty = 0x20, kFifoLevel = 0x1F;
constexpr int kFifoDepth = 32;

class SystemDevice final : public Device {
 public:
  int open(const char* path, int flags) override { return ::open(path, flags); }
  int close(int fd) override { return ::close(fd); }
  int ioctl(int fd, unsigned long request, void* arg) override { return ::ioctl(fd, request, arg); }
  double monotonic_s() override { return egoflow::monotonic_s(); }
  void sleep_s(double s) override { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }
};

GyroStatus from_errno(int e) {
  switch (e) {
    case ENXIO:
    case EREMOTEIO:
      return GyroStatus::nack;
    case ETIMEDOUT:
    case EAGAIN:
      return GyroStatus::timeout;
    case ENODEV:
    case ENOENT:
    case EBADF:
    case ESHUTDOWN:
      return GyroStatus::device_lost;
    default:
      return GyroStatus::bus_error;
  }
}

std::string hex(int v) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%02X", v & 0xff);
  return b;
}

}  // namespace

std::shared_ptr<Device> system_device() { return std::make_shared<SystemDevice>(); }

const char* to_string(GyroStatus s) noexcept {
  switch (s) {
    case GyroStatus::ok:
      return "ok";
    case GyroStatus::no_data:
      return "no_data";
    case GyroStatus::overrun:
      return "overrun";
    case GyroStatus::nack:
      return "nack";
    case GyroStatus::timeout:
      return "timeout";
    case GyroStatus::bus_error:
      return "bus_error";
    case GyroStatus::wrong_id:
      return "wrong_id";
    case GyroStatus::stuck:
      return "stuck";
    case GyroStatus::device_lost:
      return "device_lost";
  }
  return "unknown";
}

L3gd20hConfig l3gd20h_config(const L3gd20hOptions& opt) {
  // CTRL1 DR[1:0] BW[1:0] → low-pass cut-off (datasheet Table 21, LOW_ODR = 0); 0: not offered.
  struct Rate {
    double odr;
    double cutoff[4];
  };
  static constexpr Rate kRates[] = {
      {100, {12.5, 25, 25, 25}}, {200, {12.5, 0, 0, 70}}, {400, {20, 25, 50, 110}}, {800, {30, 35, 0, 100}}};
  L3gd20hConfig c;
  int dr = -1;
  for (int i = 0; i < 4; ++i)
    if (opt.odr_hz == kRates[i].odr) dr = i;
  if (dr < 0)
    throw std::invalid_argument("L3GD20H: output rate " + std::to_string(opt.odr_hz) + " Hz is not one of 100, 200, 400, 800");
  int bw = 0;
  for (int i = 0; i < 4; ++i) {
    const double f = kRates[dr].cutoff[i];
    if (f > 0 && std::abs(f - opt.bandwidth_hz) < std::abs(kRates[dr].cutoff[bw] - opt.bandwidth_hz)) bw = i;
  }
  int fs;
  switch (opt.full_scale_dps) {
    case 245:
      fs = 0, c.sensitivity_dps_per_lsb = 8.75e-3;
      break;
    case 500:
      fs = 1, c.sensitivity_dps_per_lsb = 17.5e-3;
      break;
    case 2000:
      fs = 2, c.sensitivity_dps_per_lsb = 70e-3;
      break;
    default:
      throw std::invalid_argument("L3GD20H: full scale " + std::to_string(opt.full_scale_dps) +
                                  " dps is not one of 245, 500, 2000");
  }
  c.odr_hz = kRates[dr].odr;
  c.bandwidth_hz = kRates[dr].cutoff[bw];
  c.full_scale_dps = opt.full_scale_dps;
  c.ctrl1 = std::uint8_t(dr << 6 | bw << 4 | 0x0F);  // normal mode, X, Y, Z on
  c.ctrl4 = std::uint8_t(0x80 | fs << 4);            // block data update: never half an old sample
  c.ctrl5 = 0x40;                                    // FIFO on
  c.fifo_ctrl = 0x40;                                // stream mode (FM = 010): the oldest sample goes when full
  return c;
}

L3gd20h::L3gd20h(const L3gd20hOptions& opt, std::shared_ptr<Device> dev)
    : opt_(opt), dev_(std::move(dev)), cfg_(l3gd20h_config(opt)) {
  period_s_ = 1.0 / cfg_.odr_hz;
}

L3gd20h::~L3gd20h() { close_bus(); }

void L3gd20h::close_bus() {
  // A failed device is looked for again only after reopen_interval_s.
  last_open_attempt_s_ = std::max(last_open_attempt_s_, dev_->monotonic_s() - 1e-9);
  if (fd_ >= 0) dev_->close(fd_);
  fd_ = -1;
  configured_ = false;
}

GyroStatus L3gd20h::fail(GyroStatus s, const std::string& what) {
  message_ = opt_.bus + (cfg_.address ? " @" + hex(cfg_.address) : std::string()) + ": " + what;
  return s;
}

GyroStatus L3gd20h::read_regs(std::uint8_t reg, std::uint8_t* out, std::size_t n) {
  std::uint8_t r = n > 1 ? std::uint8_t(reg | kAutoIncrement) : reg;
  i2c_msg msgs[2] = {{std::uint16_t(cfg_.address), 0, 1, &r}, {std::uint16_t(cfg_.address), I2C_M_RD, std::uint16_t(n), out}};
  i2c_rdwr_ioctl_data d{msgs, 2};
  if (dev_->ioctl(fd_, I2C_RDWR, &d) < 0) {
    const int e = errno;
    return fail(from_errno(e), "reading register " + hex(reg) + ": " + std::strerror(e));
  }
  return GyroStatus::ok;
}

GyroStatus L3gd20h::write_reg(std::uint8_t reg, std::uint8_t value) {
  std::uint8_t buf[2] = {reg, value};
  i2c_msg msg{std::uint16_t(cfg_.address), 0, 2, buf};
  i2c_rdwr_ioctl_data d{&msg, 1};
  if (dev_->ioctl(fd_, I2C_RDWR, &d) < 0) {
    const int e = errno;
    return fail(from_errno(e), "writing register " + hex(reg) + ": " + std::strerror(e));
  }
  return GyroStatus::ok;
}

GyroStatus L3gd20h::open() {
  close_bus();
  last_open_attempt_s_ = dev_->monotonic_s();
  fd_ = dev_->open(opt_.bus.c_str(), O_RDWR | O_CLOEXEC);
  if (fd_ < 0) {
    const int e = errno;
    if (e == ENOENT)
      return fail(GyroStatus::device_lost, "no such I2C bus (on a Pi: dtparam=i2c_arm=on in config.txt, then modprobe i2c-dev)");
    if (e == EACCES) return fail(GyroStatus::bus_error, "permission denied (add the user to the i2c group)");
    return fail(from_errno(e), std::string("cannot open: ") + std::strerror(e));
  }
  unsigned long funcs = 0;
  if (dev_->ioctl(fd_, I2C_FUNCS, &funcs) < 0 || !(funcs & I2C_FUNC_I2C)) {
    close_bus();
    return fail(GyroStatus::bus_error, "the adapter cannot do combined I2C transfers (I2C_FUNC_I2C)");
  }
  const int candidates[2] = {opt_.address ? opt_.address : 0x6B, opt_.address ? 0 : 0x6A};
  GyroStatus last = GyroStatus::nack;
  bool wrong_id = false;
  std::string why;
  for (int a : candidates) {
    if (!a) continue;
    cfg_.address = a;
    std::uint8_t id = 0;
    last = read_regs(kWhoAmI, &id, 1);
    if (last != GyroStatus::ok) {
      why += (why.empty() ? "" : "; ") + message_;
      if (last == GyroStatus::nack) continue;
      break;
    }
    if (id == kIdL3gd20h || id == kIdL3gd20) {
      cfg_.who_am_i = id;
      return configure();
    }
    wrong_id = true;
    why += (why.empty() ? "" : "; ") + opt_.bus + " @" + hex(a) + ": WHO_AM_I is " + hex(id) +
           ", expected 0xD7 (L3GD20H) or 0xD4 (L3GD20)";
  }
  close_bus();
  cfg_.address = 0;
  // A part that answered with another identity: wrong_id, whether or not a second address was
  // tried (with one address given, the last read *succeeded*, and returning its ok sent callers
  // into a poll loop that reopened forever).
  if (wrong_id && (last == GyroStatus::nack || last == GyroStatus::ok)) last = GyroStatus::wrong_id;
  message_ = last == GyroStatus::nack ? opt_.bus + ": no L3GD20H answers at " +
                                            (opt_.address ? hex(opt_.address) : std::string("0x6B or 0x6A")) + " (" + why + ")"
                                      : why;
  return last;
}

GyroStatus L3gd20h::configure() {
  // Power down, set scale and FIFO, pass through bypass (which empties the FIFO), stream, power up;
  // then read CTRL1 back: a device that does not keep what it is told is not configured.
  const std::pair<std::uint8_t, std::uint8_t> writes[] = {{kCtrl1, 0x00},       {kLowOdr, 0x00},   {kCtrl4, cfg_.ctrl4},
                                                          {kCtrl5, cfg_.ctrl5}, {kFifoCtrl, 0x00}, {kFifoCtrl, cfg_.fifo_ctrl},
                                                          {kCtrl1, cfg_.ctrl1}};
  for (const auto& [reg, value] : writes)
    if (const GyroStatus s = write_reg(reg, value); s != GyroStatus::ok) {
      close_bus();
      return s;
    }
  std::uint8_t back[5] = {};
  if (const GyroStatus s = read_regs(kCtrl1, back, 5); s != GyroStatus::ok) {
    close_bus();
    return s;
  }
  if (back[0] != cfg_.ctrl1 || back[3] != cfg_.ctrl4 || back[4] != cfg_.ctrl5) {
    close_bus();
    return fail(GyroStatus::bus_error,
                "configuration did not hold (CTRL1 reads " + hex(back[0]) + ", wrote " + hex(cfg_.ctrl1) + ")");
  }
  configured_ = true;
  clock_reads_ = 0;
  same_raw_ = 0;
  message_.clear();
  return GyroStatus::ok;
}

void L3gd20h::timestamp(std::size_t first, std::size_t n, double t_read, bool overrun, std::vector<GyroReading>& out) {
  // Sample k of the stream was taken at or before the read that found it. Over the last reads
  // (a ring of up to kClockReads), the period is the least-squares slope of read time against
  // sample index, and the time of the newest sample the tightest bound any read gives:
  //   t(c) = min_k (t_k + (c − c_k)·T).
  // Reads come at all phases of the sample clock, so the bound is within a small part of a period
  // of the truth (a single read only bounds it within a whole period). An overrun lost an unknown
  // number of samples: the index restarts.
  if (overrun) clock_reads_ = 0;
  const std::int64_t c = clock_reads_ == 0 ? 0 : clock_index_[(clock_head_ + kClockReads - 1) % kClockReads] + std::int64_t(n);
  clock_index_[clock_head_] = c;
  clock_time_[clock_head_] = t_read;
  clock_head_ = (clock_head_ + 1) % kClockReads;
  clock_reads_ = std::min(clock_reads_ + 1, kClockReads);
  const double nominal = 1.0 / cfg_.odr_hz;
  double T = nominal;
  const std::size_t oldest = (clock_head_ + kClockReads - clock_reads_) % kClockReads;
  if (clock_reads_ >= 8 && c - clock_index_[oldest] >= 50) {
    double sc = 0, st = 0, scc = 0, sct = 0;
    for (std::size_t i = 0; i < clock_reads_; ++i) {
      const std::size_t k = (oldest + i) % kClockReads;
      const double x = double(clock_index_[k] - c), y = clock_time_[k] - t_read;
      sc += x, st += y, scc += x * x, sct += x * y;
    }
    const double m = double(clock_reads_), den = m * scc - sc * sc;
    if (den > 0) T = std::clamp((m * sct - sc * st) / den, 0.9 * nominal, 1.1 * nominal);
  }
  period_s_ = T;
  double newest = t_read;
  for (std::size_t i = 0; i < clock_reads_; ++i) {
    const std::size_t k = (oldest + i) % kClockReads;
    newest = std::min(newest, clock_time_[k] + double(c - clock_index_[k]) * T);
  }
  for (std::size_t i = 0; i < n; ++i) out[first + i].t_s = newest - double(n - 1 - i) * T - opt_.clock_origin_s;
}

GyroStatus L3gd20h::poll(std::vector<GyroReading>& out) {
  if (!configured_) {
    if (dev_->monotonic_s() - last_open_attempt_s_ < opt_.reopen_interval_s) return GyroStatus::device_lost;
    const bool was_running = samples_ > 0;
    const GyroStatus s = open();
    if (s != GyroStatus::ok) return s;
    recoveries_ += was_running;
  }
  std::uint8_t src = 0;
  GyroStatus s = read_regs(kFifoSrc, &src, 1);
  const double t_read = dev_->monotonic_s();
  if (s != GyroStatus::ok) {
    close_bus();
    return s;
  }
  const bool overrun = src & kFifoOvrn;
  const int n = (src & kFifoEmpty) ? 0 : (overrun ? kFifoDepth : (src & kFifoLevel));
  if (n == 0) return GyroStatus::no_data;
  if ((s = read_regs(kOutXL, burst_, std::size_t(n) * 6)) != GyroStatus::ok) {
    close_bus();
    return s;
  }
  const std::size_t first = out.size();
  const double k = cfg_.sensitivity_dps_per_lsb * M_PI / 180.0;
  for (int i = 0; i < n; ++i) {
    const std::uint8_t* b = burst_ + 6 * i;
    std::int16_t raw[3];
    for (int a = 0; a < 3; ++a) raw[a] = std::int16_t(std::uint16_t(b[2 * a]) | std::uint16_t(b[2 * a + 1]) << 8);
    same_raw_ = (raw[0] == last_raw_[0] && raw[1] == last_raw_[1] && raw[2] == last_raw_[2]) ? same_raw_ + 1 : 0;
    std::copy(raw, raw + 3, last_raw_);
    GyroReading r;
    r.rate_rps = k * Eigen::Vector3d(raw[0], raw[1], raw[2]) - bias_rps_;
    out.push_back(r);
  }
  timestamp(first, std::size_t(n), t_read, overrun, out);
  samples_ += std::size_t(n);
  if (same_raw_ >= opt_.stuck_samples)
    return fail(GyroStatus::stuck, "output unchanged for " + std::to_string(same_raw_) + " samples (a live sensor shows noise)");
  if (overrun) {
    ++overruns_;
    return fail(GyroStatus::overrun, "FIFO overrun: samples were lost (poll at least every " +
                                         std::to_string(int(1000.0 * kFifoDepth / cfg_.odr_hz)) + " ms)");
  }
  return GyroStatus::ok;
}

double L3gd20h::temperature_c() {
  if (!configured_) return std::nan("");
  std::uint8_t v = 0;
  if (read_regs(kOutTemp, &v, 1) != GyroStatus::ok) return std::nan("");
  return 25.0 - double(std::int8_t(v));
}

bool L3gd20h::calibrate_bias(double seconds, double max_noise_dps) {
  std::vector<GyroReading> buf;
  buf.reserve(64);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum2 = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  const Eigen::Vector3d keep = bias_rps_;
  bias_rps_.setZero();
  const double t_end = dev_->monotonic_s() + seconds;
  while (dev_->monotonic_s() < t_end) {
    buf.clear();
    const GyroStatus s = poll(buf);
    if (s != GyroStatus::ok && s != GyroStatus::no_data && s != GyroStatus::overrun) {
      bias_rps_ = keep;
      message_ = "bias calibration: " + message_;
      return false;
    }
    for (const auto& r : buf) {
      sum += r.rate_rps;
      sum2 += r.rate_rps.cwiseProduct(r.rate_rps);
      ++n;
    }
    dev_->sleep_s(0.02);
  }
  const double expected = seconds * cfg_.odr_hz;
  if (double(n) < 0.5 * expected) {
    bias_rps_ = keep;
    message_ = "bias calibration: only " + std::to_string(n) + " samples in " + std::to_string(seconds) + " s";
    return false;
  }
  const Eigen::Vector3d mean = sum / double(n);
  const Eigen::Vector3d sd = (sum2 / double(n) - mean.cwiseProduct(mean)).cwiseMax(0.0).cwiseSqrt() * 180.0 / M_PI;
  if (sd.maxCoeff() > max_noise_dps) {
    bias_rps_ = keep;
    char b[160];
    std::snprintf(b, sizeof b,
                  "bias calibration: the rate varies by %.2f deg/s (more than %.2f): the vehicle moved; keep it still",
                  sd.maxCoeff(), max_noise_dps);
    message_ = b;
    return false;
  }
  bias_rps_ = mean;
  bias_sigma_rps_ = sd * (M_PI / 180.0) / std::sqrt(double(n));
  return true;
}

}  // namespace egoflow::i2c
