#pragma once
// The ego-motion sensor: motion-vector field + gyro + range (+ attitude) → metric velocity of the
// camera over the ground, yaw rate, and an integrated planar pose (Écorchard et al. 2017, done
// without its small-angle shortcuts).
//
// Per frame pair (previous frame at t₀, current at t₁):
//  1. Rotation: the gyro is integrated over [t₀, t₁] (bias removed) into prev_R_cur. This replaces
//     the paper's Eq. 3–4 (flow of a small rotation subtracted per vector) by the exact 3-D
//     rotation applied to each ray.
//  2. Attitude: the orientation camera→world is propagated with that rotation and corrected towards
//     the attitude source (an autopilot's roll/pitch) by an error-state Kalman filter per tilt axis
//     on (tilt error, gyro bias): the gyro's x/y bias is estimated from how the gyro's tilt drifts
//     from the source's. Without a source the gyro-only attitude from a level start is used and
//     the estimate says so (flag).
//  3. Rectification: both ends of every vector are undistorted to normalised rays, the previous
//     ray rotated into the current camera (prev_R_curᵀ), and both rotated into a level virtual
//     camera (the heading frame). Over flat ground the field is then exactly
//         m_prev = (h₁/h₀)·R(ε)·m_cur + d_xy/h₀                       (m: normalised level coords)
//     with d the camera displacement in the current heading frame and ε the yaw the gyro missed.
//  4. Fit: robust SE(2) (m_cur pre-scaled by the range ratio h₁/h₀) or Sim(2) (the scale is
//     estimated, giving the vertical velocity) — the paper's Eq. 5–6 fit, robustly. The final fit
//     on the inliers adds the ground's tilt in the level frame across the translation
//     (solvers/tilted_ground.hpp: an attitude offset or a slope would otherwise read as yaw), and
//     fits rounded encoder vectors as their intervals (robust/dequantise.hpp).
//  5. Metric: v = d_xy/Δt = t·h₀/(f·Δt) (the paper's Eq. 7 with the exact height at t₀), turned
//     from frame k's heading into the heading at the interval's middle, where the chord lies.
//  6. Yaw: ε measures the gyro's z bias (a one-state Kalman filter), and the fused yaw increment is
//     the gyro's plus the variance-weighted share of ε.
// Frames without a usable field are bridged: yaw from the gyro, velocity held, flagged invalid.
//
// No allocation after construction; noexcept throughout.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "egoflow/detail/scratch.hpp"
#include "egoflow/field/motion_field.hpp"
#include "egoflow/pipeline/camera.hpp"
#include "egoflow/pipeline/rotation.hpp"
#include "egoflow/pipeline/sensors.hpp"
#include "egoflow/robust/dequantise.hpp"
#include "egoflow/robust/encoder_noise.hpp"
#include "egoflow/robust/estimators.hpp"
#include "egoflow/robust/ransac.hpp"
#include "egoflow/solvers/tilted_ground.hpp"

namespace egoflow {

enum class MotionModel : std::uint8_t {
  se2,         ///< yaw + translation; scale from the range ratio
  similarity,  ///< adds the scale: vertical velocity from the field
};

/// Secondary conditions of an estimate (bit flags), next to its Status.
enum EstimateFlags : std::uint16_t {
  flag_gyro_uncompensated = 1u << 0,  ///< no gyro for this interval: rotation not removed
  flag_attitude_from_gyro = 1u << 1,  ///< no attitude source: gyro-integrated tilt from a level start
  flag_frame_gap = 1u << 2,           ///< interval longer than 1.5 nominal frame periods
  flag_fixed_height = 1u << 3,        ///< height from the options, not the range sensor
  flag_bridged = 1u << 4,             ///< no vision this frame: yaw from gyro, velocity held
  flag_range_held = 1u << 5,          ///< last range reading older than 2 range periods (held)
  flag_dequantised = 1u << 6,         ///< rounded vectors fitted as their intervals (DequantiseOptions)
  flag_ground_tilt = 1u << 7,         ///< yaw and translation from the fit with the ground's tilt (TiltedGroundOptions)
  flag_plain_fit = 1u << 8,   ///< the interval/tilt fit was not supported by the data: plain least squares (PlainFitGuardOptions)
  flag_stationary = 1u << 9,  ///< field, gyro and range agree the vehicle is still: velocity held at 0 (StationaryOptions)
};

struct AttitudeOptions {
  /// σ of the attitude source's roll/pitch noise (its constant offset is estimated).
  double noise_rad = 0.002;
  double initial_bias_sigma_rps = 0.01;    ///< typical MEMS gyro turn-on bias
  double bias_walk_rps_per_sqrt_s = 1e-4;  ///< random walk of the x/y bias
  double offset_sigma_rad = 0.01;          ///< prior σ of the source's constant roll/pitch offset
  double offset_walk_rad_per_sqrt_s = 1e-4;
  double max_gap_s = 0.1;  ///< attitude samples further from the frame time are not used
  /// Attitude source frame: camera = body · body_R_camera (identity: the source gives the camera's).
  Eigen::Matrix3d body_R_camera = Eigen::Matrix3d::Identity();
};

struct YawFusionOptions {
  bool estimate_bias = true;
  double initial_bias_sigma_rps = 0.01;
  double bias_walk_rps_per_sqrt_s = 2e-4;  ///< random walk of the z bias
  double min_inlier_ratio = 0.15;          ///< vision yaw used only from fits at least this good
  /// Optional floor on the per-frame σ of the vision yaw increment (0: none). The variance comes
  /// from the residuals themselves, clustered by image tile (encoder vectors err together), see
  /// EgoMotionEstimator::clustered_covariance.
  double vision_sigma_floor_rad = 0.0;
  /// Tile of the clustered variance (8×8 macroblocks): an object moving through the view or the
  /// encoder's search spreading from a block to its neighbours errs together over ~100 px.
  double cluster_tile_px = 128;
};

/// The interval fit of rounded vectors (with its tilt) refines the plain least-squares fit on
/// RANSAC's inliers. It is kept where the data support it (EgoMotionEstimator::
/// interval_fit_supported): where the rectified field moves anywhere by a quarter step or more
/// (0.025 m/s at 1 m with f = 600 px at 30 fps: only a still or near-still vehicle is below), where
/// it spans the rounding steps (enough blocks whose plain-fit
/// prediction is near a step's edge: which of them round up says where the motion lies inside the
/// step, a bias removed alike on every frame and too small to show in one frame's likelihood), or
/// where the rounded values reject the plain fit (more of them off the step the plain fit predicts
/// than the learnt encoder error explains: a uniform 8.83-px field reads 10 in 27 % of the blocks
/// where a plain fit at 8.54 predicts 4.5 %). A still Pi scene does neither: its field sits inside
/// the steps and its 3 % one-step errors are what σ̂ explains. Otherwise the plain fit is used
/// (flag_plain_fit): there the interval fit only follows the encoder's off-step errors (on the Pi
/// encoder model at 320×240: 0.027 m/s against the plain fit's 0.005). Two tests were tried first:
/// a likelihood-ratio test under the learnt mixture read 6–22 per frame on that still scene (χ²(3)
/// has a mean of 3: the Pi's off-step errors are not a normal error rounded); either part alone
/// cost the reference flights (the edge share misses uniform fields: grass_squares 0.22 → 1.20 %;
/// the count test misses spread ones: brick_hover 0.0057 → 0.0123 m/s), and both together still
/// missed grass_squares' decelerations (0.80 %), hence the quarter-step motion.
/// Sub-pixel fields keep their tilt fit: its gain there is a yaw bias removed on every frame alike,
/// and a guard cost aero_flight's h264 replay 0.14 → 0.39 %.
struct PlainFitGuardOptions {
  bool enabled = true;
  double z_reject = 3.09;     ///< one-sided 99.9 %
  double design_effect = 16;  ///< a 4×4-block neighbourhood rounds alike
};

/// Still: the field's translation and rotation are zero within chi2 of their (clustered) covariance
/// for min_frames frames in a row, the gyro's rates are flat and its mean is the bias within its
/// noise, and the height does not change. Then the velocity is held at zero (with the
/// fit's covariance), the vision yaw is not fused, and the gyro's z bias is learnt from the gyro.
struct StationaryOptions {
  bool enabled = true;
  double chi2 = 16.27;  ///< on (t_x, t_y, θ): χ²(3) at 99.9 %
  double max_vz_mps = 0.03;
  int min_frames = 3;  ///< consecutive still frames before it counts
};

struct EgoMotionOptions {
  CameraModel<double> camera;
  MotionModel model = MotionModel::se2;
  RansacOptions ransac = default_ransac();
  RangeOptions range;
  AttitudeOptions attitude;
  YawFusionOptions yaw;
  Eigen::Matrix3d camera_R_gyro = Eigen::Matrix3d::Identity();  ///< gyro axes → camera axes
  double gyro_time_offset_s = 0.0;                              ///< camera clock = gyro clock + offset
  double max_gyro_gap_s = 0.05;                                 ///< larger holes in the gyro stream make it stale
  double fixed_height_m = 0.0;                                  ///< > 0: use this height instead of the range sensor
  bool vision_height_rate = true;                               ///< feed the field's scale change to the height filter as ḣ
  /// Initial gyro bias from the samples before the first frame if the gyro looks stationary.
  bool initial_bias_from_stationary = true;
  double stationary_max_rate_rps = 0.02;
  double stationary_window_s = 1.0;
  double quality_sigma_mps = 0.05;  ///< velocity σ at which quality falls to 1/e of its inlier part
  /// Rounded encoder vectors (the raspivid layout, InlineVectorFieldView: the Pi's 2 px) are fitted
  /// as the intervals they stand for (robust/dequantise.hpp); sub-pixel fields are not touched.
  DequantiseOptions dequantise;
  /// The fit's last stage also estimates the ground's residual tilt in the level frame (attitude
  /// error, slope), which a plain similarity would partly take for yaw (solvers/tilted_ground.hpp).
  TiltedGroundOptions ground_tilt;
  /// σ and outlier share of the encoder's vectors, learnt per flight (robust/encoder_noise.hpp);
  /// dequantise.noise_sigma_px is the initial σ.
  EncoderNoiseOptions encoder_noise;
  PlainFitGuardOptions plain_fit_guard;
  StationaryOptions stationary;
  std::size_t max_vectors = 16384;
  std::size_t gyro_capacity = 4096;
  std::size_t attitude_capacity = 512;

  static RansacOptions default_ransac() noexcept {
    RansacOptions r;
    // 2-px encoder vectors carry up to ±1 px of rounding; the threshold must admit it so that
    // the rounding is not turned into a bias by an asymmetric inlier selection.
    r.max_error_px = 3.0;
    r.confidence = 0.999;
    return r;
  }
};

struct EgoMotionEstimate {
  double t_s = 0;   ///< time of the current (later) frame
  double dt_s = 0;  ///< interval to the previous frame
  Status status = Status::first_frame;
  bool valid = false;
  std::uint16_t flags = 0;
  /// Mean velocity over the interval (t_s − dt_s, t_s) — the chord over dt — expressed in the
  /// heading at the interval's middle (yaw_{k−1} + Δψ/2, Δψ the fused yaw increment), on the camera's
  /// level axes (x image right, y image down at zero attitude). Stamped at t_s, it belongs to the
  /// interval, not to the instant t_s.
  Eigen::Vector2d velocity_mps = Eigen::Vector2d::Zero();
  double vz_mps = 0;        ///< world z (down): climbing is negative
  double yaw_rate_rps = 0;  ///< fused
  double vision_yaw_rate_rps = 0;
  double gyro_yaw_rate_rps = 0;
  /// The gyro's rotation over the interval (bias-corrected, camera axes, rotation vector in rad);
  /// zero with flag_gyro_uncompensated. MAVLink's integrated_x/y/zgyro come from it.
  Eigen::Vector3d gyro_delta_rad = Eigen::Vector3d::Zero();
  Eigen::Matrix2d velocity_cov = Eigen::Matrix2d::Zero();
  double height_m = 0;
  std::uint8_t quality = 0;  ///< 0 (unusable) … 255; see EgoMotionEstimator::quality()
  std::size_t vectors = 0;   ///< usable vectors in the fit
  std::size_t inliers = 0;
  double residual_rms_px = 0;
  double x_m = 0, y_m = 0, yaw_rad = 0;  ///< integrated planar pose (start at 0)
  double roll_rad = 0, pitch_rad = 0;    ///< attitude used for rectification
  Eigen::Vector3d gyro_bias_rps = Eigen::Vector3d::Zero();
  /// The ground's normal in the level frame as the field sees it: (Δpitch, −Δroll) for an attitude
  /// estimate off by (Δroll, Δpitch), or the slope; only its component across the translation is
  /// fitted (zero unless flag_ground_tilt).
  Eigen::Vector2d ground_tilt_rad = Eigen::Vector2d::Zero();
  double encoder_sigma_px = 0;  ///< the encoder's vector error as learnt so far (EncoderNoiseEstimator)
  double outlier_share = 0;     ///< its broad component's share among RANSAC's inliers
};

namespace detail {
// Everything an EgoMotionEstimator learns during a flight (no buffers): reset() assigns a fresh one.
struct EgoMotionState {
  using Matrix6 = Eigen::Matrix<double, 6, 6>;
  using Vector6 = Eigen::Matrix<double, 6, 1>;
  bool have_prev_ = false;
  double t_prev_ = 0;
  std::uint64_t frame_index_ = 0;
  Eigen::Matrix3d R_wc_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d bias_ = Eigen::Vector3d::Zero();
  double P_bz_ = 1e-4;
  Matrix6 P_att_ = Matrix6::Identity();
  Eigen::Vector2d offset_ = Eigen::Vector2d::Zero();
  double gyro_var_ = 0, gyro_dt_ = 0.005;
  std::size_t noise_n_ = 0;
  Eigen::Vector2d last_velocity_ = Eigen::Vector2d::Zero();
  double x_ = 0, y_ = 0, yaw_ = 0;
  int still_frames_ = 0;  // consecutive frames the field looked still
};
}  // namespace detail

template <class S>
class EgoMotionEstimator : private detail::EgoMotionState {
 public:
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  using Vec3 = Eigen::Matrix<S, 3, 1>;

  explicit EgoMotionEstimator(const EgoMotionOptions& opt)
      : opt_(opt),
        cam_(opt.camera.template cast<S>()),
        gyro_(opt.gyro_capacity),
        height_(opt.range),
        attitude_(opt.attitude_capacity),
        src_x_(opt.max_vectors),
        src_y_(opt.max_vectors),
        dst_x_(opt.max_vectors),
        dst_y_(opt.max_vectors),
        weight_(opt.max_vectors),
        ransac_ws_(opt.max_vectors) {
    if (opt.dequantise.enabled && opt.dequantise.quantum_px > 0) {
      // One interval table per σ of the noise estimator's grid: σ̂ picks one per frame, no
      // allocation after this. Without estimation, the one σ given.
      const EncoderNoiseEstimator grid = rounded_noise();
      const int tables = opt.encoder_noise.estimate ? EncoderNoiseEstimator::kGrid : 1;
      for (int j = 0; j < tables; ++j)
        tn_grid_.emplace_back(opt.dequantise.quantum_px, tables > 1 ? grid.grid(j) : opt.dequantise.noise_sigma_px);
      jac_.resize(4 * opt.max_vectors);
      interval_fit_ = IntervalFit<S>(opt.max_vectors);
    }
    tile_px_ = std::max(8.0, opt.yaw.cluster_tile_px);
    inv_tile_px_ = 1.0 / tile_px_;
    tiles_x_ = std::max(1, int(std::ceil(std::max(1, opt.camera.width_px) / tile_px_)));
    tiles_y_ = std::max(1, int(std::ceil(std::max(1, opt.camera.height_px) / tile_px_)));
    cluster_sums_.resize(4 * std::size_t(tiles_x_) * std::size_t(tiles_y_));
    round_sums_.resize(6 * std::size_t(tiles_x_) * std::size_t(tiles_y_));
  }

  const EgoMotionOptions& options() const noexcept { return opt_; }

  // ------------------------------------------------------------------ sensor input (any order
  // between sensors, time order within one)
  bool add_gyro(const GyroSample& s) noexcept {
    GyroSample c;
    c.t_s = s.t_s + opt_.gyro_time_offset_s;
    c.rate_rps = opt_.camera_R_gyro * s.rate_rps;
    const bool prev = !gyro_.empty();
    const GyroSample last = prev ? gyro_[gyro_.size() - 1] : c;
    if (!gyro_.push(c)) return false;
    if (prev) {
      // White-noise level of the gyro from sample-to-sample differences (the signal barely changes
      // at the gyro rate): var(Δω) = 2σ². A slow running mean of the smaller half is robust to turns.
      const double d = c.rate_rps.z() - last.rate_rps.z();
      const double dt = c.t_s - last.t_s;
      const double v = 0.5 * d * d;
      if (noise_n_ < 200) ++noise_n_;
      const double a = 1.0 / double(noise_n_);
      if (noise_n_ < 20 || v < 9.0 * gyro_var_) gyro_var_ += a * (v - gyro_var_);
      gyro_dt_ += a * (dt - gyro_dt_);
    }
    return true;
  }

  /// The reading is tilt-corrected with the attitude at its own time: the estimate of the last
  /// frame (or, before the first frame, the attitude source's newest sample) carried to the
  /// reading's time with the gyro.
  bool add_range(const RangeSample& s) noexcept {
    if (opt_.fixed_height_m > 0) return false;
    Eigen::Matrix3d R = R_wc_;
    double t_R = t_prev_;
    bool known = have_prev_;
    AttitudeSample as;
    if (!have_prev_ && attitude_.for_time(s.t_s, opt_.attitude.max_gap_s, as)) {
      R = rotation_from_rpy(as.roll_rad, as.pitch_rad, 0.0) * opt_.attitude.body_R_camera;
      t_R = as.t_s;
      known = true;
    }
    if (known && std::abs(s.t_s - t_R) > 1e-6) {
      Eigen::Quaterniond q;
      const double a = std::min(s.t_s, t_R), b = std::max(s.t_s, t_R);
      if (gyro_.integrate(a, b, bias_, opt_.max_gyro_gap_s, q) == Status::ok)
        R = s.t_s > t_R ? Eigen::Matrix3d(R * q.toRotationMatrix()) : Eigen::Matrix3d(R * q.toRotationMatrix().transpose());
    }
    return height_.push(s, R(2, 2));
  }

  bool add_attitude(const AttitudeSample& s) noexcept { return attitude_.push(s); }

  // ------------------------------------------------------------------ frames

  /// One frame with its motion-vector field (relative to the previous frame). Field: size(),
  /// operator[](i) → MotionVector<T>, time_s(). A raspivid-layout field with the Pi's I-frame
  /// signature (all vectors and SADs zero) is bridged as Status::intra_frame.
  template <class Field>
  EgoMotionEstimate update(const Field& field) noexcept {
    if constexpr (is_rounded_field<Field>::value) {
      // The Pi's I-frames come as an all-zero buffer: bridged, never a measured standstill.
      if (field.intra_signature()) return step<Field>(field.time_s(), nullptr, Status::intra_frame);
    }
    return step(field.time_s(), &field, Status::ok);
  }

  /// A frame without a usable field (intra frame, lost vectors): bridged with the gyro.
  EgoMotionEstimate update_without_field(double t_s, Status reason = Status::no_consensus) noexcept {
    return step<MotionFieldView<S>>(t_s, nullptr, reason);
  }

  /// Forget everything but the options: state, pose, filters and buffered sensor samples.
  void reset() noexcept {
    static_cast<detail::EgoMotionState&>(*this) = detail::EgoMotionState{};
    gyro_.clear();
    attitude_.clear();
    height_ = HeightFilter(opt_.range);
    noise_rounded_ = rounded_noise();
    noise_subpel_ = subpel_noise();
  }

  /// Quality 0–255: 255 · min(1, 2·inlier ratio) · exp(−σ_v / quality_sigma_mps), with σ_v the
  /// square root of the trace of the velocity covariance; 0 for an invalid estimate. A fit where
  /// half the vectors agree and the velocity is known to a few mm/s scores near 255.
  static std::uint8_t quality(bool valid, double inlier_ratio, double sigma_v, double sigma_ref) noexcept {
    if (!valid) return 0;
    const double q = 255.0 * std::min(1.0, 2.0 * inlier_ratio) * std::exp(-sigma_v / sigma_ref);
    return static_cast<std::uint8_t>(std::clamp(std::lround(q), 1l, 255l));
  }

  /// The inlier flags of the last fit, one per entry of the field passed to update().
  const std::vector<std::uint8_t>& last_inliers() const noexcept { return field_inlier_; }

 private:
  template <class Field>
  EgoMotionEstimate step(double t, const Field* field, Status no_field_reason) noexcept {
    EgoMotionEstimate e;
    e.t_s = t;
    if (!std::isfinite(t)) {
      e.status = Status::bad_time;
      return e;
    }
    if (!have_prev_) {
      initialise(t);
      e.status = Status::first_frame;
      fill_pose(e);
      return e;
    }
    const double dt = t - t_prev_;
    if (!(dt > 0)) {
      e.status = Status::bad_time;
      fill_pose(e);
      return e;
    }
    e.dt_s = dt;
    if (opt_.camera.fps > 0 && dt > 1.5 / opt_.camera.fps) e.flags |= flag_frame_gap;

    // 1. rotation over the interval
    Eigen::Quaterniond prev_q_cur = Eigen::Quaterniond::Identity();
    const Status gs = gyro_.integrate(t_prev_, t, bias_, opt_.max_gyro_gap_s, prev_q_cur);
    const bool gyro_ok = gs == Status::ok;
    if (!gyro_ok) {
      prev_q_cur.setIdentity();
      e.flags |= flag_gyro_uncompensated;
    } else {
      const Eigen::AngleAxisd aa(prev_q_cur);
      e.gyro_delta_rad = aa.angle() * aa.axis();
    }
    // 2. attitude: propagate, then correct towards the source
    const Eigen::Matrix3d R_prev = R_wc_;
    Eigen::Matrix3d R_pred = R_wc_ * prev_q_cur.toRotationMatrix();
    const double yaw_pred = yaw_of(R_pred);
    // Error-state Kalman filter on x = (δθ, δb, δo), 6 states: the tilt error δθ and x/y gyro bias
    // error δb in the camera frame (R_true = R̂·exp(δθ), b_true = b̂ + δb), and the attitude
    // source's constant roll/pitch offset o. Over the interval δθ' = qᵀ·δθ − δb·Δt (q the gyro
    // increment): a tilt error is fixed in the world and turns in the body frame as the vehicle
    // yaws, while the source's roll/pitch offset is fixed in the heading frame (≈ the body's), so
    // err = log(R̂ᵀ·R_source) ≈ δθ + o. Without the offset state a yawing vehicle would take the
    // offset for a gyro bias of ω_z × o (0.005 rad/s for 0.5° at 0.6 rad/s).
    const double qg = gyro_var_ * std::max(gyro_dt_, 1e-4);  // gyro noise density², rad²/s
    const double qb = opt_.attitude.bias_walk_rps_per_sqrt_s * opt_.attitude.bias_walk_rps_per_sqrt_s;
    const double qo = opt_.attitude.offset_walk_rad_per_sqrt_s * opt_.attitude.offset_walk_rad_per_sqrt_s;
    {
      Matrix6 F = Matrix6::Identity();
      F.topLeftCorner<2, 2>() = prev_q_cur.toRotationMatrix().transpose().topLeftCorner<2, 2>();
      F.block<2, 2>(0, 2) = -dt * Eigen::Matrix2d::Identity();
      P_att_ = F * P_att_ * F.transpose();
      P_att_.diagonal() += (Vector6() << qg * dt, qg * dt, qb * dt, qb * dt, qo * dt, qo * dt).finished();
    }
    AttitudeSample as;
    if (attitude_.for_time(t, opt_.attitude.max_gap_s, as)) {
      // Compare at the sample's own time: where the newest sample is older than the frame, the
      // estimate is moved back to it with the gyro (holding the sample would lag by up to a
      // sample period, and the filter would read the lag as a bias).
      Eigen::Matrix3d R_at = R_pred;
      if (as.t_s < t - 1e-6 && gyro_ok) {
        Eigen::Quaterniond back;
        const double ta = std::max(as.t_s, t_prev_);
        if (gyro_.integrate(ta, t, bias_, opt_.max_gyro_gap_s, back) == Status::ok)
          R_at = R_pred * back.toRotationMatrix().transpose();
        if (as.t_s < t_prev_ - 1e-6 && gyro_.integrate(as.t_s, t_prev_, bias_, opt_.max_gyro_gap_s, back) == Status::ok)
          R_at = R_at * back.toRotationMatrix().transpose();
      }
      // The source's attitude with the current offset estimate removed.
      const double yaw_at = yaw_of(R_at);
      const Eigen::Matrix3d R_src =
          rotation_from_rpy(as.roll_rad - offset_.x(), as.pitch_rad - offset_.y(), yaw_at) * opt_.attitude.body_R_camera;
      const Eigen::Vector3d err = so3_log(Eigen::Quaterniond(R_at.transpose() * R_src));
      Eigen::Matrix<double, 2, 6> H = Eigen::Matrix<double, 2, 6>::Zero();
      H.leftCols<2>().setIdentity();
      H.rightCols<2>().setIdentity();
      const double r = opt_.attitude.noise_rad * opt_.attitude.noise_rad;
      const Eigen::Matrix2d Sm = H * P_att_ * H.transpose() + r * Eigen::Matrix2d::Identity();
      const Eigen::Matrix<double, 6, 2> K = P_att_ * H.transpose() * Sm.inverse();
      const Vector6 dx = K * err.head<2>();
      P_att_ -= K * H * P_att_;
      R_pred = R_pred * so3_exp(Eigen::Vector3d(dx(0), dx(1), 0.0)).toRotationMatrix();
      if (gyro_ok) bias_.head<2>() += dx.segment<2>(2);
      offset_ += dx.tail<2>();
    } else {
      e.flags |= flag_attitude_from_gyro;
    }
    attitude_.discard_before(t - 1.0);
    gyro_.discard_before(t - 1.0);

    // Level virtual camera of the current frame: level_R_cam = Rz(yaw)ᵀ·R_wc.
    const Eigen::Matrix3d level_R_cam = rot_z(-yaw_pred) * R_pred;
    const Eigen::Vector3d rpy = rpy_from_rotation(R_pred);
    e.roll_rad = rpy.x();
    e.pitch_rad = rpy.y();

    // 3. height
    // Both heights come from one state of the height filter (h₀ = h₁ + v_z·Δt): the ratio h₁/h₀
    // then changes smoothly, whereas a stored h₀ would jump by a few mm at every range update and
    // put a spurious scale of ~0.5 % (1–2 px at the image corners) into the fit.
    double h_cur, h_prev, h_sigma = 0;
    Status range_status = Status::ok;
    if (opt_.fixed_height_m > 0) {
      h_cur = h_prev = opt_.fixed_height_m;
      e.flags |= flag_fixed_height;
    } else {
      const HeightEstimate he = height_.at(t);
      h_cur = he.height_m;
      h_prev = he.height_m + he.vz_mps * dt;
      h_sigma = he.sigma_m;
      range_status = he.status;
      e.vz_mps = he.vz_mps;
      if (he.age_s > 0.25) e.flags |= flag_range_held;
    }
    e.height_m = h_cur;
    const bool height_ok = range_status == Status::ok && h_cur > 0 && h_prev > 0;

    // 4–5. vision
    const double gyro_dyaw = wrap_angle(yaw_pred - yaw_of(R_prev));
    // The tilt's prior for this frame's fit: what the attitude filter does not know of the tilt
    // (large until a turn has separated the source's offset from it), plus the ground's slope.
    // Only its component across the translation is fitted (the one the yaw needs; along it, the
    // tilt would take the range ratio's error for itself).
    TiltPrior tilt_prior;
    {
      const double att = e.flags & flag_attitude_from_gyro ? opt_.ground_tilt.prior_sigma_rad * opt_.ground_tilt.prior_sigma_rad
                                                           : 0.5 * (P_att_(0, 0) + P_att_(1, 1));
      const double slope = opt_.ground_tilt.slope_sigma_rad;
      tilt_prior.sigma_rad = std::min(opt_.ground_tilt.prior_sigma_rad, std::sqrt(att + slope * slope));
    }
    double eps = 0;  // yaw the gyro missed
    bool vision_ok = false, still = false;
    // Stationary detection's gyro and range parts (StationaryOptions).
    Eigen::Vector3d gyro_mean = Eigen::Vector3d::Zero();
    std::size_t gyro_mean_n = 0;
    const bool gyro_still = opt_.stationary.enabled && gyro_ok && gyro_is_still(t_prev_, t, gyro_mean, gyro_mean_n);
    const bool range_still = opt_.fixed_height_m > 0 || std::abs(e.vz_mps) < opt_.stationary.max_vz_mps;
    if (!gyro_still || !range_still) still_frames_ = 0;
    Status status = field ? Status::ok : no_field_reason;
    if (field && !height_ok) status = range_status == Status::ok ? Status::range_out_of_bounds : range_status;
    if (field && height_ok) {
      const double scale_pre = opt_.model == MotionModel::se2 ? h_cur / h_prev : 1.0;
      std::size_t n = 0;
      const bool quantised = is_rounded_field<Field>::value && !tn_grid_.empty();
      EncoderNoiseEstimator& noise = quantised ? noise_rounded_ : noise_subpel_;
      // The interval fit's σ: the learnt one, but not below the initial value. Below it the fit
      // trusts single blocks near a step's edge more than the encoder's correlated errors allow:
      // the references' learnt 0.13–0.18 px cost grass_squares 0.34 → 0.58 % of the path and a 2-s
      // hover 0.0066 → 0.0097 m/s. An assumed σ above the true one only gives back part of the
      // rounding's bias (robust/dequantise.hpp); the Pi's 0.4 px is above it.
      if (quantised)
        tn_ = &tn_grid_[tn_grid_.size() > 1
                            ? std::size_t(noise.grid_index(std::max(noise.sigma_px(), opt_.dequantise.noise_sigma_px)))
                            : 0];
      status = build_correspondences(*field, level_R_cam, prev_q_cur.toRotationMatrix(), S(scale_pre), n, quantised);
      if (status == Status::ok) {
        const Correspondences<S> corr{src_x_.data(), src_y_.data(), dst_x_.data(), dst_y_.data(), weight_.data(), n};
        e.vectors = n;
        const S f = cam_.focal();
        double h0 = h_prev, tx = 0, ty = 0, theta = 0, cxx = 0, cxy = 0, cyy = 0, th_var = 0, th_inflation = 1;
        GroundMotion final_m;  // the motion the estimate comes from (the variance pass uses it)
        GroundMotion noise_m;  // the refined fit's, even where the guard takes the plain one: the
                               // encoder's error is what the model leaves, and a plain fit's rounding
                               // bias taken for error would hide the bias from the guard
        RansacOptions ro = opt_.ransac;
        ro.seed = opt_.ransac.seed ^ frame_index_;  // reproducible, but not the same samples every frame
        // What both models give: translation, rotation, their covariance, the inliers.
        auto take = [&](const auto& r) {
          status = r.status;
          if (!r.ok()) return false;
          tx = double(r.model.translation().x()), ty = double(r.model.translation().y());
          theta = double(r.model.angle());
          cxx = double(r.covariance(0, 0)), cxy = double(r.covariance(0, 1)), cyy = double(r.covariance(1, 1));
          th_var = double(r.covariance(2, 2));
          final_m.tx = tx, final_m.ty = ty, final_m.theta = theta;
          noise_m = final_m;
          e.inliers = r.num_inliers;
          e.residual_rms_px = double(r.residual_rms);
          copy_mask(r.inlier_mask);
          return true;
        };
        // The final fit on RANSAC's inliers, from its model: rounded vectors as the intervals
        // they stand for, and the ground's residual tilt in the level frame fitted with the motion
        // (a similarity would take part of it for yaw). Gives the fitted ln s (log_s if the fit
        // did not run) and its σ (0 then).
        struct Refined {
          double log_scale, sigma;
        };
        auto refine = [&](const auto& r, double log_s, bool fit_scale) {
          const bool tilt = opt_.ground_tilt.enabled;
          GroundMotion init;
          init.tx = tx, init.ty = ty, init.theta = theta, init.log_scale = log_s;
          final_m.log_scale = log_s;
          TiltedGroundFit fit;
          const double tn = std::hypot(tx, ty);
          tilt_prior.direction = tn > 1e-9 ? Eigen::Vector2d(-ty / tn, tx / tn) : Eigen::Vector2d(1, 0);
          // The moments of the values as they came (rounded ones rounded: the interval fit leaves
          // dst dequantised), for the tilted fit's start and the guard's plain fit.
          const bool guard = opt_.plain_fit_guard.enabled && quantised;
          AffineMoments plain_moments;
          if (tilt || guard) plain_moments = affine_moments(corr, r.inlier_mask.data());
          if (quantised) {
            std::copy(dst_x_.begin(), dst_x_.begin() + std::ptrdiff_t(n), rdst_x_.begin());
            std::copy(dst_y_.begin(), dst_y_.begin() + std::ptrdiff_t(n), rdst_y_.begin());
            IntervalFitSettings set;
            set.table = tn_;
            set.focal_px = double(f);
            set.outlier_share = noise.outlier_share();
            set.broad = noise.broad();
            set.iterations = opt_.dequantise.iterations;
            set.min_curvature = opt_.dequantise.min_curvature;
            set.tilt_iterations = opt_.ground_tilt.iterations;
            // dst becomes the interval means (the height-rate refit reads them; the rounded
            // values stay in rdst).
            if (interval_fit_.fit(corr, jac_.data(), r.inlier_mask, plain_moments, init, fit_scale, tilt, tilt_prior, set,
                                  dst_x_.data(), dst_y_.data(), fit))
              e.flags |= flag_dequantised;
          } else if (tilt) {
            fit = fit_ground_motion(plain_moments, double(f), init, fit_scale, true, tilt_prior, opt_.ground_tilt.iterations);
          }
          if (!fit.ok) return Refined{log_s, 0.0};
          noise_m = fit.motion;
          if (guard) {
            const TiltedGroundFit plain =
                fit_ground_motion(plain_moments, double(f), init, fit_scale, false, TiltPrior{}, opt_.ground_tilt.iterations);
            if (plain.ok && !interval_fit_supported(plain.motion, noise, gather_mask(r.inlier_mask))) {
              tx = plain.motion.tx, ty = plain.motion.ty, theta = plain.motion.theta;
              final_m = plain.motion;
              e.flags = std::uint16_t((e.flags & ~(flag_dequantised | flag_ground_tilt)) | flag_plain_fit);
              return Refined{plain.motion.log_scale, fit_scale ? std::sqrt(std::max(0.0, plain.covariance(3, 3))) : 0.0};
            }
          }
          tx = fit.motion.tx, ty = fit.motion.ty, theta = fit.motion.theta;
          final_m = fit.motion;
          if (tilt) {
            // θ's variance grows by what separating the tilt costs it; otherwise the covariance
            // stays RANSAC's (the one of the vectors as they came).
            th_inflation = fit.theta_variance_inflation;
            e.ground_tilt_rad = fit.motion.tilt;
            e.flags |= flag_ground_tilt;
          }
          return Refined{fit.motion.log_scale, fit_scale ? std::sqrt(std::max(0.0, fit.covariance(3, 3))) : 0.0};
        };
        if (opt_.model == MotionModel::se2) {
          const auto r = ransac(SE2Estimator<S>(corr), ro, ransac_ws_);
          if (take(r)) {
            // The scale left after the range pre-scale is the height rate the range filter
            // missed: feed it back as ḣ. On sub-pixel fields the final fit estimates it with the
            // tilt (keeping the tilt's own scale term gᵀτ apart). On rounded ones, where the
            // interval likelihood is flat for most blocks, a sixth free parameter wanders (it
            // cost 0.4–0.6° of heading over a 20-s flight): the scale stays the range ratio there
            // and ḣ comes from a least-squares Sim(2) on the same (dequantised) inliers.
            const bool want_rate = opt_.fixed_height_m <= 0 && opt_.vision_height_rate;
            const Refined rf = refine(r, 0.0, want_rate);
            if (want_rate) {
              double log_s = rf.log_scale, sig_s = rf.sigma;
              if (!(sig_s > 0)) {
                const Sim2Estimator<S> sim(corr);
                Sim2<S> refined;
                std::size_t cnt;
                double cost;
                if (sim.refit_inliers(Sim2<S>(r.model), S(ro.max_error_px * ro.max_error_px), refined, cnt, cost)) {
                  log_s = std::log(double(refined.scale()));
                  // Without the tilt's own scale term gᵀτ (a level frame off by δ sees the level
                  // displacement climb or sink by δ·d).
                  if (e.flags & flag_ground_tilt) log_s -= (e.ground_tilt_rad.x() * tx + e.ground_tilt_rad.y() * ty) / double(f);
                  // σ of ln s from the residuals (σ/√Σ|p̃|²).
                  sig_s = double(r.residual_rms) / (double(f) * 0.35 * std::sqrt(double(cnt)));
                }
              }
              if (sig_s > 0) {
                const double h_mid = 0.5 * (h_cur + h_prev);
                const double hdot = (std::log(scale_pre) + log_s) * h_mid / dt;    // ln(h₁/h₀)·h/Δt
                height_.update_rate(t, hdot, std::max(1e-3, sig_s) * h_mid / dt);  // floored for the rounding
              }
            }
          }
        } else {
          const auto r = ransac(Sim2Estimator<S>(corr), ro, ransac_ws_);
          if (take(r)) {
            // m_prev = (h₁/h₀)·m_cur + …: the scale gives h₀ = h₁/s and the vertical velocity.
            const double s = std::exp(refine(r, std::log(double(r.model.scale())), true).log_scale);
            if (s > 0.5 && s < 2.0) {
              h0 = h_cur / s;
              e.vz_mps = (h0 - h_cur) / dt;
            }
          }
        }
        Eigen::Matrix3d field_cov = Eigen::Matrix3d::Zero();  // (t_x, t_y, θ) from the clustered residuals
        if (status == Status::ok) {
          // What this frame says about the encoder's error (used from the next frame on), and the
          // fit's variance from its residuals.
          const std::size_t m_in = gather_inliers(n);
          observe_noise(noise, quantised, noise_m, m_in, dt);
          e.encoder_sigma_px = noise.sigma_px();
          e.outlier_share = noise.outlier_share();
          field_cov = clustered_covariance(quantised, final_m, m_in);
          const double k = h0 / (double(f) * dt);
          e.velocity_mps = Eigen::Vector2d(tx, ty) * k;
          e.velocity_cov << cxx, cxy, cxy, cyy;
          // The clustered one where it is larger (encoder errors are correlated within a tile).
          if (field_cov.topLeftCorner<2, 2>().trace() > e.velocity_cov.trace()) e.velocity_cov = field_cov.topLeftCorner<2, 2>();
          e.velocity_cov *= k * k;
          const double rel_h = h_cur > 0 ? h_sigma / h_cur : 0;
          e.velocity_cov += e.velocity_mps * e.velocity_mps.transpose() * rel_h * rel_h;
          eps = theta;
          vision_ok = true;
          // Yaw bias (one-state Kalman filter): ε = (b̂ − b)·Δt + noise.
          const double inlier_ratio = double(e.inliers) / double(std::max<std::size_t>(1, n));
          const double g_var = gyro_increment_var(dt);
          th_var = std::max({th_var, field_cov(2, 2), opt_.yaw.vision_sigma_floor_rad * opt_.yaw.vision_sigma_floor_rad}) *
                   th_inflation;
          still = gyro_still && range_still && field_still(Eigen::Vector3d(tx, ty, theta + gyro_dyaw), field_cov, g_var);
          if (still) {
            // The vehicle is not moving: the velocity is zero (with the fit's covariance), the yaw
            // the gyro's, and the gyro's mean over the interval is its z bias.
            e.velocity_mps.setZero();
            e.flags |= flag_stationary;
            if (gyro_ok && opt_.yaw.estimate_bias) {
              P_bz_ += opt_.yaw.bias_walk_rps_per_sqrt_s * opt_.yaw.bias_walk_rps_per_sqrt_s * dt;
              const double r_meas = gyro_var_ / std::max(1.0, double(gyro_mean_n));
              const double K = P_bz_ / (P_bz_ + r_meas);
              bias_.z() += K * (gyro_mean.z() - bias_.z());
              P_bz_ *= (1 - K);
            }
          } else if (gyro_ok && opt_.yaw.estimate_bias && inlier_ratio >= opt_.yaw.min_inlier_ratio) {
            P_bz_ += opt_.yaw.bias_walk_rps_per_sqrt_s * opt_.yaw.bias_walk_rps_per_sqrt_s * dt;
            // A tilt error δ makes a translation at v over height h look like a rotation of about
            // (v/h)·δ: the vision yaw says less about the bias while the tilt is uncertain (early in
            // a flight, before the attitude filter has separated tilt from the source's offset).
            const double sig_tilt2 = 0.5 * (P_att_(0, 0) + P_att_(1, 1));
            const double vh = e.velocity_mps.norm() / std::max(h_cur, 0.1);
            const double r_meas = (th_var + g_var) / (dt * dt) + vh * vh * sig_tilt2;
            const double K = P_bz_ / (P_bz_ + r_meas);
            bias_.z() -= K * eps / dt;
            P_bz_ *= (1 - K);
          }
          // Fused increment: gyro plus the variance-weighted share of what it missed.
          const double gvar = gyro_ok ? g_var + P_bz_ * dt * dt : 1e6;
          const double w = gvar / (gvar + th_var);
          e.vision_yaw_rate_rps = (gyro_dyaw + eps) / dt;
          eps *= still ? 0.0 : w;
          e.quality = quality(true, inlier_ratio, std::sqrt(e.velocity_cov.trace()), opt_.quality_sigma_mps);
        }
      }
    }
    e.gyro_yaw_rate_rps = gyro_dyaw / dt;

    // 6. state update and integration
    R_wc_ = rot_z(eps) * R_pred;
    const double yaw_new = yaw_of(R_wc_);
    const double dyaw = wrap_angle(yaw_new - yaw_of(R_prev));  // fused Δψ
    e.yaw_rate_rps = dyaw / dt;
    if (!vision_ok) {
      e.vision_yaw_rate_rps = 0;
      e.velocity_mps = last_velocity_;  // bridge: hold the last velocity
      e.flags |= flag_bridged;
      e.quality = 0;
    } else {
      // The fit's d is the chord p_k − p_{k−1} in the heading of frame k; the chord is parallel
      // to the path's tangent at the interval's middle, so the velocity is expressed there:
      // v_mid = R(Δψ/2)·v_k. In frame k's heading a no-slip turn would read a lateral
      // v·sin(Δψ/2) on every frame.
      const Eigen::Matrix2d mid_R_cur = rot2(0.5 * dyaw);
      e.velocity_mps = mid_R_cur * e.velocity_mps;
      e.velocity_cov = mid_R_cur * e.velocity_cov * mid_R_cur.transpose();
      last_velocity_ = e.velocity_mps;
    }
    e.status = status;
    e.valid = vision_ok;
    // The chord in the world: the velocity of the interval in its middle heading.
    const Eigen::Vector2d dp = rot2(yaw_ + 0.5 * dyaw) * e.velocity_mps * dt;
    yaw_ += dyaw;
    x_ += dp.x();
    y_ += dp.y();
    fill_pose(e);
    e.gyro_bias_rps = bias_;
    t_prev_ = t;
    ++frame_index_;
    return e;
  }

  // PlainFitGuardOptions: does the field span the rounding steps — at least σ̂/q of the components
  // with their plain-fit prediction within 2σ̂ of a step's edge, a quarter of the 4σ̂/q of a field
  // spread over the steps (the plain fit's: the interval fit's own wander would straddle) — or do
  // the rounded values reject the plain fit? Under the plain fit and the
  // learnt error, a component whose prediction sits u from its nearest step centre reads another
  // step with p = 1 − mass(u) (plus the broad share's 2/3 of the window's other values). More
  // components off their predicted step than that, by z > z_reject standard deviations of a
  // binomial count inflated by the design effect of a tile of neighbours that round alike, mean the
  // prediction is not where the data put the motion inside the step.
  bool interval_fit_supported(const GroundMotion& plain, const EncoderNoiseEstimator& noise, std::size_t count) const noexcept {
    Eigen::Matrix2d A;
    Eigen::Vector2d b;
    plain.affine(double(cam_.focal()), A, b);
    const double q = opt_.dequantise.quantum_px, eps = noise.outlier_share();
    // A field that moves by a quarter step anywhere is not a still one: the interval fit stays.
    // (Checked first: a moving field, most frames of a flight, costs one pass of multiplications.)
    double moved2 = 0;  // the largest displacement the plain fit gives an inlier (level frame)
    for (std::size_t k = 0; k < count; ++k) {
      const std::size_t i = inlier_idx_[k];
      const double sx = double(src_x_[i]), sy = double(src_y_[i]);
      const double mx = A(0, 0) * sx + A(0, 1) * sy + b.x() - sx, my = A(1, 0) * sx + A(1, 1) * sy + b.y() - sy;
      moved2 = std::max(moved2, mx * mx + my * my);
    }
    if (std::sqrt(moved2) >= 0.25 * q) return true;
    double observed = 0, expected = 0, variance = 0;
    std::size_t close = 0, comps = 0;
    const double near = 2 * tn_->sigma();
    for (std::size_t k = 0; k < count; ++k) {
      const std::size_t i = inlier_idx_[k];
      double rx, ry;
      inlier_residual(true, A, b, i, rx, ry);
      const S* j = &jac_[4 * i];
      const double det = double(j[0] * j[3] - j[1] * j[2]);
      if (!(std::abs(det) > 1e-12)) continue;
      // The prediction's offset from the rounded value in raw pixels: −J⁻¹·r.
      const double d[2] = {-(double(j[3]) * rx - double(j[1]) * ry) / det, -(-double(j[2]) * rx + double(j[0]) * ry) / det};
      for (const double delta : d) {
        const double u = delta - q * std::round(delta / q);
        const double p = (1 - eps) * (1 - double(tn_->mass(float(u)))) + eps * (2.0 / 3.0);
        observed += std::abs(delta) > 0.5 * q;
        close += std::abs(std::abs(u) - 0.5 * q) < near;
        ++comps;
        expected += p;
        variance += p * (1 - p);
      }
    }
    if (comps > 0 && double(close) / double(comps) >= tn_->sigma() / std::max(1e-9, q)) return true;
    const double deff = std::max(1.0, opt_.plain_fit_guard.design_effect);
    return variance > 0 && (observed - expected) / std::sqrt(variance * deff) > opt_.plain_fit_guard.z_reject;
  }

  // StationaryOptions' field part: (t_x, t_y, raw rotation) zero within its covariance for
  // min_frames frames in a row.
  bool field_still(const Eigen::Vector3d& x, const Eigen::Matrix3d& cov, double gyro_var) noexcept {
    if (!opt_.stationary.enabled) return false;
    Eigen::Matrix3d C = cov;
    C(2, 2) += gyro_var;  // the raw rotation is the fit's plus the gyro's increment
    still_frames_ = mahalanobis2(x, C) < opt_.stationary.chi2 ? still_frames_ + 1 : 0;
    return still_frames_ >= std::max(1, opt_.stationary.min_frames);
  }

  static double mahalanobis2(const Eigen::Vector3d& d, const Eigen::Matrix3d& C) noexcept {
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(C);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return HUGE_VAL;
    return d.dot(ldlt.solve(d));
  }

  // StationaryOptions' gyro part over (t0, t1]: every axis flat (no sample further from the mean
  // than the white noise explains) and its mean the bias within the mean's noise and the bias's σ.
  bool gyro_is_still(double t0, double t1, Eigen::Vector3d& mean, std::size_t& n) const noexcept {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    n = 0;
    for (std::size_t i = 0; i < gyro_.size(); ++i)
      if (gyro_[i].t_s > t0 && gyro_[i].t_s <= t1) sum += gyro_[i].rate_rps, ++n;
    if (n < 2) return false;
    mean = sum / double(n);
    const double sd = std::sqrt(std::max(gyro_var_, 1e-10));
    const double p_b[3] = {P_att_(2, 2), P_att_(3, 3), P_bz_};
    for (int a = 0; a < 3; ++a)
      if (std::abs(mean[a] - bias_[a]) > 3 * std::sqrt(gyro_var_ / double(n) + std::max(0.0, p_b[a])) + 0.002) return false;
    for (std::size_t i = 0; i < gyro_.size(); ++i)
      if (gyro_[i].t_s > t0 && gyro_[i].t_s <= t1 && ((gyro_[i].rate_rps - mean).cwiseAbs().maxCoeff() > 5 * sd + 0.002))
        return false;
    return true;
  }

  // The correspondences in field_inlier_ (the last fit's) into inlier_idx_; returns their count.
  std::size_t gather_inliers(std::size_t n) noexcept {
    std::size_t m = 0;
    for (std::size_t i = 0; i < n; ++i)
      if (field_inlier_[index_of_[i]]) inlier_idx_[m++] = static_cast<std::uint32_t>(i);
    return m;
  }
  // The same from a mask over the correspondences (RANSAC's).
  std::size_t gather_mask(Span<const std::uint8_t> mask) noexcept {
    std::size_t m = 0;
    for (std::size_t i = 0; i < mask.size(); ++i)
      if (mask[i]) inlier_idx_[m++] = static_cast<std::uint32_t>(i);
    return m;
  }

  // The inliers' values as they came (rounded ones rounded) and the model's prediction for them.
  void inlier_residual(bool quantised, const Eigen::Matrix2d& A, const Eigen::Vector2d& b, std::size_t i, double& rx,
                       double& ry) const noexcept {
    const double sx = double(src_x_[i]), sy = double(src_y_[i]);
    const double qx = double(quantised ? rdst_x_[i] : dst_x_[i]), qy = double(quantised ? rdst_y_[i] : dst_y_[i]);
    rx = qx - (A(0, 0) * sx + A(0, 1) * sy + b.x());
    ry = qy - (A(1, 0) * sx + A(1, 1) * sy + b.y());
  }

  // One frame's components for the encoder's error model: rounded ones in raw pixels, where the
  // rounding happened (through the inverse of each block's Jacobian), sub-pixel ones as fitted.
  void observe_noise(EncoderNoiseEstimator& noise, bool quantised, const GroundMotion& m, std::size_t count, double dt) noexcept {
    Eigen::Matrix2d A;
    Eigen::Vector2d b;
    m.affine(double(cam_.focal()), A, b);
    noise.observe(
        [&](std::size_t k) {
          const std::size_t i = inlier_idx_[k / 2];
          double rx, ry;
          inlier_residual(quantised, A, b, i, rx, ry);
          if (!quantised) return k % 2 ? ry : rx;
          const S* j = &jac_[4 * i];
          const double det = double(j[0] * j[3] - j[1] * j[2]);
          if (!(std::abs(det) > 1e-12)) return std::numeric_limits<double>::quiet_NaN();
          return k % 2 ? (-double(j[2]) * rx + double(j[0]) * ry) / det : (double(j[3]) * rx - double(j[1]) * ry) / det;
        },
        2 * count, dt,
        [&](int g, double d) {
          // Rounded values: the interval tables, one per grid σ (built for exactly this grid).
          if (quantised && tn_grid_.size() == std::size_t(EncoderNoiseEstimator::kGrid))
            return double(tn_grid_[std::size_t(g)].mass(float(d)));
          return noise.likelihood(d, noise.grid(g));
        });
  }

  // Covariance of (t_x, t_y, θ) from the residuals, clustered by image tile: A⁻¹·B·A⁻¹ with
  // A = Σ w·JᵀJ and B = Σ_tiles g·gᵀ, g = Σ_tile w·Jᵀr (the cluster-robust sandwich; Liang & Zeger
  // 1986), times C/(C − 1) for C tiles. Encoder errors are correlated within a neighbourhood
  // (the search of one block starts from its neighbours'), which a covariance from independent
  // residuals does not see: on 2-px Pi vectors it said 2e-4 rad per frame where the yaw's scatter
  // was 1e-3. Rounded values add what their residuals cannot show: a smooth field rounds alike, so
  // all residuals can be zero while the motion is anywhere inside the step. That error, q²/12 + σ̂²
  // per component, is counted as one shared error per tile and axis (B += v·vᵀ, v = Σ_tile J·sd).
  Eigen::Matrix3d clustered_covariance(bool quantised, const GroundMotion& m, std::size_t count,
                                       bool with_rounding = true) noexcept {
    Eigen::Matrix2d Am;
    Eigen::Vector2d bm;
    m.affine(double(cam_.focal()), Am, bm);
    const double s = std::exp(m.log_scale), c = std::cos(m.theta), sn = std::sin(m.theta);
    std::fill(cluster_sums_.begin(), cluster_sums_.end(), 0.0);
    std::fill(round_sums_.begin(), round_sums_.end(), 0.0);
    const double q = opt_.dequantise.quantum_px;
    const double round_sd =
        quantised && with_rounding ? std::sqrt(q * q / 12 + noise_rounded_.sigma_px() * noise_rounded_.sigma_px()) : 0.0;
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    for (std::size_t k = 0; k < count; ++k) {
      const std::size_t i = inlier_idx_[k];
      double rx, ry;
      inlier_residual(quantised, Am, bm, i, rx, ry);
      const double sx = double(src_x_[i]), sy = double(src_y_[i]), w = double(weight_[i]);
      const double jx = -s * (sn * sx + c * sy), jy = s * (c * sx - sn * sy);  // ∂(prediction)/∂θ
      A(0, 0) += w, A(1, 1) += w, A(0, 2) += w * jx, A(1, 2) += w * jy, A(2, 2) += w * (jx * jx + jy * jy);
      double* g = &cluster_sums_[4 * std::size_t(cluster_[i])];
      g[0] += w * rx, g[1] += w * ry, g[2] += w * (jx * rx + jy * ry), g[3] += 1;
      if (quantised) {
        // The rounding error in raw pixels, through the block's Jacobian into the level frame.
        const S* j = &jac_[4 * i];
        double* v = &round_sums_[6 * std::size_t(cluster_[i])];
        const double ex_x = double(j[0]) * round_sd, ex_y = double(j[2]) * round_sd;  // raw x error → level (x, y)
        const double ey_x = double(j[1]) * round_sd, ey_y = double(j[3]) * round_sd;  // raw y error
        v[0] += w * ex_x, v[1] += w * ex_y, v[2] += w * (jx * ex_x + jy * ex_y);
        v[3] += w * ey_x, v[4] += w * ey_y, v[5] += w * (jx * ey_x + jy * ey_y);
      }
    }
    A(2, 0) = A(0, 2), A(2, 1) = A(1, 2);
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
    std::size_t clusters = 0;
    for (std::size_t t = 0; t + 3 < cluster_sums_.size(); t += 4) {
      if (cluster_sums_[t + 3] == 0) continue;
      const Eigen::Vector3d g(cluster_sums_[t], cluster_sums_[t + 1], cluster_sums_[t + 2]);
      B += g * g.transpose();
      if (quantised) {
        const double* v = &round_sums_[6 * (t / 4)];
        const Eigen::Vector3d vx(v[0], v[1], v[2]), vy(v[3], v[4], v[5]);
        B += vx * vx.transpose() + vy * vy.transpose();
      }
      ++clusters;
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(A);
    if (clusters < 4 || ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return Eigen::Matrix3d::Zero();
    const Eigen::Matrix3d Ai = ldlt.solve(Eigen::Matrix3d::Identity());
    return Ai * B * Ai * (double(clusters) / double(clusters - 1));
  }

  static Eigen::Matrix2d rot2(double a) noexcept {
    const double c = std::cos(a), s = std::sin(a);
    return (Eigen::Matrix2d() << c, -s, s, c).finished();
  }
  void fill_pose(EgoMotionEstimate& e) const noexcept {
    e.x_m = x_;
    e.y_m = y_;
    e.yaw_rad = yaw_;
    e.gyro_bias_rps = bias_;
  }

  double gyro_increment_var(double dt) const noexcept {
    // Integrated white noise over dt: σ²·dt_sample·dt (variance of a mean of dt/dt_sample samples, times dt²).
    return gyro_var_ * std::max(gyro_dt_, 1e-4) * dt;
  }

  void initialise(double t) noexcept {
    have_prev_ = true;
    t_prev_ = t;
    frame_index_ = 1;
    R_wc_.setIdentity();
    P_bz_ = opt_.yaw.initial_bias_sigma_rps * opt_.yaw.initial_bias_sigma_rps;
    bool stationary_bias = false, stationary_z = false;
    // Initial bias from a stationary stretch before the first frame, axis by axis: a hovering
    // multirotor rocks about x/y (no flat rate there) but does not yaw, and its z bias — the one
    // only the vision yaw could teach later, slowly, while the heading drifts — is known at once.
    if (opt_.initial_bias_from_stationary && gyro_.size() > 0) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      std::size_t n = 0;
      for (std::size_t i = 0; i < gyro_.size(); ++i) {
        const GyroSample& g = gyro_[i];
        if (g.t_s < t - opt_.stationary_window_s || g.t_s > t) continue;
        sum += g.rate_rps;
        ++n;
      }
      if (n >= 20) {
        const Eigen::Vector3d mean = sum / double(n);
        Eigen::Vector3d max_dev = Eigen::Vector3d::Zero();
        for (std::size_t i = 0; i < gyro_.size(); ++i) {
          const GyroSample& g = gyro_[i];
          if (g.t_s < t - opt_.stationary_window_s || g.t_s > t) continue;
          max_dev = max_dev.cwiseMax((g.rate_rps - mean).cwiseAbs());
        }
        // Stationary (per axis): small mean, and no sample further from it than the white noise
        // explains (a slow turn or a tilt oscillation has a small mean too, but not a flat rate).
        const double noise = 5.0 * std::sqrt(std::max(gyro_var_, 1e-10)) + 0.002;
        bool flat[3];
        for (int a = 0; a < 3; ++a) flat[a] = std::abs(mean[a]) < opt_.stationary_max_rate_rps && max_dev[a] < noise;
        if (flat[0] && flat[1] && flat[2]) {
          bias_ = mean;
          stationary_bias = true;
        } else if (flat[2]) {
          bias_.z() = mean.z();
          stationary_z = true;
        }
      }
    }
    // A stationary start knows the bias to the noise of the mean; otherwise the turn-on bias σ.
    const double b_sigma = stationary_bias ? 0.1 * opt_.attitude.initial_bias_sigma_rps : opt_.attitude.initial_bias_sigma_rps;
    const double n2 = opt_.attitude.noise_rad * opt_.attitude.noise_rad, b2 = b_sigma * b_sigma;
    const double o2 = opt_.attitude.offset_sigma_rad * opt_.attitude.offset_sigma_rad;
    P_att_ = (Vector6() << n2 + o2, n2 + o2, b2, b2, o2, o2).finished().asDiagonal();
    P_att_(0, 4) = P_att_(4, 0) = -o2;  // the first source tilt = truth + offset: δθ and o start anti-correlated
    P_att_(1, 5) = P_att_(5, 1) = -o2;
    offset_.setZero();
    if (stationary_bias || stationary_z) P_bz_ *= 0.01;
    AttitudeSample as;
    if (attitude_.for_time(t, opt_.attitude.max_gap_s, as)) {
      R_wc_ = rotation_from_rpy(as.roll_rad, as.pitch_rad, 0.0) * opt_.attitude.body_R_camera;
      Eigen::Quaterniond fwd;  // an older sample is carried to the frame time with the gyro
      if (as.t_s < t - 1e-6 && gyro_.integrate(as.t_s, t, bias_, opt_.max_gyro_gap_s, fwd) == Status::ok)
        R_wc_ = R_wc_ * fwd.toRotationMatrix();
      R_wc_ = rot_z(-yaw_of(R_wc_)) * R_wc_;  // the estimate starts at yaw 0
    }
  }

  // Rectified correspondences in focal-scaled level coordinates: src = s·m_cur, dst = m_prev.
  template <class Field>
  Status build_correspondences(const Field& field, const Eigen::Matrix3d& level_R_cam, const Eigen::Matrix3d& prev_R_cur,
                               S scale_pre, std::size_t& n, bool with_jacobian) noexcept {
    const std::size_t total = field.size();
    if (total > src_x_.size()) return Status::workspace_too_small;
    const Eigen::Matrix<S, 3, 3> Lc = level_R_cam.cast<S>();
    const Eigen::Matrix<S, 3, 3> Lp = (level_R_cam * prev_R_cur.transpose()).cast<S>();
    const S f = cam_.focal();
    const S inv_fx = S(1) / cam_.fx, inv_fy = S(1) / cam_.fy;
    n = 0;
    for (std::size_t i = 0; i < total; ++i) {
      const auto mv = field[i];
      field_inlier_[i] = 0;
      if (!mv.valid) continue;
      const Vec2 c = mv.centre_px.template cast<S>();
      const Vec2 p = c + mv.displacement_px.template cast<S>();
      const S w = S(mv.weight);
      if (!c.allFinite() || !p.allFinite() || !std::isfinite(w) || w < S(0)) return Status::non_finite_input;
      if (w == S(0)) continue;
      const Vec2 nc = cam_.undistort(c), np = cam_.undistort(p);
      const Vec3 lc = Lc * Vec3(nc.x(), nc.y(), S(1));
      const Vec3 lp = Lp * Vec3(np.x(), np.y(), S(1));
      if (!(lc.z() > S(0.05)) || !(lp.z() > S(0.05))) continue;  // ray at the horizon: not ground
      const S kc = f * scale_pre / lc.z(), kp = f / lp.z();
      src_x_[n] = lc.x() * kc;
      src_y_[n] = lc.y() * kc;
      dst_x_[n] = lp.x() * kp;
      dst_y_[n] = lp.y() * kp;
      if (with_jacobian) {
        // d dst / d (raw pixel) at the rounded position: the projection of the rectifying rotation,
        // kp·[I | −l_xy/l_z]·Lp[:, 0:2], after the undistortion (the inverse of the distortion's
        // Jacobian, pixels → normalised). Written out: it runs for every vector.
        const S ux = lp.x() * kp / f, uy = lp.y() * kp / f;
        S a00 = kp * (Lp(0, 0) - ux * Lp(2, 0)), a01 = kp * (Lp(0, 1) - ux * Lp(2, 1));
        S a10 = kp * (Lp(1, 0) - uy * Lp(2, 0)), a11 = kp * (Lp(1, 1) - uy * Lp(2, 1));
        if (cam_.has_distortion()) {
          const Eigen::Matrix<S, 2, 2> Jd = cam_.distort_jacobian(np).inverse();
          const S b00 = a00 * Jd(0, 0) + a01 * Jd(1, 0), b01 = a00 * Jd(0, 1) + a01 * Jd(1, 1);
          const S b10 = a10 * Jd(0, 0) + a11 * Jd(1, 0), b11 = a10 * Jd(0, 1) + a11 * Jd(1, 1);
          a00 = b00, a01 = b01, a10 = b10, a11 = b11;
        }
        S* j = &jac_[4 * n];
        j[0] = a00 * inv_fx, j[1] = a01 * inv_fy, j[2] = a10 * inv_fx, j[3] = a11 * inv_fy;
      }
      weight_[n] = w;
      index_of_[n] = static_cast<std::uint32_t>(i);
      cluster_[n] = static_cast<std::uint16_t>(std::clamp(int(double(c.y()) * inv_tile_px_), 0, tiles_y_ - 1) * tiles_x_ +
                                               std::clamp(int(double(c.x()) * inv_tile_px_), 0, tiles_x_ - 1));
      ++n;
    }
    return Status::ok;
  }

  void copy_mask(Span<const std::uint8_t> mask) noexcept {
    for (std::size_t k = 0; k < mask.size(); ++k)
      if (mask[k]) field_inlier_[index_of_[k]] = 1;
  }

  EncoderNoiseEstimator rounded_noise() const noexcept {
    return EncoderNoiseEstimator(opt_.encoder_noise, opt_.dequantise.quantum_px, opt_.ransac.max_error_px,
                                 opt_.dequantise.noise_sigma_px);
  }
  EncoderNoiseEstimator subpel_noise() const noexcept {
    return EncoderNoiseEstimator(opt_.encoder_noise, 0.0, opt_.ransac.max_error_px, opt_.dequantise.noise_sigma_px);
  }

  EgoMotionOptions opt_;
  CameraModel<S> cam_;
  GyroBuffer gyro_;
  HeightFilter height_;
  AttitudeBuffer attitude_;
  std::vector<S> src_x_, src_y_, dst_x_, dst_y_, weight_;
  std::vector<S> rdst_x_ = std::vector<S>(opt_.max_vectors), rdst_y_ = std::vector<S>(opt_.max_vectors);  // rounded dst, kept
  std::vector<std::uint32_t> index_of_ = std::vector<std::uint32_t>(opt_.max_vectors);
  std::vector<std::uint8_t> field_inlier_ = std::vector<std::uint8_t>(opt_.max_vectors, 0);
  RansacWorkspace ransac_ws_;
  std::vector<TruncatedNormalMean> tn_grid_;  // interval tables, one per σ of the noise grid
  const TruncatedNormalMean* tn_ = nullptr;   // this frame's
  EncoderNoiseEstimator noise_rounded_ = rounded_noise(), noise_subpel_ = subpel_noise();
  std::vector<std::uint16_t> cluster_ = std::vector<std::uint16_t>(opt_.max_vectors);  // image tile per correspondence
  std::vector<double> cluster_sums_;  // per tile: Σ w·Jᵀr (t_x, t_y, θ) and a count
  std::vector<double> round_sums_;    // per tile: Σ w·Jᵀ·J_px·sd for a shared raw x and raw y rounding error
  double tile_px_ = 64, inv_tile_px_ = 1.0 / 64;
  int tiles_x_ = 1, tiles_y_ = 1;
  std::vector<S> jac_;           // per correspondence: d dst / d raw px (row-major 2×2)
  IntervalFit<S> interval_fit_;  // the rounded vectors' fit (robust/dequantise.hpp)
  std::vector<std::uint32_t> inlier_idx_ = std::vector<std::uint32_t>(opt_.max_vectors);
};

}  // namespace egoflow
