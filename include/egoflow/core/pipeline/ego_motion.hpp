#pragma once
// The ego-motion sensor: motion-vector field + gyro + range (+ attitude) → metric velocity of the
// camera over the ground, yaw rate, and an integrated planar pose (Écorchard et al. 2017, done
// without its small-angle shortcuts).
//
// Per frame pair (previous frame at t₀, current at t₁), one private step each (step()):
//  1. rotate: the gyro is integrated over [t₀, t₁] (bias removed) into prev_R_cur (GyroBuffer).
//     This replaces the paper's Eq. 3–4 (flow of a small rotation subtracted per vector) by the
//     exact 3-D rotation applied to each ray.
//  2. level: the orientation camera→world is propagated with that rotation and corrected towards
//     the attitude source (an autopilot's roll/pitch) by filters/attitude_filter.hpp, which also
//     learns the gyro's x/y bias and the source's offset. Without a source the gyro-only attitude
//     from a level start is used and the estimate says so (flag).
//  3. height: both ends' heights from one state of filters/height_filter.hpp.
//  4. fit_motion: the field rectified into a level virtual camera (pipeline/rectification.hpp),
//         m_prev = (h₁/h₀)·R(ε)·m_cur + d_xy/h₀                       (m: normalised level coords)
//     with d the camera displacement in the current heading frame and ε the yaw the gyro missed;
//     then robust SE(2) (m_cur pre-scaled by the range ratio h₁/h₀) or Sim(2) (the scale is
//     estimated, giving the vertical velocity) — the paper's Eq. 5–6 fit, robustly. The final fit
//     on the inliers adds the ground's tilt in the level frame across the translation
//     (solvers/tilted_ground.hpp: an attitude offset or a slope would otherwise read as yaw), and
//     fits rounded encoder vectors as their intervals (robust/dequantise.hpp) where the data
//     support it (PlainFitGuardOptions); the encoder's error is learnt (robust/encoder_noise.hpp)
//     and the fit's covariance taken from its residuals (robust/clustered_covariance.hpp).
//  5. scale: v = d_xy/Δt = t·h₀/(f·Δt) (the paper's Eq. 7 with the exact height at t₀).
//  6. fuse_yaw: a still vehicle (filters/stationary.hpp) holds v = 0 and teaches the gyro's z bias
//     from the gyro; otherwise ε teaches it (filters/yaw_bias_filter.hpp), and the fused yaw
//     increment is the gyro's plus the variance-weighted share of ε.
//  7. integrate: the velocity turned from frame k's heading into the heading at the interval's
//     middle, where the chord lies; the planar pose.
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

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/filters/attitude_filter.hpp"
#include "egoflow/core/filters/height_filter.hpp"
#include "egoflow/core/filters/stationary.hpp"
#include "egoflow/core/filters/yaw_bias_filter.hpp"
#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/core/geometry/se2.hpp"
#include "egoflow/core/pipeline/estimate.hpp"
#include "egoflow/core/pipeline/rectification.hpp"
#include "egoflow/core/robust/clustered_covariance.hpp"
#include "egoflow/core/robust/dequantise.hpp"
#include "egoflow/core/robust/encoder_noise.hpp"
#include "egoflow/core/robust/estimators.hpp"
#include "egoflow/core/robust/ransac.hpp"
#include "egoflow/core/robust/tilt_evidence.hpp"
#include "egoflow/core/sensors/buffers.hpp"
#include "egoflow/core/solvers/tilted_ground.hpp"

namespace egoflow {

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
/// Sub-pixel fields (no intervals) keep their tilt fit while the flight's evidence for a tilt
/// holds (robust/tilt_evidence.hpp: a tilt's gain there is a yaw bias removed on every frame
/// alike, which one frame's test cannot see: a per-frame guard cost aero_flight's h264 replay
/// 0.14 → 0.39 %); otherwise the plain fit, flagged alike.
struct PlainFitGuardOptions {
  bool enabled = true;
  double z_reject = 3.09;     ///< one-sided 99.9 %
  double design_effect = 16;  ///< a 4×4-block neighbourhood rounds alike
  TiltEvidenceOptions tilt_evidence;
};

/// A gyro calibration made before the flight (a stationary start of the live program, a bench
/// measurement): the bias is what the gyro reads at rest, in the gyro's own axes. With σ > 0 it
/// is the bias filters' prior at the first frame, in place of the turn-on σ and of the samples
/// before the first frame; the vision's yaw, whose own errors (issue 27: a spin read 0.1–1.4 %
/// slow) would otherwise be learnt as bias, then moves it only as the bias's random walk allows.
struct GyroCalibration {
  Eigen::Vector3d bias_rps = Eigen::Vector3d::Zero();
  double bias_sigma_rps = 0;  ///< ≤ 0: no calibration
  bool known() const noexcept { return bias_sigma_rps > 0; }
};

struct EgoMotionOptions {
  CameraModel<double> camera;
  MotionModel model = MotionModel::se2;
  RansacOptions ransac = default_ransac();
  RangeOptions range;
  AttitudeOptions attitude;
  YawFusionOptions yaw;
  Eigen::Matrix3d camera_R_gyro = Eigen::Matrix3d::Identity();  ///< gyro axes → camera axes
  GyroCalibration gyro_calibration;                             ///< a known bias, the filters' prior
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

namespace detail {
// Everything an EgoMotionEstimator learns during a flight outside its filters (no buffers):
// reset() assigns a fresh one.
struct EgoMotionState {
  bool have_prev_ = false;
  double t_prev_ = 0;
  std::uint64_t frame_index_ = 0;
  Eigen::Matrix3d R_wc_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d bias_ = Eigen::Vector3d::Zero();  // gyro bias: x/y the attitude filter's, z the yaw-bias filter's
  double gyro_var_ = 0, gyro_dt_ = 0.005;
  std::size_t noise_n_ = 0;
  Eigen::Vector2d last_velocity_ = Eigen::Vector2d::Zero();
  double x_ = 0, y_ = 0, yaw_ = 0;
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
        attitude_filter_(opt.attitude),
        yaw_bias_(opt.yaw),
        stationary_(opt.stationary),
        rf_(cam_, opt.max_vectors, tile_grid(opt), opt.dequantise.enabled && opt.dequantise.quantum_px > 0),
        cluster_cov_(tile_grid(opt)),
        ransac_ws_(opt.max_vectors) {
    if (opt.dequantise.enabled && opt.dequantise.quantum_px > 0) {
      // One interval table per σ of the noise estimator's grid: σ̂ picks one per frame, no
      // allocation after this. Without estimation, the one σ given.
      const EncoderNoiseEstimator grid = rounded_noise();
      const int tables = opt.encoder_noise.estimate ? EncoderNoiseEstimator::kGrid : 1;
      for (int j = 0; j < tables; ++j)
        tn_grid_.emplace_back(opt.dequantise.quantum_px, tables > 1 ? grid.grid(j) : opt.dequantise.noise_sigma_px);
      interval_fit_ = IntervalFit<S>(opt.max_vectors);
    }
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
    attitude_filter_ = AttitudeFilter(opt_.attitude);
    yaw_bias_ = YawBiasFilter(opt_.yaw);
    stationary_ = StationaryDetector(opt_.stationary);
    noise_rounded_ = rounded_noise();
    noise_subpel_ = subpel_noise();
    tilt_evidence_ = TiltEvidence(opt_.plain_fit_guard.tilt_evidence);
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
  // What one interval's stages hand on to the next.
  struct Interval {
    double t = 0, dt = 0;
    Eigen::Quaterniond prev_q_cur = Eigen::Quaterniond::Identity();  // the gyro's rotation
    bool gyro_ok = false;
    Eigen::Matrix3d R_prev, R_pred, level_R_cam;  // camera→world at t₀ and (corrected) at t₁; level camera at t₁
    double gyro_dyaw = 0;                         // the gyro's yaw increment
    double h_cur = 0, h_prev = 0, h_sigma = 0;    // heights at t₁ and t₀ (one filter state), σ
    Status range_status = Status::ok;
    bool height_ok = false;
    bool gyro_still = false, range_still = false;  // the stationary test's sensor parts
    Eigen::Vector3d gyro_mean = Eigen::Vector3d::Zero();
    std::size_t gyro_mean_n = 0;
  };
  // The fit of one field: the motion in the level frame (focal-scaled), its covariance parts.
  struct FieldFit {
    Status status = Status::ok;
    bool ok = false;
    bool quantised = false;
    std::size_t n = 0;        // correspondences
    std::size_t inliers = 0;  // RANSAC's, gathered once into inlier_idx_
    double h0 = 0;            // height at t₀ the translation is scaled with
    double tx = 0, ty = 0, theta = 0, cxx = 0, cxy = 0, cyy = 0, th_var = 0, th_inflation = 1;
    GroundMotion final_m;                                 // the motion the estimate comes from (the variance pass uses it)
    GroundMotion noise_m;                                 // the refined fit's, even where the guard takes the plain one: the
                                                          // encoder's error is what the model leaves, and a plain fit's rounding
                                                          // bias taken for error would hide the bias from the guard
    Eigen::Matrix3d field_cov = Eigen::Matrix3d::Zero();  // (t_x, t_y, θ) from the clustered residuals
    // What the field says of the height (height_from_field() hands it on): SE(2), the height rate
    // its scale gives (σ ≤ 0: none); Sim(2), its scale s = h₁/h₀ (0: none).
    double hdot_mps = 0, hdot_sigma_mps = 0;
    double similarity_scale = 0;
  };

  // The paper's pipeline, one interval: rotate, level, height, rectify + fit, scale, fuse, integrate.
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
    Interval iv;
    iv.t = t;
    iv.dt = t - t_prev_;
    if (!(iv.dt > 0)) {
      e.status = Status::bad_time;
      fill_pose(e);
      return e;
    }
    e.dt_s = iv.dt;
    yaw_bias_.predict(iv.dt);
    if (opt_.camera.fps > 0 && iv.dt > 1.5 / opt_.camera.fps) e.flags |= flag_frame_gap;

    rotate(iv, e);  // 1. the gyro's rotation over the interval
    level(iv, e);   // 2. attitude: propagate, correct towards the source; the level camera
    height(iv, e);  // 3. both ends' heights
    sensors_still(iv, e);
    Status status = field ? Status::ok : no_field_reason;
    if (field && !iv.height_ok) status = iv.range_status == Status::ok ? Status::range_out_of_bounds : iv.range_status;
    double eps = 0;  // the yaw the gyro missed, as fused
    bool vision_ok = false;
    if (field && iv.height_ok) {
      FieldFit fit = fit_motion(*field, iv, e);  // 4. rectify, fit (RANSAC, interval/tilt, guard)
      status = fit.status;
      if (fit.ok) {
        height_from_field(iv, fit, e);  //    the field's scale: ḣ for the height filter, or Sim(2)'s h₀ and vz
        scale(iv, fit, e);              // 5. metric velocity and its covariance
        eps = fuse_yaw(iv, fit, e);     // 6. stationary test, yaw bias, fused increment
        vision_ok = true;
      }
    }
    e.gyro_yaw_rate_rps = iv.gyro_dyaw / iv.dt;
    integrate(iv, eps, vision_ok, e);  // 7. state update and pose
    e.status = status;
    e.valid = vision_ok;
    return e;
  }

  // 1. prev_q_cur from the gyro (bias removed); without one the rotation is not removed (flagged).
  void rotate(Interval& iv, EgoMotionEstimate& e) noexcept {
    const Status gs = gyro_.integrate(t_prev_, iv.t, bias_, opt_.max_gyro_gap_s, iv.prev_q_cur);
    iv.gyro_ok = gs == Status::ok;
    if (!iv.gyro_ok) {
      iv.prev_q_cur.setIdentity();
      e.flags |= flag_gyro_uncompensated;
    } else {
      const Eigen::AngleAxisd aa(iv.prev_q_cur);
      e.gyro_delta_rad = aa.angle() * aa.axis();
    }
  }

  // 2. The orientation propagated with the gyro and corrected towards the attitude source
  // (filters/attitude_filter.hpp); the level virtual camera of the current frame.
  void level(Interval& iv, EgoMotionEstimate& e) noexcept {
    const double t = iv.t, dt = iv.dt;
    iv.R_prev = R_wc_;
    iv.R_pred = R_wc_ * iv.prev_q_cur.toRotationMatrix();
    const double yaw_pred = yaw_of(iv.R_pred);
    attitude_filter_.predict(iv.prev_q_cur.toRotationMatrix(), dt, gyro_var_ * std::max(gyro_dt_, 1e-4));
    AttitudeSample as;
    if (attitude_.for_time(t, opt_.attitude.max_gap_s, as)) {
      // Compare at the sample's own time: where the newest sample is older than the frame, the
      // estimate is moved back to it with the gyro (holding the sample would lag by up to a
      // sample period, and the filter would read the lag as a bias).
      Eigen::Matrix3d R_at = iv.R_pred;
      if (as.t_s < t - 1e-6 && iv.gyro_ok) {
        Eigen::Quaterniond back;
        const double ta = std::max(as.t_s, t_prev_);
        if (gyro_.integrate(ta, t, bias_, opt_.max_gyro_gap_s, back) == Status::ok)
          R_at = iv.R_pred * back.toRotationMatrix().transpose();
        if (as.t_s < t_prev_ - 1e-6 && gyro_.integrate(as.t_s, t_prev_, bias_, opt_.max_gyro_gap_s, back) == Status::ok)
          R_at = R_at * back.toRotationMatrix().transpose();
      }
      attitude_filter_.correct(R_at, as, iv.R_pred, bias_, iv.gyro_ok);
    } else {
      e.flags |= flag_attitude_from_gyro;
    }
    attitude_.discard_before(t - 1.0);
    gyro_.discard_before(t - 1.0);
    // Level virtual camera of the current frame: level_R_cam = Rz(yaw)ᵀ·R_wc.
    iv.level_R_cam = rot_z(-yaw_pred) * iv.R_pred;
    const Eigen::Vector3d rpy = rpy_from_rotation(iv.R_pred);
    e.roll_rad = rpy.x();
    e.pitch_rad = rpy.y();
    iv.gyro_dyaw = wrap_angle(yaw_pred - yaw_of(iv.R_prev));
  }

  // 3. Both heights come from one state of the height filter (h₀ = h₁ + v_z·Δt): the ratio h₁/h₀
  // then changes smoothly, whereas a stored h₀ would jump by a few mm at every range update and
  // put a spurious scale of ~0.5 % (1–2 px at the image corners) into the fit.
  void height(Interval& iv, EgoMotionEstimate& e) noexcept {
    if (opt_.fixed_height_m > 0) {
      iv.h_cur = iv.h_prev = opt_.fixed_height_m;
      e.flags |= flag_fixed_height;
    } else {
      const HeightEstimate he = height_.at(iv.t);
      iv.h_cur = he.height_m;
      iv.h_prev = he.height_m + he.vz_mps * iv.dt;
      iv.h_sigma = he.sigma_m;
      iv.range_status = he.status;
      e.vz_mps = he.vz_mps;
      if (he.age_s > 0.25) e.flags |= flag_range_held;
    }
    e.height_m = iv.h_cur;
    iv.height_ok = iv.range_status == Status::ok && iv.h_cur > 0 && iv.h_prev > 0;
  }

  // The stationary test's gyro and range parts (filters/stationary.hpp).
  void sensors_still(Interval& iv, const EgoMotionEstimate& e) noexcept {
    const Eigen::Vector3d bias_var(attitude_filter_.bias_variance(0), attitude_filter_.bias_variance(1), yaw_bias_.variance());
    iv.gyro_still =
        stationary_.enabled() && iv.gyro_ok &&
        StationaryDetector::gyro_still(gyro_, t_prev_, iv.t, bias_, bias_var, gyro_var_, iv.gyro_mean, iv.gyro_mean_n);
    iv.range_still = stationary_.height_still(e.vz_mps, opt_.fixed_height_m > 0);
    if (!iv.gyro_still || !iv.range_still) stationary_.interrupt();
  }

  // 4. Rectify the field into the level frame (pipeline/rectification.hpp) and fit the ground's
  // motion: robust SE(2) with the range ratio pre-scaled, or Sim(2) (the paper's Eq. 5–6, robustly),
  // refined on the inliers (refine()); its covariance from the clustered residuals. What the
  // scale says of the height is left in the fit for step() (height_from_field()).
  template <class Field>
  FieldFit fit_motion(const Field& field, const Interval& iv, EgoMotionEstimate& e) noexcept {
    FieldFit fit;
    fit.h0 = iv.h_prev;
    // The tilt's prior for this frame's fit: what the attitude filter does not know of the tilt
    // (large until a turn has separated the source's offset from it), plus the ground's slope.
    // Only its component across the translation is fitted (the one the yaw needs; along it, the
    // tilt would take the range ratio's error for itself).
    TiltPrior tilt_prior;
    {
      const double att = e.flags & flag_attitude_from_gyro ? opt_.ground_tilt.prior_sigma_rad * opt_.ground_tilt.prior_sigma_rad
                                                           : attitude_filter_.tilt_variance();
      const double slope = opt_.ground_tilt.slope_sigma_rad;
      tilt_prior.sigma_rad = std::min(opt_.ground_tilt.prior_sigma_rad, std::sqrt(att + slope * slope));
    }
    const double scale_pre = opt_.model == MotionModel::se2 ? iv.h_cur / iv.h_prev : 1.0;
    fit.quantised = is_rounded_field<Field>::value && !tn_grid_.empty();
    EncoderNoiseEstimator& noise = fit.quantised ? noise_rounded_ : noise_subpel_;
    // The interval fit's σ: the learnt one, but not below the initial value. Below it the fit
    // trusts single blocks near a step's edge more than the encoder's correlated errors allow:
    // the references' learnt 0.13–0.18 px cost grass_squares 0.34 → 0.58 % of the path and a 2-s
    // hover 0.0066 → 0.0097 m/s. An assumed σ above the true one only gives back part of the
    // rounding's bias (robust/dequantise.hpp); the Pi's 0.4 px is above it.
    if (fit.quantised)
      tn_ = &tn_grid_[tn_grid_.size() > 1
                          ? std::size_t(noise.grid_index(std::max(noise.sigma_px(), opt_.dequantise.noise_sigma_px)))
                          : 0];
    if (field.size() <= field_inlier_.size())
      std::fill(field_inlier_.begin(), field_inlier_.begin() + std::ptrdiff_t(field.size()), std::uint8_t{0});
    fit.status = rf_.rectify(field, iv.level_R_cam, iv.prev_q_cur.toRotationMatrix(), S(scale_pre), fit.quantised);
    if (fit.status != Status::ok) return fit;
    fit.n = rf_.size();
    const Correspondences<S> corr = rf_.correspondences();
    e.vectors = fit.n;
    const double f = double(cam_.focal());
    RansacOptions ro = opt_.ransac;
    ro.seed = opt_.ransac.seed ^ frame_index_;  // reproducible, but not the same samples every frame
    if (opt_.model == MotionModel::se2) {
      const auto r = ransac(SE2Estimator<S>(corr), ro, ransac_ws_);
      if (take(r, fit, e)) {
        // The scale left after the range pre-scale is the height rate the range filter
        // missed: feed it back as ḣ. On sub-pixel fields the final fit estimates it with the
        // tilt (keeping the tilt's own scale term gᵀτ apart). On rounded ones, where the
        // interval likelihood is flat for most blocks, a sixth free parameter wanders (it
        // cost 0.4–0.6° of heading over a 20-s flight): the scale stays the range ratio there
        // and ḣ comes from a least-squares Sim(2) on the same (dequantised) inliers.
        const bool want_rate = opt_.fixed_height_m <= 0 && opt_.vision_height_rate;
        const Refined rf = refine(corr, r.inlier_mask, 0.0, want_rate, tilt_prior, noise, iv.dt, fit, e);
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
              if (e.flags & flag_ground_tilt) log_s -= (e.ground_tilt_rad.x() * fit.tx + e.ground_tilt_rad.y() * fit.ty) / f;
              // σ of ln s from the residuals (σ/√Σ|p̃|²).
              sig_s = double(r.residual_rms) / (f * 0.35 * std::sqrt(double(cnt)));
            }
          }
          if (sig_s > 0) {
            const double h_mid = 0.5 * (iv.h_cur + iv.h_prev);
            fit.hdot_mps = (std::log(scale_pre) + log_s) * h_mid / iv.dt;  // ln(h₁/h₀)·h/Δt
            fit.hdot_sigma_mps = std::max(1e-3, sig_s) * h_mid / iv.dt;    // floored for the rounding
          }
        }
      }
    } else {
      const auto r = ransac(Sim2Estimator<S>(corr), ro, ransac_ws_);
      if (take(r, fit, e))
        fit.similarity_scale = std::exp(
            refine(corr, r.inlier_mask, std::log(double(r.model.scale())), true, tilt_prior, noise, iv.dt, fit, e).log_scale);
    }
    if (fit.status != Status::ok) return fit;
    // What this frame says about the encoder's error (used from the next frame on), and the
    // fit's variance from its residuals.
    const std::size_t m_in = fit.inliers;
    observe_noise(noise, fit.quantised, fit.noise_m, m_in, iv.dt);
    e.encoder_sigma_px = noise.sigma_px();
    e.outlier_share = noise.outlier_share();
    fit.field_cov = clustered_covariance(fit.quantised, fit.final_m, m_in);
    fit.ok = true;
    return fit;
  }

  // What the field's scale says of the height. SE(2): the scale left after the range pre-scale is
  // the height rate the range filter missed, fed back as ḣ. Sim(2): m_prev = (h₁/h₀)·m_cur + …, so
  // the scale gives h₀ = h₁/s for this interval's translation, and the vertical velocity.
  void height_from_field(const Interval& iv, FieldFit& fit, EgoMotionEstimate& e) noexcept {
    if (fit.hdot_sigma_mps > 0) height_.update_rate(iv.t, fit.hdot_mps, fit.hdot_sigma_mps);
    const double s = fit.similarity_scale;
    if (s > 0.5 && s < 2.0) {
      fit.h0 = iv.h_cur / s;
      e.vz_mps = (fit.h0 - iv.h_cur) / iv.dt;
    }
  }

  // What both models give: translation, rotation, their covariance, the inliers.
  template <class Result>
  bool take(const Result& r, FieldFit& fit, EgoMotionEstimate& e) noexcept {
    fit.status = r.status;
    if (!r.ok()) return false;
    fit.tx = double(r.model.translation().x()), fit.ty = double(r.model.translation().y());
    fit.theta = double(r.model.angle());
    fit.cxx = double(r.covariance(0, 0)), fit.cxy = double(r.covariance(0, 1)), fit.cyy = double(r.covariance(1, 1));
    fit.th_var = double(r.covariance(2, 2));
    fit.final_m.tx = fit.tx, fit.final_m.ty = fit.ty, fit.final_m.theta = fit.theta;
    fit.noise_m = fit.final_m;
    e.inliers = r.num_inliers;
    e.residual_rms_px = double(r.residual_rms);
    copy_mask(r.inlier_mask);
    fit.inliers = gather_mask(r.inlier_mask);
    return true;
  }

  // The final fit on RANSAC's inliers, from its model: rounded vectors as the intervals they
  // stand for (robust/dequantise.hpp), and the ground's residual tilt in the level frame fitted
  // with the motion (solvers/tilted_ground.hpp: a similarity would take part of it for yaw); the
  // plain least-squares fit where the data do not support the interval model (PlainFitGuardOptions).
  // Gives the fitted ln s (log_s if the fit did not run) and its σ (0 then).
  struct Refined {
    double log_scale, sigma;
  };
  Refined refine(const Correspondences<S>& corr, Span<const std::uint8_t> inlier_mask, double log_s, bool fit_scale,
                 TiltPrior& tilt_prior, EncoderNoiseEstimator& noise, double dt, FieldFit& m, EgoMotionEstimate& e) noexcept {
    const bool tilt = opt_.ground_tilt.enabled;
    const double f = double(cam_.focal());
    const std::size_t n = m.n;
    GroundMotion init;
    init.tx = m.tx, init.ty = m.ty, init.theta = m.theta, init.log_scale = log_s;
    m.final_m.log_scale = log_s;
    TiltedGroundFit fit;
    const double tn = std::hypot(m.tx, m.ty);
    tilt_prior.direction = tn > 1e-9 ? Eigen::Vector2d(-m.ty / tn, m.tx / tn) : Eigen::Vector2d(1, 0);
    // The moments of the values as they came (rounded ones rounded: the interval fit leaves its
    // interval means in dst), for the tilted fit's start and the guard's plain fit.
    const bool guard = opt_.plain_fit_guard.enabled && m.quantised;
    AffineMoments plain_moments;
    if (tilt || guard) plain_moments = affine_moments(corr, inlier_mask.data());
    if (m.quantised) {
      std::copy(rf_.dst_x.begin(), rf_.dst_x.begin() + std::ptrdiff_t(n), rdst_x_.begin());
      std::copy(rf_.dst_y.begin(), rf_.dst_y.begin() + std::ptrdiff_t(n), rdst_y_.begin());
      IntervalFitSettings set;
      set.table = tn_;
      set.focal_px = f;
      set.outlier_share = noise.outlier_share();
      set.broad = noise.broad();
      set.iterations = opt_.dequantise.iterations;
      set.min_curvature = opt_.dequantise.min_curvature;
      set.tilt_iterations = opt_.ground_tilt.iterations;
      // dst becomes the interval means (the height-rate refit reads them; the rounded values
      // stay in rdst).
      const IntervalFitInput<S> in{&corr, rf_.jacobian.data(), inlier_mask, plain_moments, init, fit_scale, tilt, tilt_prior};
      if (interval_fit_.fit(in, set, rf_.dst_x.data(), rf_.dst_y.data(), fit)) e.flags |= flag_dequantised;
    } else if (tilt) {
      fit = fit_ground_motion(plain_moments, f, init, fit_scale, true, tilt_prior, opt_.ground_tilt.iterations);
    }
    if (!fit.ok) return Refined{log_s, 0.0};
    m.noise_m = fit.motion;
    // Sub-pixel fields: is the tilt supported by the flight so far (robust/tilt_evidence.hpp)?
    const bool tilt_guard = opt_.plain_fit_guard.enabled && !m.quantised && tilt;
    const bool tilt_kept =
        !tilt_guard || tilt_evidence_.observe(fit.motion.tilt, tilt_prior.direction,
                                              fit.covariance.template block<2, 2>(detail::k_gx, detail::k_gx), dt);
    if (guard || !tilt_kept) {
      const TiltedGroundFit plain =
          fit_ground_motion(plain_moments, f, init, fit_scale, false, TiltPrior{}, opt_.ground_tilt.iterations);
      if (plain.ok && (!tilt_kept || !interval_fit_supported(plain.motion, noise, m.inliers))) {
        m.tx = plain.motion.tx, m.ty = plain.motion.ty, m.theta = plain.motion.theta;
        m.final_m = plain.motion;
        e.flags = std::uint16_t((e.flags & ~(flag_dequantised | flag_ground_tilt)) | flag_plain_fit);
        return Refined{plain.motion.log_scale, fit_scale ? std::sqrt(std::max(0.0, plain.covariance(3, 3))) : 0.0};
      }
    }
    m.tx = fit.motion.tx, m.ty = fit.motion.ty, m.theta = fit.motion.theta;
    m.final_m = fit.motion;
    if (tilt) {
      // θ's variance grows by what separating the tilt costs it; otherwise the covariance
      // stays RANSAC's (the one of the vectors as they came).
      m.th_inflation = fit.theta_variance_inflation;
      e.ground_tilt_rad = fit.motion.tilt;
      e.flags |= flag_ground_tilt;
    }
    return Refined{fit.motion.log_scale, fit_scale ? std::sqrt(std::max(0.0, fit.covariance(3, 3))) : 0.0};
  }

  // 5. Metric: v = d_xy/Δt = t·h₀/(f·Δt), the paper's Eq. 7 with the exact height at t₀; its
  // covariance the fit's or the clustered one where that is larger (encoder errors are correlated
  // within a tile), plus the height's relative error.
  void scale(const Interval& iv, const FieldFit& fit, EgoMotionEstimate& e) const noexcept {
    const double k = fit.h0 / (double(cam_.focal()) * iv.dt);
    e.velocity_mps = Eigen::Vector2d(fit.tx, fit.ty) * k;
    e.velocity_cov << fit.cxx, fit.cxy, fit.cxy, fit.cyy;
    if (fit.field_cov.template topLeftCorner<2, 2>().trace() > e.velocity_cov.trace())
      e.velocity_cov = fit.field_cov.template topLeftCorner<2, 2>();
    e.velocity_cov *= k * k;
    const double rel_h = iv.h_cur > 0 ? iv.h_sigma / iv.h_cur : 0;
    e.velocity_cov += e.velocity_mps * e.velocity_mps.transpose() * rel_h * rel_h;
  }

  // 6. The field's rotation ε is the yaw the gyro missed. Still (filters/stationary.hpp): velocity
  // zero, the gyro's mean is its z bias, nothing fused. Otherwise ε teaches the z bias
  // (filters/yaw_bias_filter.hpp) and the fused increment is the gyro's plus the variance-weighted
  // share of ε. Returns that share.
  double fuse_yaw(const Interval& iv, FieldFit& fit, EgoMotionEstimate& e) noexcept {
    const double dt = iv.dt;
    double eps = fit.theta;
    const double inlier_ratio = double(e.inliers) / double(std::max<std::size_t>(1, fit.n));
    const double g_var = gyro_increment_var(dt);
    fit.th_var = std::max({fit.th_var, fit.field_cov(2, 2), opt_.yaw.vision_sigma_floor_rad * opt_.yaw.vision_sigma_floor_rad}) *
                 fit.th_inflation;
    const bool still = iv.gyro_still && iv.range_still &&
                       stationary_.field_still(Eigen::Vector3d(fit.tx, fit.ty, fit.theta + iv.gyro_dyaw), fit.field_cov, g_var);
    // The motion-coupled error's regressor: v/h in this frame's heading (the fit's velocity).
    const Eigen::Vector2d vh = e.velocity_mps / std::max(iv.h_cur, 0.1);
    if (still) {
      e.velocity_mps.setZero();
      e.flags |= flag_stationary;
      if (iv.gyro_ok && opt_.yaw.estimate_bias)
        yaw_bias_.observe_still_rate(bias_.z(), iv.gyro_mean.z(), gyro_var_ / std::max(1.0, double(iv.gyro_mean_n)));
    } else if (iv.gyro_ok && opt_.yaw.estimate_bias && inlier_ratio >= opt_.yaw.min_inlier_ratio) {
      MissedYaw m;
      m.eps_rad = eps, m.dt_s = dt, m.theta_var = fit.th_var, m.gyro_increment_var = g_var;
      m.gyro_dyaw_rad = iv.gyro_dyaw, m.velocity_over_height_hz = vh, m.tilt_var = attitude_filter_.tilt_variance();
      yaw_bias_.observe_missed_yaw(bias_.z(), m);
    }
    // The weights: the gyro's increment errs by its noise and the bias's uncertainty, the vision's
    // by its noise and what is not yet known of its own errors (both would otherwise pass into
    // the heading at the vision's share).
    const double gvar = iv.gyro_ok ? g_var + yaw_bias_.variance() * dt * dt : 1e6;
    const double vvar = fit.th_var + yaw_bias_.expected_missed_yaw_variance(iv.gyro_dyaw, vh);
    const double w = still ? 0.0 : gvar / (gvar + vvar);
    e.vision_yaw_rate_rps = (iv.gyro_dyaw + eps) / dt;
    eps = w * (eps - yaw_bias_.expected_missed_yaw(iv.gyro_dyaw, vh));  // the vision's own errors removed
    yaw_bias_.propagate_heading(w, dt, iv.gyro_ok ? g_var : 0.0, fit.th_var, iv.gyro_dyaw, vh);  // the systematic part via P
    e.quality = quality(true, inlier_ratio, std::sqrt(e.velocity_cov.trace()), opt_.quality_sigma_mps);
    return eps;
  }

  // 7. The state at t₁ and the planar pose. The fit's d is the chord p_k − p_{k−1} in the heading
  // of frame k; the chord is parallel to the path's tangent at the interval's middle, so the
  // velocity is expressed there: v_mid = R(Δψ/2)·v_k (in frame k's heading a no-slip turn would
  // read a lateral v·sin(Δψ/2) on every frame). Without vision the last velocity is held.
  void integrate(const Interval& iv, double eps, bool vision_ok, EgoMotionEstimate& e) noexcept {
    const double dt = iv.dt;
    R_wc_ = rot_z(eps) * iv.R_pred;
    const double dyaw = wrap_angle(yaw_of(R_wc_) - yaw_of(iv.R_prev));  // fused Δψ
    e.yaw_rate_rps = dyaw / dt;
    if (!vision_ok) {
      // The gyro's increment alone; without a gyro the yaw is held and may be off by up to
      // kUnobservedYawRate·Δt.
      if (iv.gyro_ok)
        yaw_bias_.propagate_heading(0.0, dt, gyro_increment_var(dt), 0.0, iv.gyro_dyaw, Eigen::Vector2d::Zero());
      else
        yaw_bias_.propagate_heading_unobserved(dt, kUnobservedYawRateRps);
      e.vision_yaw_rate_rps = 0;
      e.velocity_mps = last_velocity_;
      e.flags |= flag_bridged;
      e.quality = 0;
    } else {
      const Eigen::Matrix2d mid_R_cur = SE2<double>(0.5 * dyaw, Eigen::Vector2d::Zero()).rotation();
      e.velocity_mps = mid_R_cur * e.velocity_mps;
      e.velocity_cov = mid_R_cur * e.velocity_cov * mid_R_cur.transpose();
      last_velocity_ = e.velocity_mps;
    }
    // The chord in the world: the velocity of the interval in its middle heading.
    const Eigen::Vector2d dp = SE2<double>(yaw_ + 0.5 * dyaw, Eigen::Vector2d::Zero()).rotation() * e.velocity_mps * dt;
    // What the yaw filter's observations say of the heading integrated so far (YawFusionOptions::
    // correct_heading): taken here, not in this interval's increment (the yaw rate stays the fused one).
    const double heading_err = yaw_bias_.take_heading_error();
    R_wc_ = rot_z(-heading_err) * R_wc_;
    yaw_ += dyaw - heading_err;
    x_ += dp.x();
    y_ += dp.y();
    fill_pose(e);
    e.gyro_bias_rps = bias_;
    t_prev_ = iv.t;
    ++frame_index_;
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
      const double sx = double(rf_.src_x[i]), sy = double(rf_.src_y[i]);
      const double mx = A(0, 0) * sx + A(0, 1) * sy + b.x() - sx, my = A(1, 0) * sx + A(1, 1) * sy + b.y() - sy;
      moved2 = std::max(moved2, mx * mx + my * my);
    }
    if (std::sqrt(moved2) >= 0.25 * q) return true;
    double observed = 0, expected = 0, variance = 0;
    std::size_t close = 0, comps = 0;
    const double near = 2 * tn_->sigma();
    for (std::size_t k = 0; k < count; ++k) {
      const std::size_t i = inlier_idx_[k];
      double rx, ry, raw[2];
      inlier_residual(true, A, b, i, rx, ry);
      if (!raw_residual(i, rx, ry, raw)) continue;
      // The prediction's offset from the rounded value in raw pixels: −J⁻¹·r.
      const double d[2] = {-raw[0], -raw[1]};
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

  // The inliers of a mask over the correspondences (RANSAC's) into inlier_idx_; returns their count.
  std::size_t gather_mask(Span<const std::uint8_t> mask) noexcept {
    std::size_t m = 0;
    for (std::size_t i = 0; i < mask.size(); ++i)
      if (mask[i]) inlier_idx_[m++] = static_cast<std::uint32_t>(i);
    return m;
  }

  // The inliers' values as they came (rounded ones rounded) and the model's prediction for them.
  void inlier_residual(bool quantised, const Eigen::Matrix2d& A, const Eigen::Vector2d& b, std::size_t i, double& rx,
                       double& ry) const noexcept {
    const double sx = double(rf_.src_x[i]), sy = double(rf_.src_y[i]);
    const double qx = double(quantised ? rdst_x_[i] : rf_.dst_x[i]), qy = double(quantised ? rdst_y_[i] : rf_.dst_y[i]);
    rx = qx - (A(0, 0) * sx + A(0, 1) * sy + b.x());
    ry = qy - (A(1, 0) * sx + A(1, 1) * sy + b.y());
  }

  // A level-frame residual r of correspondence i back in raw pixels, where the rounding happened:
  // J⁻¹·r with J the block's raw-pixel → level Jacobian. False where J is singular.
  bool raw_residual(std::size_t i, double rx, double ry, double (&raw)[2]) const noexcept {
    const S* j = rf_.jacobian_of(i);
    const double det = double(j[0] * j[3] - j[1] * j[2]);
    if (!(std::abs(det) > 1e-12)) return false;
    raw[0] = (double(j[3]) * rx - double(j[1]) * ry) / det;
    raw[1] = (-double(j[2]) * rx + double(j[0]) * ry) / det;
    return true;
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
          double rx, ry, raw[2];
          inlier_residual(quantised, A, b, i, rx, ry);
          if (!quantised) return k % 2 ? ry : rx;
          if (!raw_residual(i, rx, ry, raw)) return std::numeric_limits<double>::quiet_NaN();
          return raw[k % 2];
        },
        2 * count, dt,
        [&](int g, double d) {
          // Rounded values: the interval tables, one per grid σ (built for exactly this grid).
          if (quantised && tn_grid_.size() == std::size_t(EncoderNoiseEstimator::kGrid))
            return double(tn_grid_[std::size_t(g)].mass(float(d)));
          return noise.likelihood(d, noise.grid(g));
        });
  }

  // The clustered covariance (robust/clustered_covariance.hpp) of the inliers' residuals under m;
  // rounded values with their rounding error q²/12 + σ̂².
  Eigen::Matrix3d clustered_covariance(bool quantised, const GroundMotion& m, std::size_t count) noexcept {
    Eigen::Matrix2d Am;
    Eigen::Vector2d bm;
    m.affine(double(cam_.focal()), Am, bm);
    const double q = opt_.dequantise.quantum_px;
    const double round_sd = quantised ? std::sqrt(q * q / 12 + noise_rounded_.sigma_px() * noise_rounded_.sigma_px()) : 0.0;
    return cluster_cov_(count, m.theta, m.log_scale, quantised, round_sd, [&](std::size_t k) {
      ClusterDatum d;
      const std::size_t i = inlier_idx_[k];
      inlier_residual(quantised, Am, bm, i, d.rx, d.ry);
      d.sx = double(rf_.src_x[i]), d.sy = double(rf_.src_y[i]), d.w = double(rf_.weight[i]);
      d.tile = rf_.tile[i];
      if (quantised) {
        const S* j = rf_.jacobian_of(i);
        for (int c = 0; c < 4; ++c) d.j[c] = double(j[c]);
      }
      return d;
    });
  }

  void fill_pose(EgoMotionEstimate& e) const noexcept {
    e.x_m = x_;
    e.y_m = y_;
    e.yaw_rad = yaw_;
    e.yaw_sigma_rad = yaw_bias_.heading_sigma();
    e.gyro_bias_rps = bias_;
  }

  // What an interval with neither gyro nor vision may have turned, for the heading's σ.
  static constexpr double kUnobservedYawRateRps = 1.0;

  double gyro_increment_var(double dt) const noexcept {
    // Integrated white noise over dt: σ²·dt_sample·dt (variance of a mean of dt/dt_sample samples, times dt²).
    return gyro_var_ * std::max(gyro_dt_, 1e-4) * dt;
  }

  void initialise(double t) noexcept {
    have_prev_ = true;
    t_prev_ = t;
    frame_index_ = 1;
    R_wc_.setIdentity();
    bool stationary_bias = false, stationary_z = false;
    // Initial bias from a stationary stretch before the first frame, axis by axis: a hovering
    // multirotor rocks about x/y (no flat rate there) but does not yaw, and its z bias — the one
    // only the vision yaw could teach later, slowly, while the heading drifts — is known at once.
    if (opt_.initial_bias_from_stationary && !opt_.gyro_calibration.known() && gyro_.size() > 0) {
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
    if (opt_.gyro_calibration.known()) {
      bias_ = opt_.camera_R_gyro * opt_.gyro_calibration.bias_rps;
      attitude_filter_.start_with_bias_sigma(opt_.gyro_calibration.bias_sigma_rps);
      yaw_bias_.start_with_sigma(opt_.gyro_calibration.bias_sigma_rps);
    } else {
      attitude_filter_.start(stationary_bias);
      yaw_bias_.start(stationary_bias || stationary_z);
    }
    AttitudeSample as;
    if (attitude_.for_time(t, opt_.attitude.max_gap_s, as)) {
      R_wc_ = rotation_from_rpy(as.roll_rad, as.pitch_rad, 0.0) * opt_.attitude.body_R_camera;
      Eigen::Quaterniond fwd;  // an older sample is carried to the frame time with the gyro
      if (as.t_s < t - 1e-6 && gyro_.integrate(as.t_s, t, bias_, opt_.max_gyro_gap_s, fwd) == Status::ok)
        R_wc_ = R_wc_ * fwd.toRotationMatrix();
      R_wc_ = rot_z(-yaw_of(R_wc_)) * R_wc_;  // the estimate starts at yaw 0
    }
  }

  void copy_mask(Span<const std::uint8_t> mask) noexcept {
    for (std::size_t k = 0; k < mask.size(); ++k)
      if (mask[k]) field_inlier_[rf_.field_index[k]] = 1;
  }

  // The clustered covariance's tiles; the rectification labels each vector with its tile.
  static TileGrid tile_grid(const EgoMotionOptions& o) noexcept {
    return TileGrid(o.yaw.cluster_tile_px, o.camera.width_px, o.camera.height_px);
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
  AttitudeFilter attitude_filter_;
  YawBiasFilter yaw_bias_;
  StationaryDetector stationary_;
  RectifiedField<S> rf_;             // this frame's correspondences (pipeline/rectification.hpp)
  ClusteredCovariance cluster_cov_;  // robust/clustered_covariance.hpp
  RansacWorkspace ransac_ws_;
  std::vector<S> rdst_x_ = std::vector<S>(opt_.max_vectors), rdst_y_ = std::vector<S>(opt_.max_vectors);  // rounded dst, kept
  std::vector<std::uint8_t> field_inlier_ = std::vector<std::uint8_t>(opt_.max_vectors, 0);
  std::vector<TruncatedNormalMean> tn_grid_;  // interval tables, one per σ of the noise grid
  const TruncatedNormalMean* tn_ = nullptr;   // this frame's
  EncoderNoiseEstimator noise_rounded_ = rounded_noise(), noise_subpel_ = subpel_noise();
  TiltEvidence tilt_evidence_{opt_.plain_fit_guard.tilt_evidence};  // sub-pixel fields' tilt guard
  IntervalFit<S> interval_fit_;                                     // the rounded vectors' fit (robust/dequantise.hpp)
  std::vector<std::uint32_t> inlier_idx_ = std::vector<std::uint32_t>(opt_.max_vectors);
};

}  // namespace egoflow
