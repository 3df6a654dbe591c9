#pragma once
// The sensor buffers of the pipeline: gyro integration between frame times and attitude
// interpolation. No allocation after construction (every buffer is a fixed-capacity ring). The
// samples they take are in sensors/samples.hpp; the height filter is filters/height_filter.hpp.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/core/sensors/ring_buffer.hpp"
#include "egoflow/core/sensors/samples.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow {

// Samples in time order in a fixed-capacity ring: what the gyro and attitude buffers share.
template <class Sample>
class SampleSeries {
 public:
  explicit SampleSeries(std::size_t capacity) : buf_(capacity) {}
  /// Samples must arrive in time order; a non-finite, older or duplicate one is refused (false).
  bool push(const Sample& s) noexcept {
    if (!is_finite(s)) return false;
    if (!buf_.empty() && !(s.t_s > buf_.back().t_s)) return false;
    buf_.push(s);
    return true;
  }
  bool empty() const noexcept { return buf_.empty(); }
  void clear() noexcept { buf_.clear(); }
  std::size_t size() const noexcept { return buf_.size(); }
  const Sample& operator[](std::size_t i) const noexcept { return buf_[i]; }
  double newest_s() const noexcept { return buf_.empty() ? -HUGE_VAL : buf_.back().t_s; }
  double oldest_s() const noexcept { return buf_.empty() ? HUGE_VAL : buf_.front().t_s; }
  /// Drop samples older than t_s (keeping one before it for interpolation).
  void discard_before(double t_s) noexcept {
    while (buf_.size() > 2 && buf_[1].t_s < t_s) buf_.pop_front();
  }

 protected:
  // First index with a time after t (binary search over the ring).
  std::size_t upper(double t) const noexcept {
    std::size_t lo = 0, hi = buf_.size();
    while (lo < hi) {
      const std::size_t mid = (lo + hi) / 2;
      if (buf_[mid].t_s <= t)
        lo = mid + 1;
      else
        hi = mid;
    }
    return lo;
  }
  RingBuffer<Sample> buf_;
};

// ------------------------------------------------------------------------------------- gyro

/// Time-ordered gyro samples (already rotated into the camera frame and shifted to the camera
/// clock) and their integration over a frame interval.
class GyroBuffer : public SampleSeries<GyroSample> {
 public:
  explicit GyroBuffer(std::size_t capacity = 4096) : SampleSeries(capacity) {}

  /// Linear interpolation of the rate at t (clamped to the ends).
  Eigen::Vector3d rate_at(double t) const noexcept {
    if (buf_.empty()) return Eigen::Vector3d::Zero();
    if (t <= buf_.front().t_s) return buf_.front().rate_rps;
    if (t >= buf_.back().t_s) return buf_.back().rate_rps;
    const std::size_t i = upper(t);  // buf_[i-1].t <= t < buf_[i].t
    const GyroSample &a = buf_[i - 1], &b = buf_[i];
    const double u = (t - a.t_s) / (b.t_s - a.t_s);
    return (1 - u) * a.rate_rps + u * b.rate_rps;
  }

  /// prev_R_cur = ∏ exp((ω(t) − bias)·dt) over [t0, t1], the rate piecewise linear between
  /// samples and interpolated at both ends; each piece is integrated at its midpoint rate (exact
  /// to second order). Returns stale_gyro if the samples miss the interval by more than max_gap_s.
  Status integrate(double t0, double t1, const Eigen::Vector3d& bias, double max_gap_s, Eigen::Quaterniond& prev_q_cur,
                   Eigen::Vector3d* mean_rate = nullptr) const noexcept {
    prev_q_cur.setIdentity();
    if (mean_rate) mean_rate->setZero();
    if (buf_.empty()) return Status::no_gyro;
    if (!(t1 > t0)) return Status::bad_time;
    if (buf_.front().t_s > t0 + max_gap_s || buf_.back().t_s < t1 - max_gap_s) return Status::stale_gyro;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double ta = t0;
    Eigen::Vector3d wa = rate_at(t0);
    std::size_t i = upper(t0);
    double largest_gap = 0;
    while (ta < t1) {
      const bool have_next = i < buf_.size() && buf_[i].t_s < t1;
      const double tb = have_next ? buf_[i].t_s : t1;
      const Eigen::Vector3d wb = have_next ? buf_[i].rate_rps : rate_at(t1);
      const double dt = tb - ta;
      const Eigen::Vector3d w = 0.5 * (wa + wb) - bias;
      prev_q_cur = prev_q_cur * so3_exp(w * dt);
      sum += w * dt;
      largest_gap = std::max(largest_gap, dt);
      ta = tb;
      wa = wb;
      ++i;
    }
    prev_q_cur.normalize();
    if (mean_rate) *mean_rate = sum / (t1 - t0);
    return largest_gap > max_gap_s ? Status::stale_gyro : Status::ok;
  }
};

// --------------------------------------------------------------------------------- attitude

/// Time-ordered roll/pitch estimates with interpolation.
class AttitudeBuffer : public SampleSeries<AttitudeSample> {
 public:
  explicit AttitudeBuffer(std::size_t capacity = 1024) : SampleSeries(capacity) {}
  /// Interpolated (roll, pitch) at t if a sample lies within max_gap_s of t.
  bool at(double t, double max_gap_s, double& roll, double& pitch) const noexcept {
    if (buf_.empty()) return false;
    const std::size_t i = upper(t);
    if (i == 0) {
      if (buf_.front().t_s - t > max_gap_s) return false;
      roll = buf_.front().roll_rad, pitch = buf_.front().pitch_rad;
      return true;
    }
    if (i == buf_.size()) {
      if (t - buf_.back().t_s > max_gap_s) return false;
      roll = buf_.back().roll_rad, pitch = buf_.back().pitch_rad;
      return true;
    }
    const AttitudeSample &a = buf_[i - 1], &b = buf_[i];
    if (b.t_s - a.t_s > 2 * max_gap_s) return false;
    const double u = (t - a.t_s) / (b.t_s - a.t_s);
    roll = (1 - u) * a.roll_rad + u * b.roll_rad;
    pitch = (1 - u) * a.pitch_rad + u * b.pitch_rad;
    return true;
  }
  /// The source's attitude for time t without inventing any: interpolated when samples bracket
  /// t, else the newest sample at or before t (its own time returned in t_used). False if none
  /// lies within max_gap_s.
  bool for_time(double t, double max_gap_s, AttitudeSample& out) const noexcept {
    if (buf_.empty()) return false;
    if (buf_.back().t_s > t) {
      double r, p;
      if (!at(t, max_gap_s, r, p)) return false;
      out = AttitudeSample{t, r, p};
      return true;
    }
    out = buf_.back();
    return t - out.t_s <= max_gap_s;
  }
};

}  // namespace egoflow
