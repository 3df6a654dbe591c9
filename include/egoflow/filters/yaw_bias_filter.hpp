#pragma once
// The gyro's z bias, a one-state Kalman filter, and the yaw fusion's options. The paper takes the
// yaw from the field alone; here the gyro carries the yaw and the field's rotation ε — the yaw the
// bias-corrected gyro missed over the interval — measures the bias: ε = (b̂ − b)·Δt + noise.
// While the vehicle is still, the gyro's own mean measures it directly.
#include <algorithm>
#include <cmath>

namespace egoflow {

struct YawFusionOptions {
  bool estimate_bias = true;
  double initial_bias_sigma_rps = 0.01;
  double bias_walk_rps_per_sqrt_s = 2e-4;  ///< random walk of the z bias
  double min_inlier_ratio = 0.15;          ///< vision yaw used only from fits at least this good
  /// Optional floor on the per-frame σ of the vision yaw increment (0: none). The variance comes
  /// from the residuals themselves, clustered by image tile (encoder vectors err together), see
  /// robust/clustered_covariance.hpp.
  double vision_sigma_floor_rad = 0.0;
  /// Tile of the clustered variance (8×8 macroblocks): an object moving through the view or the
  /// encoder's search spreading from a block to its neighbours errs together over ~100 px.
  double cluster_tile_px = 128;
};

/// The bias's variance; the bias itself belongs to the caller (one 3-vector with the attitude
/// filter's x/y).
class YawBiasFilter {
 public:
  explicit YawBiasFilter(const YawFusionOptions& opt = {}) noexcept : opt_(opt) {}

  /// At the first frame; bias_known: a stationary start measured it (its σ a tenth of the turn-on σ).
  void start(bool bias_known) noexcept {
    P_ = opt_.initial_bias_sigma_rps * opt_.initial_bias_sigma_rps;
    if (bias_known) P_ *= 0.01;
  }

  /// The vision's missed yaw eps_rad over dt. theta_var: its variance; gyro_increment_var: the
  /// gyro's white noise integrated over dt. A tilt error δ makes a translation at v over height h
  /// look like a rotation of about (v/h)·δ: the vision yaw says less about the bias while the tilt
  /// is uncertain (tilt_var; early in a flight, before the attitude filter has separated tilt from
  /// the source's offset).
  void observe_missed_yaw(double& bias_z, double eps_rad, double dt, double theta_var, double gyro_increment_var,
                          double speed_over_height, double tilt_var) noexcept {
    P_ += opt_.bias_walk_rps_per_sqrt_s * opt_.bias_walk_rps_per_sqrt_s * dt;
    const double r_meas = (theta_var + gyro_increment_var) / (dt * dt) + speed_over_height * speed_over_height * tilt_var;
    const double K = P_ / (P_ + r_meas);
    bias_z -= K * eps_rad / dt;
    P_ *= (1 - K);
  }

  /// The gyro's mean z rate over dt while the vehicle is still (variance rate_var): the bias itself.
  void observe_still_rate(double& bias_z, double mean_rate_rps, double rate_var, double dt) noexcept {
    P_ += opt_.bias_walk_rps_per_sqrt_s * opt_.bias_walk_rps_per_sqrt_s * dt;
    const double K = P_ / (P_ + rate_var);
    bias_z += K * (mean_rate_rps - bias_z);
    P_ *= (1 - K);
  }

  double variance() const noexcept { return P_; }

 private:
  YawFusionOptions opt_;
  double P_ = 1e-4;
};

}  // namespace egoflow
