#pragma once
// The per-sensor estimators of the pipeline: gyro integration between frame times, range
// filtering and interpolation, attitude interpolation. No allocation after construction (every
// buffer is a fixed-capacity ring). The samples they take are in pipeline/samples.hpp.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "egoflow/pipeline/ring_buffer.hpp"
#include "egoflow/pipeline/rotation.hpp"
#include "egoflow/pipeline/samples.hpp"
#include "egoflow/status.hpp"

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

// ------------------------------------------------------------------------------------ range

struct RangeOptions {
  double min_range_m = 0.30;  ///< readings below are not heights (HRLV-EZ4: 300 mm)
  double max_range_m = 5.00;  ///< readings at/above mean "no echo" (HRLV-EZ4: 5000 mm)
  double no_echo_margin_m = 0.0015;
  double max_age_s = 0.5;  ///< hold the last good height at most this long
  double noise_m = 0.003;  ///< σ of a reading: noise_m + noise_rel · range
  double noise_rel = 0.005;
  double accel_noise_mps2 = 1.0;   ///< process noise of the height filter (vertical acceleration)
  double gate_sigma = 4.0;         ///< innovations beyond this many σ are outliers...
  int reset_after_rejections = 3;  ///< ...unless this many in a row agree (a real step in height)
};

struct HeightEstimate {
  double height_m = 0;
  double vz_mps = 0;  ///< world z (down): climbing is negative
  double sigma_m = 0;
  double age_s = HUGE_VAL;  ///< since the last accepted reading
  Status status = Status::no_range;
};

/// Height above ground from range readings: tilt-corrected (h = r·cos tilt), outliers and
/// out-of-bounds readings rejected, smoothed by a constant-velocity Kalman filter on (h, ḣ) and
/// evaluated at any time by prediction. Readings must arrive in time order.
class HeightFilter {
 public:
  explicit HeightFilter(const RangeOptions& opt = {}) : opt_(opt) {}
  const RangeOptions& options() const noexcept { return opt_; }

  /// Classifies a raw reading against the sensor limits.
  RangeStatus classify(const RangeSample& s) const noexcept {
    if (s.status != RangeStatus::good) return s.status;
    if (!std::isfinite(s.range_m) || !std::isfinite(s.t_s)) return RangeStatus::not_finite;
    if (s.range_m >= opt_.max_range_m - opt_.no_echo_margin_m) return RangeStatus::no_echo;
    if (s.range_m < opt_.min_range_m) return RangeStatus::below_minimum;
    return RangeStatus::good;
  }

  /// Feeds a reading; cos_tilt is the cosine of the optical axis' angle to the vertical at the
  /// reading time. Returns whether the reading was used.
  bool push(const RangeSample& s, double cos_tilt) noexcept {
    last_status_ = classify(s);
    if (last_status_ != RangeStatus::good) {
      ++rejected_;
      return false;
    }
    const double h = s.range_m * std::max(0.1, cos_tilt);
    const double r_sigma = opt_.noise_m + opt_.noise_rel * s.range_m;
    if (!initialised_) {
      reset(s.t_s, h, r_sigma);
      return true;
    }
    predict_to(std::max(s.t_s, t_));  // a reading older than the state is applied at the state's time
    const double S = P_(0, 0) + r_sigma * r_sigma;
    const double innov = h - x_(0);
    if (innov * innov > opt_.gate_sigma * opt_.gate_sigma * S) {
      ++rejected_;
      if (++consecutive_rejections_ >= opt_.reset_after_rejections) {
        reset(s.t_s, h, r_sigma);  // the ground really moved (a step, a box): follow it
        return true;
      }
      return false;
    }
    consecutive_rejections_ = 0;
    const Eigen::Vector2d K = P_.col(0) / S;
    x_ += K * innov;
    P_ -= K * P_.row(0);
    last_good_t_ = s.t_s;
    return true;
  }

  /// A measurement of the vertical rate ḣ (up-positive, m/s) at time t with standard deviation
  /// sigma, e.g. from the field's scale change; ignored before the first range reading.
  void update_rate(double t, double hdot, double sigma) noexcept {
    if (!initialised_ || !std::isfinite(hdot) || !(sigma > 0)) return;
    predict_to(std::max(t, t_));
    const double S = P_(1, 1) + sigma * sigma;
    const double innov = hdot - x_(1);
    if (innov * innov > opt_.gate_sigma * opt_.gate_sigma * S) return;
    const Eigen::Vector2d K = P_.col(1) / S;
    x_ += K * innov;
    P_ -= K * P_.row(1);
  }

  /// Height at time t (prediction from the last update; never changes the state).
  HeightEstimate at(double t) const noexcept {
    HeightEstimate e;
    if (!initialised_) return e;
    const double dt = t - t_;
    const Eigen::Matrix2d F = (Eigen::Matrix2d() << 1, dt, 0, 1).finished();
    const Eigen::Vector2d x = F * x_;
    const Eigen::Matrix2d P = F * P_ * F.transpose() + Q(std::abs(dt));
    e.height_m = x(0);
    e.vz_mps = -x(1);
    e.sigma_m = std::sqrt(std::max(0.0, P(0, 0)));
    e.age_s = t - last_good_t_;
    if (e.age_s > opt_.max_age_s)
      e.status = Status::range_stale;
    else if (!(e.height_m >= opt_.min_range_m * 0.5))
      e.status = Status::range_out_of_bounds;
    else
      e.status = Status::ok;
    return e;
  }

  RangeStatus last_status() const noexcept { return last_status_; }
  std::size_t rejected() const noexcept { return rejected_; }

 private:
  Eigen::Matrix2d Q(double dt) const noexcept {
    const double q = opt_.accel_noise_mps2 * opt_.accel_noise_mps2;
    return q * (Eigen::Matrix2d() << dt * dt * dt / 3, dt * dt / 2, dt * dt / 2, dt).finished();
  }
  void predict_to(double t) noexcept {
    const double dt = t - t_;
    const Eigen::Matrix2d F = (Eigen::Matrix2d() << 1, dt, 0, 1).finished();
    x_ = F * x_;
    P_ = F * P_ * F.transpose() + Q(dt);
    t_ = t;
  }
  void reset(double t, double h, double sigma) noexcept {
    x_ << h, 0;
    P_ << sigma * sigma, 0, 0, 0.25;
    t_ = last_good_t_ = t;
    initialised_ = true;
    consecutive_rejections_ = 0;
  }

  RangeOptions opt_;
  bool initialised_ = false;
  double t_ = 0, last_good_t_ = -HUGE_VAL;
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();  // (h, ḣ), h up-positive height
  Eigen::Matrix2d P_ = Eigen::Matrix2d::Identity();
  int consecutive_rejections_ = 0;
  std::size_t rejected_ = 0;
  RangeStatus last_status_ = RangeStatus::good;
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
