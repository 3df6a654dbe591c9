#pragma once
// Rotation helpers in the conventions of egoflow: camera x right, y down, z along the optical axis;
// world z down; attitude camera→world = Rz(yaw)·Ry(pitch)·Rx(roll).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "egoflow/core/constants.hpp"

namespace egoflow {

/// The heading of a camera→world rotation: the angle of its x axis in the world's x–y plane.
inline double yaw_of(const Eigen::Matrix3d& R) noexcept { return std::atan2(R(1, 0), R(0, 0)); }

inline Eigen::Matrix3d rot_x(double a) noexcept { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix(); }
inline Eigen::Matrix3d rot_y(double a) noexcept { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }
inline Eigen::Matrix3d rot_z(double a) noexcept { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }

/// camera→world from roll, pitch, yaw (ZYX).
inline Eigen::Matrix3d rotation_from_rpy(double roll, double pitch, double yaw) noexcept {
  return rot_z(yaw) * rot_y(pitch) * rot_x(roll);
}

/// Roll, pitch, yaw of a camera→world rotation (inverse of rotation_from_rpy).
inline Eigen::Vector3d rpy_from_rotation(const Eigen::Matrix3d& R) noexcept {
  const double pitch = std::asin(std::max(-1.0, std::min(1.0, -R(2, 0))));
  return {std::atan2(R(2, 1), R(2, 2)), pitch, yaw_of(R)};
}

/// SO(3) exponential of a rotation vector (Rodrigues), exact for small angles.
inline Eigen::Quaterniond so3_exp(const Eigen::Vector3d& w) noexcept {
  const double th = w.norm();
  if (th < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(th, w / th));
}

/// SO(3) logarithm (rotation vector).
inline Eigen::Vector3d so3_log(const Eigen::Quaterniond& q_in) noexcept {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2.0 * v;
  return 2.0 * std::atan2(s, q.w()) * v / s;
}

inline double wrap_angle(double a) noexcept {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0) a += 2.0 * kPi;
  return a - kPi;
}

}  // namespace egoflow
