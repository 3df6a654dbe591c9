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
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "egoflow/field/motion_field.hpp"
#include "egoflow/pipeline/camera.hpp"
#include "egoflow/pipeline/rotation.hpp"
#include "egoflow/pipeline/sensors.hpp"
#include "egoflow/robust/dequantise.hpp"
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
};

struct AttitudeOptions {
  /// σ of the attitude source's roll/pitch noise (its constant offset is estimated).
  double noise_rad = 0.002;
  double initial_bias_sigma_rps = 0.01;      ///< typical MEMS gyro turn-on bias
  double bias_walk_rps_per_sqrt_s = 1e-4;    ///< random walk of the x/y bias
  double offset_sigma_rad = 0.01;            ///< prior σ of the source's constant roll/pitch offset
  double offset_walk_rad_per_sqrt_s = 1e-4;
  double max_gap_s = 0.1;                    ///< attitude samples further from the frame time are not used
  /// Attitude source frame: camera = body · body_R_camera (identity: the source gives the camera's).
  Eigen::Matrix3d body_R_camera = Eigen::Matrix3d::Identity();
};

struct YawFusionOptions {
  bool estimate_bias = true;
  double initial_bias_sigma_rps = 0.01;
  double bias_walk_rps_per_sqrt_s = 2e-4;  ///< random walk of the z bias
  double min_inlier_ratio = 0.15;          ///< vision yaw used only from fits at least this good
  /// Floor on the per-frame σ of the vision yaw increment, a property of the vector source: the
  /// fit's covariance assumes independent residuals, but encoder vectors err together (2-px Pi
  /// vectors: ~1e-3 rad per frame against 2e-4 from the covariance). Other sources: scale with
  /// their quantum, floor_for_quantum(0.25) for quarter-pel decoder vectors.
  double vision_sigma_floor_rad = 1e-3;
  static constexpr double floor_for_quantum(double quantum_px) noexcept { return 1e-3 * quantum_px / 2.0; }
};

struct EgoMotionOptions {
  CameraModel<double> camera;
  MotionModel model = MotionModel::se2;
  RansacOptions ransac = default_ransac();
  RangeOptions range;
  AttitudeOptions attitude;
  YawFusionOptions yaw;
  Eigen::Matrix3d camera_R_gyro = Eigen::Matrix3d::Identity();  ///< gyro axes → camera axes
  double gyro_time_offset_s = 0.0;  ///< camera clock = gyro clock + offset
  double max_gyro_gap_s = 0.05;     ///< larger holes in the gyro stream make it stale
  double fixed_height_m = 0.0;      ///< > 0: use this height instead of the range sensor
  bool vision_height_rate = true;   ///< feed the field's scale change to the height filter as ḣ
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
  double vz_mps = 0;                                        ///< world z (down): climbing is negative
  double yaw_rate_rps = 0;                                  ///< fused
  double vision_yaw_rate_rps = 0;
  double gyro_yaw_rate_rps = 0;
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
};

namespace detail {
// An allocator whose value-less construct leaves the memory alone: resize() of a scratch buffer
// then does not write (and so does not make resident) pages a small field never uses.
template <class T>
struct UninitialisedAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = UninitialisedAllocator<U>;
  };
  UninitialisedAllocator() = default;
  template <class U>
  UninitialisedAllocator(const UninitialisedAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
template <class T>
using ScratchVector = std::vector<T, UninitialisedAllocator<T>>;
}  // namespace detail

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
      tn_ = TruncatedNormalMean(opt.dequantise.quantum_px, opt.dequantise.noise_sigma_px);
      jac_.resize(4 * opt.max_vectors);
      pack_.resize(kPack * opt.max_vectors);
      newton_.resize(kNewton * opt.max_vectors);
      inlier_idx_.resize(opt.max_vectors);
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

  bool add_attitude(const AttitudeSample& s) noexcept {
    return attitude_.push(s);
  }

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
    }
    // 2. attitude: propagate, then correct towards the source
    const Eigen::Matrix3d R_prev = R_wc_;
    Eigen::Matrix3d R_pred = R_wc_ * prev_q_cur.toRotationMatrix();
    const double yaw_pred = std::atan2(R_pred(1, 0), R_pred(0, 0));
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
        if (as.t_s < t_prev_ - 1e-6 &&
            gyro_.integrate(as.t_s, t_prev_, bias_, opt_.max_gyro_gap_s, back) == Status::ok)
          R_at = R_at * back.toRotationMatrix().transpose();
      }
      // The source's attitude with the current offset estimate removed.
      const double yaw_at = std::atan2(R_at(1, 0), R_at(0, 0));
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
    const double gyro_dyaw = wrap_angle(yaw_pred - std::atan2(R_prev(1, 0), R_prev(0, 0)));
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
    bool vision_ok = false;
    Status status = field ? Status::ok : no_field_reason;
    if (field && !height_ok) status = range_status == Status::ok ? Status::range_out_of_bounds : range_status;
    if (field && height_ok) {
      const double scale_pre = opt_.model == MotionModel::se2 ? h_cur / h_prev : 1.0;
      std::size_t n = 0;
      const bool quantised = is_rounded_field<Field>::value && tn_.ready();
      status = build_correspondences(*field, level_R_cam, prev_q_cur.toRotationMatrix(), S(scale_pre), n, quantised);
      if (status == Status::ok) {
        const Correspondences<S> corr{src_x_.data(), src_y_.data(), dst_x_.data(), dst_y_.data(),
                                      weight_.data(), n};
        e.vectors = n;
        const S f = cam_.focal();
        double h0 = h_prev, tx = 0, ty = 0, theta = 0, cxx = 0, cxy = 0, cyy = 0, th_var = 0, th_inflation = 1;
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
          TiltedGroundFit fit;
          const double tn = std::hypot(tx, ty);
          tilt_prior.direction = tn > 1e-9 ? Eigen::Vector2d(-ty / tn, tx / tn) : Eigen::Vector2d(1, 0);
          if (quantised) {
            if (dequantise_inliers(corr, r.inlier_mask, init, fit_scale, tilt, tilt_prior, fit)) e.flags |= flag_dequantised;
          } else if (tilt) {
            fit = fit_ground_motion(affine_moments(corr, r.inlier_mask.data()), double(f), init, fit_scale, true,
                                    tilt_prior, opt_.ground_tilt.iterations);
          }
          if (!fit.ok) return Refined{log_s, 0.0};
          tx = fit.motion.tx, ty = fit.motion.ty, theta = fit.motion.theta;
          if (tilt) {
            // θ's variance grows by what separating the tilt costs it; otherwise the covariance
            // stays RANSAC's (the one of the vectors as they came).
            th_inflation = fit.theta_variance_inflation;
            e.ground_tilt_rad = fit.motion.tilt;
            e.flags |= flag_ground_tilt;
          }
          return Refined{fit.motion.log_scale, fit_scale ? std::sqrt(std::max(0.0, fit.covariance(5, 5))) : 0.0};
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
                const double hdot = (std::log(scale_pre) + log_s) * h_mid / dt;  // ln(h₁/h₀)·h/Δt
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
        if (status == Status::ok) {
          const double k = h0 / (double(f) * dt);
          e.velocity_mps = Eigen::Vector2d(tx, ty) * k;
          e.velocity_cov << cxx, cxy, cxy, cyy;
          e.velocity_cov *= k * k;
          const double rel_h = h_cur > 0 ? h_sigma / h_cur : 0;
          e.velocity_cov += e.velocity_mps * e.velocity_mps.transpose() * rel_h * rel_h;
          eps = theta;
          vision_ok = true;
          // Yaw bias (one-state Kalman filter): ε = (b̂ − b)·Δt + noise.
          const double inlier_ratio = double(e.inliers) / double(std::max<std::size_t>(1, n));
          const double g_var = gyro_increment_var(dt);
          th_var = std::max(th_var, opt_.yaw.vision_sigma_floor_rad * opt_.yaw.vision_sigma_floor_rad) * th_inflation;
          if (gyro_ok && opt_.yaw.estimate_bias && inlier_ratio >= opt_.yaw.min_inlier_ratio) {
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
          eps *= w;
          e.quality = quality(true, inlier_ratio, std::sqrt(e.velocity_cov.trace()), opt_.quality_sigma_mps);
        }
      }
    }
    e.gyro_yaw_rate_rps = gyro_dyaw / dt;

    // 6. state update and integration
    R_wc_ = rot_z(eps) * R_pred;
    const double yaw_new = std::atan2(R_wc_(1, 0), R_wc_(0, 0));
    const double dyaw = wrap_angle(yaw_new - std::atan2(R_prev(1, 0), R_prev(0, 0)));  // fused Δψ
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
      R_wc_ = rot_z(-std::atan2(R_wc_(1, 0), R_wc_(0, 0))) * R_wc_;  // the estimate starts at yaw 0
    }
  }

  // Rectified correspondences in focal-scaled level coordinates: src = s·m_cur, dst = m_prev.
  template <class Field>
  Status build_correspondences(const Field& field, const Eigen::Matrix3d& level_R_cam,
                               const Eigen::Matrix3d& prev_R_cur, S scale_pre, std::size_t& n, bool with_jacobian) noexcept {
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
      ++n;
    }
    return Status::ok;
  }

  // The maximum-likelihood fit of GroundMotion to the rounded inliers' intervals by Newton's
  // method (robust/dequantise.hpp), from RANSAC's model, in raw pixels through each block's
  // Jacobian; the inliers are first packed contiguously (no gathers in the steps), and the dst
  // arrays are left dequantised (the height-rate refit reads them). The tilt has to be inside this
  // fit: with σ small against the step the interval means sit on the model's own predictions
  // wherever these are inside the interval, so a fit of them afterwards would return the model it
  // was given.
  bool dequantise_inliers(const Correspondences<S>& corr, Span<const std::uint8_t> mask, const GroundMotion& init,
                          bool fit_scale, bool fit_tilt, const TiltPrior& tilt_prior, TiltedGroundFit& result) noexcept {
    std::size_t k = 0;
    for (std::size_t i = 0; i < mask.size(); ++i) {
      if (!mask[i]) continue;
      const S* j = &jac_[4 * i];
      const S det = j[0] * j[3] - j[1] * j[2];
      if (!(std::abs(det) > S(1e-12))) continue;  // keeps its rounded value
      inlier_idx_[k] = static_cast<std::uint32_t>(i);
      float* q = &pack_[kPack * k];
      const float w = float(corr.w(i));
      const float i00 = float(j[3] / det), i01 = float(-j[1] / det), i10 = float(-j[2] / det), i11 = float(j[0] / det);
      q[0] = float(src_x_[i]), q[1] = float(src_y_[i]), q[2] = float(dst_x_[i]), q[3] = float(dst_y_[i]);
      q[4] = float(j[0]), q[5] = float(j[1]), q[6] = float(j[2]), q[7] = float(j[3]);
      q[8] = i00, q[9] = i01, q[10] = i10, q[11] = i11;
      // Weighted products of J⁻¹ for the curvature J⁻ᵀ·diag(κ)·J⁻¹ and the gradient J⁻ᵀ·c.
      q[12] = w * i00 * i00, q[13] = w * i00 * i01, q[14] = w * i01 * i01;
      q[15] = w * i10 * i10, q[16] = w * i10 * i11, q[17] = w * i11 * i11;
      q[18] = w * i00, q[19] = w * i01, q[20] = w * i10, q[21] = w * i11;
      ++k;
    }
    if (k < 6) return false;
    const double f = double(cam_.focal());
    const double sigma = opt_.dequantise.noise_sigma_px, sigma2 = sigma * sigma;
    const double prior = fit_tilt && tilt_prior.sigma_rad > 0 ? sigma2 / (tilt_prior.sigma_rad * tilt_prior.sigma_rad) : 0.0;
    const float kmin = float(std::clamp(opt_.dequantise.min_curvature, 1e-3, 1.0));
    GroundMotion m = init;
    // Start from the least-squares fit to the rounded values themselves: where no block is near a
    // rounding step the likelihood is flat and Newton keeps its start, which must then not be
    // one without the tilt (RANSAC's).
    if (fit_tilt) {
      const TiltedGroundFit ls =
          fit_ground_motion(affine_moments(corr, mask.data()), f, init, fit_scale, true, tilt_prior, opt_.ground_tilt.iterations);
      if (ls.ok) m = ls.motion;
    }
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Identity();
    const int iterations = std::max(1, opt_.dequantise.iterations);
    for (int it = 0; it < iterations; ++it) {
      Eigen::Matrix2d A;
      Eigen::Vector2d b;
      m.affine(f, A, b);
      const Affine2f af(A, b);
      // The steps before the last use every other inlier: where the rounding steps fall is
      // as clear in half of them, at half the cost.
      const bool last = it + 1 == iterations;
      const std::size_t stride = !last && k >= 64 ? 2 : 1;
      // In float whatever S is: coordinates centred on the optical axis (|p| < ~10³ px), sums
      // over thousands of points keep ~1e-6 relative, far below what the step needs.
      // Two loops: the per-point terms (table look-ups, not vectorisable) into structure-of-
      // arrays scratch, then their 24 moments with lane-wise partial sums (vectorisable without
      // reassociating float additions).
      const std::size_t cap = newton_.size() / kNewton;
      float* const px = newton_.data();
      float *const py = px + cap, *const p00 = py + cap, *const p01 = p00 + cap, *const p11 = p01 + cap;
      float *const pgx = p11 + cap, *const pgy = pgx + cap;
      std::size_t cnt = 0;
      for (std::size_t t = 0; t < k; t += stride, ++cnt) {
        const float* q = &pack_[kPack * t];
        const float ex = af.a00 * q[0] + af.a01 * q[1] + af.bx - q[2], ey = af.a10 * q[0] + af.a11 * q[1] + af.by - q[3];
        // δ = J⁻¹·e: the prediction's offset from the rounded value in raw pixels, where the
        // rounding happened; gradient J⁻ᵀ·c and curvature J⁻ᵀ·diag(κ)·J⁻¹ back in level units.
        const float dx = q[8] * ex + q[9] * ey, dy = q[10] * ex + q[11] * ey;
        float cx, kx, cy, ky;
        tn_.moments(dx, cx, kx);
        tn_.moments(dy, cy, ky);
        kx = std::max(kx, kmin), ky = std::max(ky, kmin);
        if (last) {
          // The dequantised dst (interval means) for the height-rate refit, at the model this
          // last step starts from.
          const float zx = dx + cx, zy = dy + cy;
          dst_x_[inlier_idx_[t]] = S(q[2] + q[4] * zx + q[5] * zy);
          dst_y_[inlier_idx_[t]] = S(q[3] + q[6] * zx + q[7] * zy);
        }
        px[cnt] = q[0], py[cnt] = q[1];
        pgx[cnt] = cx * q[18] + cy * q[20], pgy[cnt] = cx * q[19] + cy * q[21];
        p00[cnt] = kx * q[12] + ky * q[15];
        p01[cnt] = kx * q[13] + ky * q[16];
        p11[cnt] = kx * q[14] + ky * q[17];
      }
      constexpr std::size_t L = 8;
      float part[24][L] = {};
      auto add = [&](std::size_t i, std::size_t j) {
        const float sx = px[i], sy = py[i], xx = sx * sx, xy = sx * sy, yy = sy * sy;
        const float m0 = p00[i], m1 = p01[i], m2 = p11[i], g0 = pgx[i], g1 = pgy[i];
        part[0][j] += m0 * xx, part[1][j] += m0 * xy, part[2][j] += m0 * sx, part[3][j] += m0 * yy, part[4][j] += m0 * sy, part[5][j] += m0;
        part[6][j] += m1 * xx, part[7][j] += m1 * xy, part[8][j] += m1 * sx, part[9][j] += m1 * yy, part[10][j] += m1 * sy, part[11][j] += m1;
        part[12][j] += m2 * xx, part[13][j] += m2 * xy, part[14][j] += m2 * sx, part[15][j] += m2 * yy, part[16][j] += m2 * sy, part[17][j] += m2;
        part[18][j] += g0 * sx, part[19][j] += g0 * sy, part[20][j] += g0, part[21][j] += g1 * sx, part[22][j] += g1 * sy, part[23][j] += g1;
      };
      std::size_t i = 0;
      for (; i + L <= cnt; i += L)
        for (std::size_t j = 0; j < L; ++j) add(i + j, j);
      for (std::size_t j = 0; i < cnt; ++i, ++j) add(i, j);
      float acc[24];
      for (int r = 0; r < 24; ++r) {
        acc[r] = 0;
        for (std::size_t j = 0; j < L; ++j) acc[r] += part[r][j];
      }
      CurvatureMoments cm;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 6; ++c) cm.m[r][c] = double(acc[6 * r + c]);
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 3; ++c) cm.g[r][c] = double(acc[18 + 3 * r + c]);
      if (!ground_motion_newton_step(cm, f, fit_scale, fit_tilt, prior / double(stride), tilt_prior, m, H)) return false;
    }
    result = ground_motion_result(m, H, fit_scale, fit_tilt, sigma2, tilt_prior.direction);
    return result.ok;
  }

  struct Affine2f {
    float a00, a01, a10, a11, bx, by;
    Affine2f(const Eigen::Matrix2d& A, const Eigen::Vector2d& b) noexcept
        : a00(float(A(0, 0))), a01(float(A(0, 1))), a10(float(A(1, 0))), a11(float(A(1, 1))), bx(float(b.x())), by(float(b.y())) {}
  };

  void copy_mask(Span<const std::uint8_t> mask) noexcept {
    for (std::size_t k = 0; k < mask.size(); ++k)
      if (mask[k]) field_inlier_[index_of_[k]] = 1;
  }

  EgoMotionOptions opt_;
  CameraModel<S> cam_;
  GyroBuffer gyro_;
  HeightFilter height_;
  AttitudeBuffer attitude_;
  std::vector<S> src_x_, src_y_, dst_x_, dst_y_, weight_;
  std::vector<std::uint32_t> index_of_ = std::vector<std::uint32_t>(opt_.max_vectors);
  std::vector<std::uint8_t> field_inlier_ = std::vector<std::uint8_t>(opt_.max_vectors, 0);
  RansacWorkspace ransac_ws_;
  TruncatedNormalMean tn_;
  std::vector<S> jac_;   // per correspondence: d dst / d raw px (row-major 2×2)
  // Per packed inlier: src, rounded dst, J, J⁻¹, w·(J⁻¹ products), w·J⁻¹.
  static constexpr std::size_t kPack = 22;
  detail::ScratchVector<float> pack_;
  static constexpr std::size_t kNewton = 7;  // per point of a Newton pass, SoA: x, y, m00, m01, m11, g_x, g_y
  detail::ScratchVector<float> newton_;
  std::vector<std::uint32_t> inlier_idx_;

};

}  // namespace egoflow
