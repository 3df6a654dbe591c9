#pragma once
// What the ego-motion sensor says per frame pair: EgoMotionEstimate with its Status and flags.
// Apart from the estimator (pipeline/ego_motion.hpp), so that what only carries estimates — the
// runtime's sinks, the estimate CSV, MAVLink — does not pull in the estimator. Eigen only.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>

#include "egoflow/core/status.hpp"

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
  flag_range_held = 1u << 5,          ///< last range reading older than 0.25 s (held)
  flag_dequantised = 1u << 6,         ///< rounded vectors fitted as their intervals (DequantiseOptions)
  flag_ground_tilt = 1u << 7,         ///< yaw and translation from the fit with the ground's tilt (TiltedGroundOptions)
  flag_plain_fit = 1u << 8,   ///< the interval/tilt fit was not supported by the data: plain least squares (PlainFitGuardOptions)
  flag_stationary = 1u << 9,  ///< field, gyro and range agree the vehicle is still: velocity held at 0 (StationaryOptions)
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
  /// σ of yaw_rad's error: the gyro's and the vision's noise and the bias's and the vision's
  /// systematic errors' uncertainty, carried coherently (YawBiasFilter); it only grows.
  double yaw_sigma_rad = 0;
  double roll_rad = 0, pitch_rad = 0;  ///< attitude used for rectification
  Eigen::Vector3d gyro_bias_rps = Eigen::Vector3d::Zero();
  /// The ground's normal in the level frame as the field sees it: (Δpitch, −Δroll) for an attitude
  /// estimate off by (Δroll, Δpitch), or the slope; only its component across the translation is
  /// fitted (zero unless flag_ground_tilt).
  Eigen::Vector2d ground_tilt_rad = Eigen::Vector2d::Zero();
  double encoder_sigma_px = 0;  ///< the encoder's vector error as learnt so far (EncoderNoiseEstimator)
  double outlier_share = 0;     ///< its broad component's share among RANSAC's inliers
};

}  // namespace egoflow
