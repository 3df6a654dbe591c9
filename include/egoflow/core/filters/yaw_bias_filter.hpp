#pragma once
// The gyro's z bias, the vision yaw's own systematic errors, the heading's σ, and the yaw fusion's
// options. The paper takes the yaw from the field alone; here the gyro carries the yaw and the
// field's rotation ε — the yaw the bias-corrected gyro missed over the interval — measures the
// bias: ε = (b̂ − b)·Δt + noise. While the vehicle is still, the gyro's own mean measures it directly.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace egoflow {

struct YawFusionOptions {
  bool estimate_bias = true;
  double initial_bias_sigma_rps = 0.01;
  /// Random walk of the z bias. The L3GD20H's datasheet (DocID025191 Rev 2, table 4) gives no bias
  /// instability; what moves its bias in flight is temperature: a zero-rate level change of
  /// ±0.04 °/s per °C. A board warming by 2 °C a minute (self-heating, prop wash) moves it
  /// 1.3·10⁻³ °/s per s, 0.027 °/s over 20 s: a walk of 0.006 °/s/√s (1·10⁻⁴ rad/s/√s) reaches that
  /// in 20 s. The filter may follow no faster than that (issue 27: a faster walk let the vision's
  /// systematic errors through as bias).
  double bias_walk_rps_per_sqrt_s = 1e-4;
  /// Prior σ of the vision yaw's scale error (0: not modelled, all of ε teaches the bias), and
  /// its random walk (it depends on the motion: rate, height, image size; issue 27).
  double vision_scale_sigma = 0.02;
  double vision_scale_walk_per_sqrt_s = 1e-3;
  /// Prior σ of the vision yaw's motion-coupled error: the field reads a rotation
  /// ω·(1 + s + kₓ·vₓ/h + k_y·v_y/h), k in seconds (issue 27: a real 320×240 flight's fields read
  /// k ≈ (+0.03, −0.15) s; a rolling shutter, a sloping ground or a displacement-dependent matcher
  /// error give it). 0: not modelled. And its random walk.
  double vision_coupling_sigma_s = 0.1;
  double vision_coupling_walk_s_per_sqrt_s = 1e-3;
  /// A missed yaw further from the filter's expectation than this many σ of the innovation
  /// teaches only as much as one this far would (Huber): one transient frame at the start, where
  /// the turn-on σ makes the gain large, would otherwise set the bias, and in a steady turn (s and
  /// b not told apart) it stays there (issue 27: a spin's first interval put 0.14 °/s into b). A
  /// clamp, not a gate: where the vision's σ is understated (rounded vectors) a gate kept every
  /// frame out and the bias was never learnt. 0: no clamp.
  double innovation_clamp_sigma = 4.0;
  /// Correct the heading by what the bias learnt later says of the yaw integrated meanwhile (the
  /// heading's error is correlated with the bias's: a Kalman filter's own correction); false: the
  /// heading is the plain integral of the fused increments (its σ then grows further).
  bool correct_heading = true;
  double min_inlier_ratio = 0.15;  ///< vision yaw used only from fits at least this good
  /// Optional floor on the per-frame σ of the vision yaw increment (0: none). The variance comes
  /// from the residuals themselves, clustered by image tile (encoder vectors err together), see
  /// robust/clustered_covariance.hpp.
  double vision_sigma_floor_rad = 0.0;
  /// Tile of the clustered variance (8×8 macroblocks): an object moving through the view or the
  /// encoder's search spreading from a block to its neighbours errs together over ~100 px.
  double cluster_tile_px = 128;
};

/// One interval's vision yaw and what it is regressed on.
struct MissedYaw {
  double eps_rad = 0;             ///< the field's rotation: the yaw the bias-corrected gyro missed
  double dt_s = 0;                ///< the interval
  double theta_var = 0;           ///< ε's variance
  double gyro_increment_var = 0;  ///< the gyro's white noise integrated over dt
  double gyro_dyaw_rad = 0;       ///< the gyro's yaw increment (the regressor of the scale errors)
  /// v/h in the interval's heading frame, 1/s (the motion-coupled error's regressor with Δψ).
  Eigen::Vector2d velocity_over_height_hz = Eigen::Vector2d::Zero();
  /// The attitude's tilt variance: a tilt error δ makes a translation at v over height h look like
  /// a rotation of about (v/h)·δ, so the vision yaw says less while the tilt is uncertain (early
  /// in a flight, before the attitude filter has separated tilt from the source's offset).
  double tilt_var = 0;
};

/// A Kalman filter over the heading's error and x = [b, s, kₓ, k_y]: the z bias, and the vision
/// yaw's scale and motion-coupled errors. The bias itself belongs to the caller (one 3-vector with
/// the attitude filter's x/y).
///
/// The vision's yaw has errors of its own: the fields of simulated spins read 0.1–1.4 % slow
/// (issue 27: a sub-pixel bias of the encoder or matcher that a rotation's field sweeps through
/// from the centre out), and a real flight's read ω·v/h-proportional errors. Taken for gyro bias,
/// such errors turn a steady turn into tenths of a degree per second of learnt bias and degrees
/// of heading. So the missed yaw is modelled as
///     ε/Δt = −(b − b̂) + (s + k·v/h)·Δψ_gyro/Δt + noise:
/// the errors are told from b wherever the yaw rate and ω·v/h vary, and with a known calibration
/// (a small prior σ on b) a steady turn's disagreement goes to them, not to b.
///
/// The heading's error ψ̃ is not measured (the field gives increments only): it grows by the
/// fused increment's error, (1 − w)·(b − b̂)·Δt + w·(s̃ + k̃·v/h)·Δψ plus both white noises, so
/// its σ carries the bias's uncertainty coherently over time (heading_sigma()).
///
/// Per interval: predict(), then at most one observe_*(), then propagate_heading().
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
    P_(kB, kB) = sigma_rps * sigma_rps;
    P_(kS, kS) = opt_.vision_scale_sigma * opt_.vision_scale_sigma;
    P_(kKx, kKx) = P_(kKy, kKy) = opt_.vision_coupling_sigma_s * opt_.vision_coupling_sigma_s;
    x_.setZero();
    heading_error_ = 0;
  }

  /// The random walks over dt (once per interval, before any observation).
  void predict(double dt) noexcept {
    if (!(dt > 0)) return;
    P_(kB, kB) += opt_.bias_walk_rps_per_sqrt_s * opt_.bias_walk_rps_per_sqrt_s * dt;
    if (opt_.vision_scale_sigma > 0) P_(kS, kS) += opt_.vision_scale_walk_per_sqrt_s * opt_.vision_scale_walk_per_sqrt_s * dt;
    if (opt_.vision_coupling_sigma_s > 0) {
      const double q = opt_.vision_coupling_walk_s_per_sqrt_s * opt_.vision_coupling_walk_s_per_sqrt_s * dt;
      P_(kKx, kKx) += q, P_(kKy, kKy) += q;
    }
  }

  /// The vision's missed yaw (see MissedYaw). bias_z: the caller's z bias, corrected in place.
  void observe_missed_yaw(double& bias_z, const MissedYaw& m) noexcept {
    const double dt = m.dt_s;
    if (!(dt > 0)) return;
    const double vh2 = m.velocity_over_height_hz.squaredNorm();
    const double r_meas = (m.theta_var + m.gyro_increment_var) / (dt * dt) + vh2 * m.tilt_var;
    const Vec H = regressor(m.gyro_dyaw_rad / dt, m.velocity_over_height_hz, -1.0);  // rate units
    const double nu = m.eps_rad / dt - expected_missed_yaw(m.gyro_dyaw_rad, m.velocity_over_height_hz) / dt;
    double nu_used = nu;
    if (opt_.innovation_clamp_sigma > 0) {
      const double limit = opt_.innovation_clamp_sigma * std::sqrt(H.dot(P_ * H) + r_meas);
      if (std::abs(nu) > limit) nu_used = std::copysign(limit, nu);
    }
    update(bias_z, H, nu_used, r_meas);
  }

  /// The gyro's mean z rate over dt while the vehicle is still (variance rate_var): the bias itself.
  void observe_still_rate(double& bias_z, double mean_rate_rps, double rate_var) noexcept {
    Vec H = Vec::Zero();
    H(kB) = 1.0;
    update(bias_z, H, mean_rate_rps - bias_z, rate_var);
  }

  /// The heading's error over one interval whose fused increment took the share w of the vision
  /// (w = 0: the gyro's alone; w = 1: the vision's alone), the others as in MissedYaw.
  void propagate_heading(double w, double dt, double gyro_increment_var, double theta_var, double gyro_dyaw_rad,
                         const Eigen::Vector2d& velocity_over_height_hz) noexcept {
    w = std::clamp(w, 0.0, 1.0);
    Vec F = w * regressor(gyro_dyaw_rad, velocity_over_height_hz, 0.0);
    F(kB) = (1 - w) * dt;
    F(kPsi) = 1.0;
    // P ← Φ P Φᵀ + Q with Φ the identity but for the heading's row F.
    const Vec PF = P_ * F;
    const double psi_var = F.dot(PF);
    P_.row(kPsi) = PF.transpose();
    P_.col(kPsi) = PF;
    P_(kPsi, kPsi) = psi_var + (1 - w) * (1 - w) * gyro_increment_var + w * w * theta_var;
  }
  /// An interval with neither gyro nor vision: the heading held, its error by up to rate_rps·dt.
  void propagate_heading_unobserved(double dt, double rate_rps) noexcept { P_(kPsi, kPsi) += rate_rps * rate_rps * dt * dt; }

  /// The vision's missed yaw as the filter expects it from its own errors alone (to be taken
  /// from ε before it is fused).
  double expected_missed_yaw(double gyro_dyaw_rad, const Eigen::Vector2d& velocity_over_height_hz) const noexcept {
    return gyro_dyaw_rad * (x_(kS) + x_(kKx) * velocity_over_height_hz.x() + x_(kKy) * velocity_over_height_hz.y());
  }
  /// The variance of that expectation: what is not yet known of the vision's own errors, for
  /// this increment (part of the vision increment's error, alongside its white noise).
  double expected_missed_yaw_variance(double gyro_dyaw_rad, const Eigen::Vector2d& velocity_over_height_hz) const noexcept {
    const Vec H = regressor(gyro_dyaw_rad, velocity_over_height_hz, 0.0);
    return H.dot(P_ * H);
  }
  double variance() const noexcept { return P_(kB, kB); }  ///< of the z bias
  double scale() const noexcept { return x_(kS); }
  double heading_sigma() const noexcept { return std::sqrt(std::max(0.0, P_(kPsi, kPsi))); }
  /// What the observations since the last call say the heading is off by (estimate − truth, rad):
  /// the caller subtracts it from its heading. Zero unless YawFusionOptions::correct_heading.
  double take_heading_error() noexcept {
    const double e = heading_error_;
    heading_error_ = 0;
    return e;
  }

 private:
  enum : int { kPsi = 0, kB = 1, kS = 2, kKx = 3, kKy = 4, kN = 5 };
  using Vec = Eigen::Matrix<double, kN, 1>;
  // [0, b_coef, ω, ω·vₓ/h, ω·v_y/h] with the rate (or increment) ω.
  static Vec regressor(double w, const Eigen::Vector2d& vh, double b_coef) noexcept {
    Vec H;
    H << 0.0, b_coef, w, w * vh.x(), w * vh.y();
    return H;
  }
  // The heading's error is corrected by what a measurement says of it (opt_.correct_heading,
  // through its cross-covariance with the bias: a bias learnt late also tells how far the heading
  // has run off meanwhile), or not at all: its gain zero, and the Joseph form keeps P consistent
  // with that (a Schmidt–Kalman update).
  void update(double& bias_z, const Vec& H, double nu, double r) noexcept {
    const Vec PH = P_ * H;
    const double S = H.dot(PH) + r;
    if (!(S > 0)) return;
    Vec K = PH / S;
    if (!opt_.correct_heading) K(kPsi) = 0;
    bias_z += K(kB) * nu;
    heading_error_ += K(kPsi) * nu;
    x_ += K * nu;  // x_(kB), x_(kPsi) unused: the bias is the caller's, the heading's error in heading_error_
    const Eigen::Matrix<double, kN, kN> A = Eigen::Matrix<double, kN, kN>::Identity() - K * H.transpose();
    P_ = (A * P_ * A.transpose() + K * (r * K.transpose())).eval();
    P_ = 0.5 * (P_ + P_.transpose()).eval();
  }
  YawFusionOptions opt_;
  Eigen::Matrix<double, kN, kN> P_ = Eigen::Matrix<double, kN, kN>::Identity() * 1e-4;
  Vec x_ = Vec::Zero();
  double heading_error_ = 0;  // estimated heading − true heading, not yet taken
};

}  // namespace egoflow
