// Example 3 — feed your own gyro and range (core only).
//
// Your drivers deliver samples whenever they have them, typically from a callback or a thread.
// Hand each to the estimator with its time on the clock the camera frames use; add_gyro and
// add_range only buffer (any order between sensors, time order within one), and update() uses
// what covers the frame interval. Here the "drivers" are functions called by a simulated clock:
// a camera at 1.2 m over flat ground moving at 0.6 m/s along its image x while yawing at
// 0.2 rad/s, a 200-Hz gyro and a 20-Hz rangefinder. (The velocity reads a lateral 0.002 m/s: it is
// expressed in the heading at the interval's middle, the field's translation in the frame's.)
#include <cmath>
#include <cstdio>
#include <egoflow/core/pipeline/ego_motion.hpp>
#include <functional>
#include <vector>

constexpr double kHeight = 1.2, kSpeed = 0.6, kYawRate = 0.2, kFocal = 500, kFps = 30;

// A stand-in for your driver: calls `on_sample` for every sample due in [t0, t1).
void gyro_driver(double t0, double t1, const std::function<void(const egoflow::GyroSample&)>& on_sample) {
  for (double t = std::ceil(t0 * 200) / 200; t < t1; t += 1.0 / 200) on_sample({t, Eigen::Vector3d(0, 0, kYawRate)});
}
void range_driver(double t0, double t1, const std::function<void(const egoflow::RangeSample&)>& on_sample) {
  for (double t = std::ceil(t0 * 20) / 20; t < t1; t += 1.0 / 20) on_sample({t, kHeight, egoflow::RangeStatus::good});
}

int main() {
  egoflow::EgoMotionOptions opt;
  opt.camera.width_px = 640, opt.camera.height_px = 480, opt.camera.fps = kFps;
  opt.camera.fx = opt.camera.fy = kFocal, opt.camera.cx = 319.5, opt.camera.cy = 239.5;
  egoflow::EgoMotionEstimator<double> est(opt);

  // The field a camera sees between frames: where each block's content was one frame ago.
  const double dt = 1 / kFps, a = kYawRate * dt, shift_px = kSpeed * dt / kHeight * kFocal;
  std::vector<egoflow::MotionVector<double>> field;
  for (int row = 0; row < 30; ++row)
    for (int col = 0; col < 40; ++col) {
      egoflow::MotionVector<double> mv;
      mv.centre_px = {16.0 * col + 7.5, 16.0 * row + 7.5};
      const Eigen::Vector2d p = mv.centre_px - Eigen::Vector2d(319.5, 239.5);
      const Eigen::Vector2d prev(std::cos(a) * p.x() - std::sin(a) * p.y() + shift_px, std::sin(a) * p.x() + std::cos(a) * p.y());
      mv.displacement_px = prev - p;
      field.push_back(mv);
    }

  double speed = 0;
  int valid = 0;
  for (int k = 0; k <= 90; ++k) {
    const double t = k * dt;
    gyro_driver(t - dt, t + 0.01, [&](const egoflow::GyroSample& s) { est.add_gyro(s); });
    range_driver(t - dt, t + 1e-9, [&](const egoflow::RangeSample& s) { est.add_range(s); });
    const auto e = est.update(egoflow::MotionFieldView<double>(field.data(), field.size(), t));
    if (!e.valid) continue;  // the first frame, and until the range filter has a height
    ++valid;
    speed = e.velocity_mps.norm();
    if (k % 30 == 0)
      std::printf("t %.2f s: v (%+.3f, %+.3f) m/s, yaw rate %+.3f rad/s\n", t, e.velocity_mps.x(), e.velocity_mps.y(),
                  e.yaw_rate_rps);
  }
  std::printf("%d valid frames, last speed %.3f m/s (true %.3f)\n", valid, speed, kSpeed);
  return valid > 80 && std::abs(speed - kSpeed) < 0.01 ? 0 : 1;
}
