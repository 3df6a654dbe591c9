#pragma once
// Height above ground from a downward range sensor (sonar, lidar): the sensor's limits, a
// constant-velocity Kalman filter on (h, ḣ), and the field's scale change as a ḣ measurement.
// The paper's Eq. 7 scales the image translation by this height.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>

#include "egoflow/core/sensors/samples.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow {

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

}  // namespace egoflow
