#pragma once
// An L3GD20H behind the i2c-dev calls: the register map, the sample clock (at its own, slightly
// wrong, output rate), the 32-level FIFO in bypass or stream mode with the read-address wrap, and
// faults (no acknowledge, bus timeouts, a bus that vanishes, garbage, a stuck output). Time is
// virtual: each transfer costs a little, sleep advances it.
#include <linux/i2c-dev.h>
#include <linux/i2c.h>

#include <Eigen/Core>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <deque>
#include <functional>
#include <random>
#include <vector>

#include "egoflow/i2c/l3gd20h.hpp"

namespace egoflow::testing {

class EmulatedL3gd20h final : public i2c::Device {
 public:
  enum class Fault { none, nack, timeout, vanished, garbage, stuck };

  int address = 0x6B;
  std::uint8_t who_am_i = 0xD7;
  double true_odr_hz = 194.0;  ///< a real part's rate is a few % off nominal
  std::function<Eigen::Vector3d(double)> rate_dps = [](double) { return Eigen::Vector3d::Zero(); };
  Eigen::Vector3d bias_dps = Eigen::Vector3d::Zero();
  double noise_dps = 0.03;     ///< a live sensor is never quiet (~3 LSB at 245 dps)
  double transfer_s = 0.0002;  ///< each ioctl takes this long
  Fault fault = Fault::none;
  double t = 100.0;  ///< CLOCK_MONOTONIC
  std::array<std::uint8_t, 0x40> regs{};
  /// Every sample the part produced: its time and the rate it measured (truth for the tests).
  std::vector<std::pair<double, Eigen::Vector3d>> produced;
  std::size_t lost = 0;  ///< samples the stream-mode FIFO overwrote
  int opens = 0;

  EmulatedL3gd20h() { regs[0x20] = 0x07; }

  int open(const char*, int) override {
    if (fault == Fault::vanished) return errno = ENOENT, -1;
    ++opens;
    return 7;
  }
  int close(int) override { return 0; }
  double monotonic_s() override { return t; }
  void sleep_s(double s) override { advance(s); }

  void advance(double s) {
    t += s;
    produce();
  }

  int ioctl(int fd, unsigned long request, void* arg) override {
    if (fd != 7) return errno = EBADF, -1;
    if (request == I2C_FUNCS) {
      *static_cast<unsigned long*>(arg) = I2C_FUNC_I2C;
      return 0;
    }
    if (request != I2C_RDWR) return errno = ENOTTY, -1;
    advance(transfer_s);
    if (fault == Fault::vanished) return errno = ENODEV, -1;
    if (fault == Fault::timeout) return errno = ETIMEDOUT, -1;
    auto* d = static_cast<i2c_rdwr_ioctl_data*>(arg);
    for (unsigned m = 0; m < d->nmsgs; ++m)
      if (d->msgs[m].addr != address || fault == Fault::nack) return errno = EREMOTEIO, -1;
    if (d->nmsgs == 1 && !(d->msgs[0].flags & I2C_M_RD) && d->msgs[0].len == 2) {
      write(d->msgs[0].buf[0], d->msgs[0].buf[1]);
      return 1;
    }
    if (d->nmsgs == 2 && d->msgs[0].len == 1 && (d->msgs[1].flags & I2C_M_RD)) {
      read(d->msgs[0].buf[0], d->msgs[1].buf, d->msgs[1].len);
      return 2;
    }
    return errno = EINVAL, -1;
  }

  std::size_t fifo_level() const { return fifo_.size(); }

 private:
  bool fifo_stream() const { return (regs[0x24] & 0x40) && (regs[0x2E] >> 5) == 2; }
  double sensitivity() const {
    const int fs = (regs[0x23] >> 4) & 3;
    return fs == 0 ? 8.75e-3 : fs == 1 ? 17.5e-3 : 70e-3;
  }

  void write(std::uint8_t reg, std::uint8_t v) {
    if (reg == 0x0F || reg == 0x26 || reg == 0x27 || (reg >= 0x28 && reg <= 0x2D) || reg == 0x2F) return;  // read-only
    if (reg == 0x2E && (v >> 5) == 0) fifo_.clear();  // bypass empties the FIFO
    if (reg == 0x20 && (v & 0x08) && !(regs[0x20] & 0x08)) next_sample_t_ = t + 1.0 / true_odr_hz;
    regs[reg & 0x3F] = v;
  }

  void read(std::uint8_t sub, std::uint8_t* out, std::size_t n) {
    const bool inc = sub & 0x80;
    std::uint8_t a = sub & 0x7F;
    for (std::size_t i = 0; i < n; ++i) {
      out[i] = fault == Fault::garbage ? std::uint8_t(rng_()) : value(a);
      if (a >= 0x28 && a <= 0x2D) {
        if (a == 0x2D) {
          // After OUT_Z_H the next FIFO level comes up and, with the FIFO on, the address wraps.
          if (fifo_stream() && !fifo_.empty()) fifo_.pop_front();
          a = fifo_stream() ? std::uint8_t(0x28) : std::uint8_t(0x2E);
          continue;
        }
      }
      if (inc) ++a;
    }
  }

  std::uint8_t value(std::uint8_t a) {
    if (a == 0x0F) return who_am_i;
    if (a == 0x2F) {
      const std::size_t level = fifo_.size();
      return std::uint8_t((level == 0 ? 0x20 : 0) | (level >= 32 ? 0x40 : 0) | (level & 0x1F));
    }
    if (a >= 0x28 && a <= 0x2D) {
      const std::array<std::int16_t, 3>& s = fifo_stream() ? (fifo_.empty() ? last_ : fifo_.front()) : last_;
      const std::uint16_t v = std::uint16_t(s[std::size_t((a - 0x28) / 2)]);
      return (a - 0x28) % 2 ? std::uint8_t(v >> 8) : std::uint8_t(v & 0xff);
    }
    return regs[a];
  }

  void produce() {
    if (!(regs[0x20] & 0x08)) return;  // powered down
    std::normal_distribution<double> N(0, 1);
    while (next_sample_t_ <= t) {
      const double ts = next_sample_t_;
      next_sample_t_ += 1.0 / true_odr_hz;
      Eigen::Vector3d w = rate_dps(ts) + bias_dps;
      if (noise_dps > 0) w += noise_dps * Eigen::Vector3d(N(rng_), N(rng_), N(rng_));
      std::array<std::int16_t, 3> raw;
      for (int k = 0; k < 3; ++k)
        raw[std::size_t(k)] = std::int16_t(std::clamp(std::lround(w[k] / sensitivity()), -32768L, 32767L));
      if (fault == Fault::stuck) raw = {123, -45, 67};
      produced.emplace_back(ts, Eigen::Vector3d(raw[0], raw[1], raw[2]) * sensitivity());
      last_ = raw;
      if (fifo_stream()) {
        fifo_.push_back(raw);
        if (fifo_.size() > 32) {
          fifo_.pop_front();
          ++lost;
        }
      }
    }
  }

  std::deque<std::array<std::int16_t, 3>> fifo_;
  std::array<std::int16_t, 3> last_{};
  double next_sample_t_ = 1e300;
  std::mt19937_64 rng_{42};
};

}  // namespace egoflow::testing
