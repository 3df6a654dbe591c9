#pragma once
// Flies an analytic trajectory through EgoMotionEstimator: gyro at 200 Hz, range at 10 Hz,
// attitude at 50 Hz, frames at 30 Hz, all fed causally as a live program would.
#include <cmath>
#include <vector>

#include "egoflow/core/pipeline/ego_motion.hpp"
#include "support/scene.hpp"

namespace egoflow::testing {

struct FlightOptions {
  double seconds = 2.0;
  bool gyro = true, range = true, attitude = false;
  Eigen::Vector2d attitude_offset_rad = Eigen::Vector2d::Zero();  ///< constant roll/pitch error of the source
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  double gyro_noise_rps = 0;
  FieldOptions field;
  std::vector<int> drop_frames;   ///< frame indices that never arrive
  bool inline_records = false;    ///< deliver the field in the raspivid layout (whole-pixel records)
  std::vector<int> intra_frames;  ///< with inline_records: these frames come as the Pi's I-frames (all zero)
  /// The field reads the yaw increment (1 + this) times its size: each vector's previous-frame
  /// end turned about the image centre by this share of the true increment (issue 27's spins
  /// read 0.1–1.4 % slow: −0.001 … −0.014).
  double vision_yaw_scale_error = 0;
  /// And by Δψ·(kₓ·vₓ/h + k_y·v_y/h) more, k in s, v the true velocity in the interval's heading,
  /// h the true height (issue 27: a real flight's fields read k ≈ (+0.03, −0.15) s).
  Eigen::Vector2d vision_yaw_coupling_s = Eigen::Vector2d::Zero();
};

struct Flight {
  std::vector<EgoMotionEstimate> est;
  std::vector<Eigen::Vector2d> v_true;
  std::vector<double> yaw_rate_true;
};

template <class S>
Flight fly(const Trajectory& traj, EgoMotionOptions opt, const FlightOptions& fl) {
  opt.camera = test_camera();
  EgoMotionEstimator<S> est(opt);
  std::mt19937_64 rng(fl.field.seed + 99);
  std::normal_distribution<double> noise(0, 1);
  double tg = -0.5, tr = -0.5, ta = -0.5;
  Flight out;
  const int frames = int(std::round(fl.seconds * 30));
  double t_prev = 0;
  bool have_prev = false;
  for (int k = 0; k <= frames; ++k) {
    const double t = k / 30.0;
    if (std::find(fl.drop_frames.begin(), fl.drop_frames.end(), k) != fl.drop_frames.end()) continue;
    for (; fl.gyro && tg <= t + 0.02; tg += 0.005)
      est.add_gyro(
          {tg, body_rate(traj, tg) + fl.gyro_bias + fl.gyro_noise_rps * Eigen::Vector3d(noise(rng), noise(rng), noise(rng))});
    for (; fl.attitude && ta <= t; ta += 0.02)
      est.add_attitude({ta, traj(ta).roll + fl.attitude_offset_rad.x(), traj(ta).pitch + fl.attitude_offset_rad.y()});
    for (; fl.range && tr <= t; tr += 0.1) {
      const Pose p = traj(tr);
      const double cos_tilt = std::cos(p.roll) * std::cos(p.pitch);
      est.add_range({tr, p.height() / cos_tilt, RangeStatus::good});
    }
    if (!have_prev) {
      est.update_without_field(t, Status::first_frame);
      have_prev = true;
      t_prev = t;
      continue;
    }
    FieldOptions fo = fl.field;
    fo.seed = fl.field.seed + std::uint64_t(k);
    auto f = render_field(traj, test_camera(), t_prev, t, fo);
    if (fl.vision_yaw_scale_error != 0 || !fl.vision_yaw_coupling_s.isZero()) {
      const Eigen::Vector2d vh = true_velocity(traj, t_prev, t) / traj(t_prev).height();
      const double a =
          (fl.vision_yaw_scale_error + fl.vision_yaw_coupling_s.dot(vh)) * wrap_angle(traj(t).yaw - traj(t_prev).yaw);
      const Eigen::Vector2d c(test_camera().cx, test_camera().cy);
      const Eigen::Matrix2d R = Eigen::Rotation2Dd(a).toRotationMatrix();
      for (auto& v : f) v.displacement_px = c + R * (v.previous_px() - c) - v.centre_px;
    }
    std::vector<MotionVector<S>> fs(f.size());
    for (std::size_t i = 0; i < f.size(); ++i) {
      fs[i].centre_px = f[i].centre_px.cast<S>();
      fs[i].displacement_px = f[i].displacement_px.cast<S>();
    }
    if (fl.inline_records) {
      const InlineVectorLayout layout = InlineVectorLayout::h264(480, 480);
      std::vector<std::uint8_t> rec = inline_records(f, layout);
      if (std::find(fl.intra_frames.begin(), fl.intra_frames.end(), k) != fl.intra_frames.end())
        std::fill(rec.begin(), rec.end(), 0);
      out.est.push_back(est.update(InlineVectorFieldView<S>(rec.data(), layout, t)));
    } else {
      out.est.push_back(est.update(MotionFieldView<S>(fs.data(), fs.size(), t)));
    }
    out.v_true.push_back(true_velocity(traj, t_prev, t));
    out.yaw_rate_true.push_back(wrap_angle(traj(t).yaw - traj(t_prev).yaw) / (t - t_prev));
    t_prev = t;
  }
  return out;
}

}  // namespace egoflow::testing
