#pragma once
// The gyro's z bias, a one-state Kalman filter, and the yaw fusion's options. The paper takes the
// yaw from the field alone; here the gyro carries the yaw and the field's rotation ε — the yaw the
// bias-corrected gyro missed over the interval — measures the bias: ε = (b̂ − b)·Δt + noise.
// While the vehicle is still, the gyro's own mean measures it directly.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace egoflow {

struct YawFusionOptions {
  bool estimate_bias = true;
  double initial_bias_sigma_rps = 0.01;
  double bias_walk_rps_per_sqrt_s = 2e-4;  ///< random walk of the z bias
  /// Prior σ of the vision yaw's scale error (0: not modelled, all of ε teaches the bias), and
  /// its random walk (it depends on the motion: rate, height, image size; issue 27).
  double vision_scale_sigma = 0.02;
  double vision_scale_walk_per_sqrt_s = 1e-3;
  /// A missed yaw further from the filter's expectation than this many σ of the innovation
  /// teaches only as much as one this far would (Huber): one transient frame at the start, where
  /// the turn-on σ makes the gain large, would otherwise set the bias, and in a steady turn (s and
  /// b not told apart) it stays there (issue 27: a spin's first interval put 0.14 °/s into b). A
  /// clamp, not a gate: where the vision's σ is understated (rounded vectors) a gate kept every
  /// frame out and the bias was never learnt. 0: no clamp.
  double innovation_clamp_sigma = 4.0;
  double min_inlier_ratio = 0.15;  ///< vision yaw used only from fits at least this good
  /// Optional floor on the per-frame σ of the vision yaw increment (0: none). The variance comes
  /// from the residuals themselves, clustered by image tile (encoder vectors err together), see
  /// robust/clustered_covariance.hpp.
  double vision_sigma_floor_rad = 0.0;
  /// Tile of the clustered variance (8×8 macroblocks): an object moving through the view or the
  /// encoder's search spreading from a block to its neighbours errs together over ~100 px.
  double cluster_tile_px = 128;
};

/// The bias's variance and the vision yaw's scale error; the bias itself belongs to the caller
/// (one 3-vector with the attitude filter's x/y).
///
/// The vision's yaw has errors of its own: the fields of simulated spins read 0.1–1.4 % slow
/// (issue 27: a sub-pixel bias of the encoder or matcher that a rotation's field sweeps through
/// from the centre out). Taken for gyro bias, such a scale error s turns a steady 30 °/s turn
/// into 0.3 °/s of learnt bias and degrees of heading. So the missed yaw is modelled as
///     ε/Δt = −(b − b̂) + s·Δψ_gyro/Δt + noise,
/// a two-state Kalman filter [b, s]: s is told from b wherever the yaw rate varies, and with a
/// known calibration (a small prior σ on b) a steady turn's disagreement goes to s, not to b.
class YawBiasFilter {
 public:
  explicit YawBiasFilter(const YawFusionOptions& opt = {}) noexcept : opt_(opt) {}

  /// At the first frame; bias_known: a stationary start measured it (its σ a tenth of the turn-on σ).
  void start(bool bias_known) noexcept {
    start_with_sigma(bias_known ? 0.1 * opt_.initial_bias_sigma_rps : opt_.initial_bias_sigma_rps);
  }
  /// At the first frame, the bias known to sigma_rps (a gyro calibration, GyroCalibration).
  void start_with_sigma(double sigma_rps) noexcept {
    P_.setZero();
    P_(0, 0) = sigma_rps * sigma_rps;
    P_(1, 1) = opt_.vision_scale_sigma * opt_.vision_scale_sigma;
    scale_ = 0;
  }

  /// The vision's missed yaw eps_rad over dt. theta_var: its variance; gyro_increment_var: the
  /// gyro's white noise integrated over dt; gyro_dyaw_rad: the gyro's yaw increment (the scale
  /// error's regressor). A tilt error δ makes a translation at v over height h look like a
  /// rotation of about (v/h)·δ: the vision yaw says less about the bias while the tilt is
  /// uncertain (tilt_var; early in a flight, before the attitude filter has separated tilt from
  /// the source's offset).
  void observe_missed_yaw(double& bias_z, double eps_rad, double dt, double theta_var, double gyro_increment_var,
                          double speed_over_height, double tilt_var, double gyro_dyaw_rad = 0) noexcept {
    predict(dt);
    const double r_meas = (theta_var + gyro_increment_var) / (dt * dt) + speed_over_height * speed_over_height * tilt_var;
    const Eigen::Vector2d H(-1.0, gyro_dyaw_rad / dt);  // rate units
    const double nu = eps_rad / dt - scale_ * H.y();
    double nu_used = nu;
    if (opt_.innovation_clamp_sigma > 0) {
      const double limit = opt_.innovation_clamp_sigma * std::sqrt(H.dot(P_ * H) + r_meas);
      if (std::abs(nu) > limit) nu_used = std::copysign(limit, nu);
    }
    update(bias_z, H, nu_used, r_meas);
  }

  /// The gyro's mean z rate over dt while the vehicle is still (variance rate_var): the bias itself.
  void observe_still_rate(double& bias_z, double mean_rate_rps, double rate_var, double dt) noexcept {
    predict(dt);
    update(bias_z, Eigen::Vector2d(1.0, 0.0), mean_rate_rps - bias_z, rate_var);
  }

  /// The vision's missed yaw as the filter expects it from the scale error alone (to be taken
  /// from ε before it is fused).
  double expected_missed_yaw(double gyro_dyaw_rad) const noexcept { return scale_ * gyro_dyaw_rad; }
  double variance() const noexcept { return P_(0, 0); }
  double scale() const noexcept { return scale_; }

 private:
  void predict(double dt) noexcept {
    P_(0, 0) += opt_.bias_walk_rps_per_sqrt_s * opt_.bias_walk_rps_per_sqrt_s * dt;
    if (opt_.vision_scale_sigma > 0) P_(1, 1) += opt_.vision_scale_walk_per_sqrt_s * opt_.vision_scale_walk_per_sqrt_s * dt;
  }
  void update(double& bias_z, const Eigen::Vector2d& H, double nu, double r) noexcept {
    const Eigen::Vector2d PH = P_ * H;
    const double S = H.dot(PH) + r;
    if (!(S > 0)) return;
    const Eigen::Vector2d K = PH / S;
    bias_z += K.x() * nu;
    scale_ += K.y() * nu;
    P_ -= K * PH.transpose();
    P_ = 0.5 * (P_ + P_.transpose()).eval();
  }
  YawFusionOptions opt_;
  Eigen::Matrix2d P_ = Eigen::Matrix2d::Identity() * 1e-4;
  double scale_ = 0;
};

}  // namespace egoflow
