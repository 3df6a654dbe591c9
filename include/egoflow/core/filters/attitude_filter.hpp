#pragma once
// Roll/pitch of the camera from the gyro, corrected towards an attitude source (an autopilot's
// roll/pitch): an error-state Kalman filter on x = (δθ, δb, δo), 6 states — the tilt error δθ and
// the x/y gyro bias error δb in the camera frame (R_true = R̂·exp(δθ), b_true = b̂ + δb), and the
// source's constant roll/pitch offset o. The paper levels the field with the autopilot's attitude
// as given; here the source's offset and the gyro's x/y bias are estimated with it.
//
// Over an interval δθ' = qᵀ·δθ − δb·Δt (q the gyro increment): a tilt error is fixed in the world
// and turns in the body frame as the vehicle yaws, while the source's offset is fixed in the
// heading frame (≈ the body's), so err = log(R̂ᵀ·R_source) ≈ δθ + o. Without the offset state a
// yawing vehicle would take the offset for a gyro bias of ω_z × o (0.005 rad/s for 0.5° at 0.6 rad/s).
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "egoflow/core/geometry/rotation.hpp"
#include "egoflow/core/sensors/samples.hpp"

namespace egoflow {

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

/// The filter's covariance and the source's offset; the rotation and the bias it corrects belong
/// to the caller (the bias's z component is the yaw-bias filter's).
class AttitudeFilter {
 public:
  using Matrix6 = Eigen::Matrix<double, 6, 6>;
  using Vector6 = Eigen::Matrix<double, 6, 1>;

  explicit AttitudeFilter(const AttitudeOptions& opt = {}) noexcept : opt_(opt) {}
  const AttitudeOptions& options() const noexcept { return opt_; }

  /// At the first frame. A stationary start knows the x/y bias to the noise of the mean (a tenth
  /// of the turn-on σ); the first source tilt is truth + offset, so δθ and o start anti-correlated.
  void start(bool bias_known) noexcept {
    start_with_bias_sigma(bias_known ? 0.1 * opt_.initial_bias_sigma_rps : opt_.initial_bias_sigma_rps);
  }
  /// At the first frame, the x/y bias known to b_sigma (a gyro calibration, GyroCalibration).
  void start_with_bias_sigma(double b_sigma) noexcept {
    const double n2 = opt_.noise_rad * opt_.noise_rad, b2 = b_sigma * b_sigma;
    const double o2 = opt_.offset_sigma_rad * opt_.offset_sigma_rad;
    P_ = (Vector6() << n2 + o2, n2 + o2, b2, b2, o2, o2).finished().asDiagonal();
    P_(0, 4) = P_(4, 0) = -o2;
    P_(1, 5) = P_(5, 1) = -o2;
    offset_.setZero();
  }

  /// Propagates the covariance over an interval with gyro increment prev_R_cur;
  /// gyro_density2: the gyro's white-noise density² (rad²/s).
  void predict(const Eigen::Matrix3d& prev_R_cur, double dt, double gyro_density2) noexcept {
    const double qb = opt_.bias_walk_rps_per_sqrt_s * opt_.bias_walk_rps_per_sqrt_s;
    const double qo = opt_.offset_walk_rad_per_sqrt_s * opt_.offset_walk_rad_per_sqrt_s;
    Matrix6 F = Matrix6::Identity();
    F.topLeftCorner<2, 2>() = prev_R_cur.transpose().topLeftCorner<2, 2>();
    F.block<2, 2>(0, 2) = -dt * Eigen::Matrix2d::Identity();
    P_ = F * P_ * F.transpose();
    P_.diagonal() += (Vector6() << gyro_density2 * dt, gyro_density2 * dt, qb * dt, qb * dt, qo * dt, qo * dt).finished();
  }

  /// Corrects world_R_cam (the estimate at the frame) with a source sample; world_R_at is the
  /// estimate carried to the sample's own time. The x/y bias is corrected only where the gyro was
  /// integrated over the interval (bias_observable).
  void correct(const Eigen::Matrix3d& world_R_at, const AttitudeSample& sample, Eigen::Matrix3d& world_R_cam,
               Eigen::Vector3d& gyro_bias, bool bias_observable) noexcept {
    // The source's attitude with the current offset estimate removed.
    const double yaw_at = yaw_of(world_R_at);
    const Eigen::Matrix3d R_src =
        rotation_from_rpy(sample.roll_rad - offset_.x(), sample.pitch_rad - offset_.y(), yaw_at) * opt_.body_R_camera;
    const Eigen::Vector3d err = so3_log(Eigen::Quaterniond(world_R_at.transpose() * R_src));
    Eigen::Matrix<double, 2, 6> H = Eigen::Matrix<double, 2, 6>::Zero();
    H.leftCols<2>().setIdentity();
    H.rightCols<2>().setIdentity();
    const double r = opt_.noise_rad * opt_.noise_rad;
    const Eigen::Matrix2d Sm = H * P_ * H.transpose() + r * Eigen::Matrix2d::Identity();
    const Eigen::Matrix<double, 6, 2> K = P_ * H.transpose() * Sm.inverse();
    const Vector6 dx = K * err.head<2>();
    P_ -= K * H * P_;
    world_R_cam = world_R_cam * so3_exp(Eigen::Vector3d(dx(0), dx(1), 0.0)).toRotationMatrix();
    if (bias_observable) gyro_bias.head<2>() += dx.segment<2>(2);
    offset_ += dx.tail<2>();
  }

  /// Mean variance of the tilt error (rad²): what the filter does not know of the tilt.
  double tilt_variance() const noexcept { return 0.5 * (P_(0, 0) + P_(1, 1)); }
  /// Variance of the x (axis 0) or y (1) gyro bias (rad²/s²).
  double bias_variance(int axis) const noexcept { return P_(2 + axis, 2 + axis); }
  /// The source's roll/pitch offset as estimated (rad).
  const Eigen::Vector2d& source_offset_rad() const noexcept { return offset_; }
  const Matrix6& covariance() const noexcept { return P_; }

 private:
  AttitudeOptions opt_;
  Matrix6 P_ = Matrix6::Identity();
  Eigen::Vector2d offset_ = Eigen::Vector2d::Zero();
};

}  // namespace egoflow
