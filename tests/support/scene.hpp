#pragma once
// Analytic flights over flat ground for tests: exact motion-vector fields (optionally rounded and
// corrupted like the Pi encoder's), exact body rates, range and attitude, from a pose function.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/core/geometry/rotation.hpp"

namespace egoflow::testing {

/// Camera pose at time t: centre (world, z down, so z = −height) and roll, pitch, yaw.
struct Pose {
  Eigen::Vector3d centre_w = Eigen::Vector3d(0, 0, -1);
  double roll = 0, pitch = 0, yaw = 0;
  Eigen::Matrix3d R() const { return rotation_from_rpy(roll, pitch, yaw); }
  double height() const { return -centre_w.z(); }
};
using Trajectory = std::function<Pose(double)>;

/// A w×h camera, focal f, principal point at the image centre, radial distortion k1.
inline CameraModel<double> pinhole_camera(int w, int h, double f, double k1 = 0, double fps = 30) {
  CameraModel<double> c;
  c.width_px = w;
  c.height_px = h;
  c.fx = c.fy = f;
  c.cx = 0.5 * w - 0.5;
  c.cy = 0.5 * h - 0.5;
  c.k1 = k1;
  c.fps = fps;
  return c;
}

inline CameraModel<double> test_camera() {
  CameraModel<double> c;
  c.width_px = c.height_px = 480;
  c.fx = c.fy = 530;
  c.cx = c.cy = 239.5;
  c.fps = 30;
  return c;
}

/// Body angular rate (camera frame) at t from the pose derivative: vee(Rᵀ·Ṙ), central difference.
inline Eigen::Vector3d body_rate(const Trajectory& traj, double t) {
  const double h = 1e-5;
  return so3_log(Eigen::Quaterniond(traj(t - h).R().transpose() * traj(t + h).R())) / (2 * h);
}

struct FieldOptions {
  double quantum_px = 0;  ///< 2: round like the Pi encoder
  double noise_px = 0;
  double outlier_ratio = 0;
  std::uint64_t seed = 1;
};

/// The field of frame (t_prev → t_cur): for each 16×16 block of the current frame the vector to
/// where its ground point is seen in the previous frame.
inline std::vector<MotionVector<double>> render_field(const Trajectory& traj, const CameraModel<double>& cam, double t_prev,
                                                      double t_cur, const FieldOptions& fo = {}) {
  std::mt19937_64 rng(fo.seed);
  std::normal_distribution<double> noise(0, 1);
  std::uniform_real_distribution<double> unif(-1, 1);
  const Pose a = traj(t_prev), b = traj(t_cur);
  const Eigen::Matrix3d Ra = a.R(), Rb = b.R();
  std::vector<MotionVector<double>> f;
  for (int r = 0; r < cam.height_px / 16; ++r)
    for (int c = 0; c < cam.width_px / 16; ++c) {
      MotionVector<double> mv;
      mv.centre_px = {16.0 * c + 7.5, 16.0 * r + 7.5};
      const Eigen::Vector2d n = cam.undistort(mv.centre_px);
      const Eigen::Vector3d ray = Rb * Eigen::Vector3d(n.x(), n.y(), 1);
      const double s = -b.centre_w.z() / ray.z();
      const Eigen::Vector3d X = b.centre_w + s * ray;
      const Eigen::Vector3d xa = Ra.transpose() * (X - a.centre_w);
      const Eigen::Vector2d pa = cam.project(Eigen::Vector2d(xa.x() / xa.z(), xa.y() / xa.z()));
      Eigen::Vector2d d = pa - mv.centre_px;
      if (fo.noise_px > 0) d += fo.noise_px * Eigen::Vector2d(noise(rng), noise(rng));
      if (fo.outlier_ratio > 0 && 0.5 * (unif(rng) + 1) < fo.outlier_ratio) d = 64 * Eigen::Vector2d(unif(rng), unif(rng));
      if (fo.quantum_px > 0) d = (d / fo.quantum_px).array().round().matrix() * fo.quantum_px;
      mv.displacement_px = d;
      f.push_back(mv);
    }
  return f;
}

/// A field of the 480×480 test camera (one vector per block, row-major) in the raspivid layout:
/// whole-pixel records, clamped to int8, with a non-zero SAD (all zero is the Pi's I-frame
/// signature, which the estimator bridges).
template <class S>
std::vector<std::uint8_t> inline_records(const std::vector<MotionVector<S>>& f, const InlineVectorLayout& layout) {
  std::vector<std::uint8_t> rec(layout.bytes_per_frame(), 0);
  const auto cols = std::size_t(layout.mb_cols());
  for (std::size_t i = 0; i < f.size(); ++i) {
    std::uint8_t* b = &rec[((i / cols) * std::size_t(layout.stride_records()) + i % cols) * InlineVectorLayout::record_bytes];
    b[0] = std::uint8_t(std::int8_t(std::lround(std::clamp(double(f[i].displacement_px.x()), -128.0, 127.0))));
    b[1] = std::uint8_t(std::int8_t(std::lround(std::clamp(double(f[i].displacement_px.y()), -128.0, 127.0))));
    b[2] = 0x40;
  }
  return rec;
}

/// Mean velocity over (t_prev, t_cur), the chord over the interval, in the heading at the
/// interval's middle (yaw_prev + Δψ/2): the estimator's convention.
inline Eigen::Vector2d true_velocity(const Trajectory& traj, double t_prev, double t_cur) {
  const Pose a = traj(t_prev), b = traj(t_cur);
  const Eigen::Vector3d d = (b.centre_w - a.centre_w) / (t_cur - t_prev);
  return (rot_z(-(a.yaw + 0.5 * wrap_angle(b.yaw - a.yaw))) * d).head<2>();
}

}  // namespace egoflow::testing
