// The real world's effects in `egoflow sim` (issue 27), each against the same flight without it:
// what each does to the estimate. One 6-s flight of circles (0.6 m/s at 0.8 m, heading along the
// circle: yaw rate and speed together, as the motion-coupled yaw errors of real flights need)
// over procedural ground with an exact gyro, 320×240 at 30 fps, replayed through the H.264
// source (sub-pixel: small effects show).
#include <catch2/catch.hpp>
#include <cmath>

#include "egoflow/ffmpeg/replay_source.hpp"
#include "egoflow/recorded/recording.hpp"
#include "egoflow/sim/simulator.hpp"
#include "support/recording_writer.hpp"
#include "support/replay_score.hpp"

using namespace egoflow;

namespace {

constexpr double kDeg = M_PI / 180;

sim::SimOptions base_options(const std::string& name) {
  const std::string base = testing::make_temp_dir(name);
  recorded::write_camera_yaml(base + "/cam.yaml", testing::pinhole_camera(320, 240, 300));
  sim::SimOptions o;
  o.out_dir = base + "/rec";
  o.camera_path = base + "/cam.yaml";
  o.preset = "circles";
  o.seconds = 6;
  o.seed = 21;
  o.x264_preset = "fast";
  o.ground.texel_m = 0.003;
  o.sensors.gyro_bias_sigma_rps = 0;
  o.sensors.gyro_noise_rps = 0;
  return o;
}

struct Outcome {
  sim::SimSummary sim;
  scoring::Score score;
  double vision_yaw_error_dps = 0;                            ///< mean of vision_yaw_rate − the true rate, valid pairs
  double heading_error_deg = 0;                               ///< final integrated yaw − the true yaw turned
  double speed_ratio = 0;                                     ///< Σ|v_est| / Σ|v_true| over valid pairs
  Eigen::Vector3d bias_rps = Eigen::Vector3d::Zero();         ///< learnt at the end
  Eigen::Vector2d ground_tilt_rad = Eigen::Vector2d::Zero();  ///< mean over valid pairs
  std::size_t valid = 0, pairs = 0;
};

Outcome fly(const sim::SimOptions& o, runtime::ReplayOptions ro = {}) {
  Outcome out;
  out.sim = sim::simulate(o);
  ro.source = "h264";
  ro.sources = runtime::registry_with({ffmpeg::add_sources});
  std::vector<EgoMotionEstimate> est;
  std::vector<scoring::EstimateRow> rows;
  runtime::replay(o.out_dir, ro, [&](const EgoMotionEstimate& e) {
    est.push_back(e);
    rows.push_back({e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.valid});
  });
  const auto truth = recorded::read_truth(o.out_dir + "/truth.csv");
  out.score = scoring::score(truth, rows);
  REQUIRE(truth.size() == est.size() + 1);
  double yaw_true = 0, vis = 0, s_est = 0, s_true = 0;
  for (std::size_t i = 0; i < est.size(); ++i) {
    const auto &a = truth[i], &b = truth[i + 1];
    const double dt = b.t_s - a.t_s, dpsi = wrap_angle(b.yaw_rad - a.yaw_rad);
    yaw_true += dpsi;
    ++out.pairs;
    if (!est[i].valid) continue;
    ++out.valid;
    vis += est[i].vision_yaw_rate_rps - dpsi / dt;
    s_est += est[i].velocity_mps.norm();
    s_true += std::hypot(b.x_m - a.x_m, b.y_m - a.y_m) / dt;
    out.ground_tilt_rad += est[i].ground_tilt_rad;
  }
  out.vision_yaw_error_dps = vis / double(std::max<std::size_t>(1, out.valid)) / kDeg;
  out.heading_error_deg = (est.back().yaw_rad - yaw_true) / kDeg;
  out.speed_ratio = s_est / s_true;
  out.bias_rps = est.back().gyro_bias_rps;
  out.ground_tilt_rad /= double(std::max<std::size_t>(1, out.valid));
  return out;
}

void report(const char* what, const Outcome& r) {
  UNSCOPED_INFO(what << ": vision yaw " << r.vision_yaw_error_dps << " deg/s off, heading " << r.heading_error_deg
                     << " deg, speed ratio " << r.speed_ratio << ", mean velocity error " << r.score.mean_velocity_error_mps
                     << " m/s, bias " << r.bias_rps.transpose() / kDeg << " deg/s, tilt " << r.ground_tilt_rad.transpose()
                     << " rad, valid " << r.valid << "/" << r.pairs);
}

const Outcome& baseline() {
  static const Outcome b = fly(base_options("rw_base"));
  return b;
}

}  // namespace

TEST_CASE("the baseline flight: exact gyro, global shutter, true calibration", "[sim][real_world]") {
  const Outcome& b = baseline();
  report("baseline", b);
  CHECK(b.valid == b.pairs);
  CHECK(b.score.mean_velocity_error_mps < 0.01);
  CHECK(std::abs(b.heading_error_deg) < 0.5);
  CHECK(b.speed_ratio == Approx(1.0).margin(0.01));
}

// Rows exposed one after another see the camera at different times: over a translation along x
// the image is sheared, and across the translation the fit reads that shear as the ground's tilt
// (measured: ±0.002–0.003 rad, the sign with the row order; the vision yaw moves by +0.02 /
// −0.04 °/s, the tilt takes most of it).
TEST_CASE("a rolling shutter reads as a tilt across the translation, its sign with the row order", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_rs_down");
  o.render.readout_s = 0.030;
  const Outcome down = fly(o);
  o = base_options("rw_rs_up");
  o.render.readout_s = 0.030;
  o.render.bottom_up = true;
  const Outcome up = fly(o);
  report("baseline", baseline());
  report("rolling shutter, top down", down);
  report("rolling shutter, bottom up", up);
  CHECK(std::abs(baseline().ground_tilt_rad.y()) < 0.0005);
  CHECK(down.ground_tilt_rad.y() > 0.001);
  CHECK(up.ground_tilt_rad.y() < -0.001);
  const double d_down = down.vision_yaw_error_dps - baseline().vision_yaw_error_dps;
  const double d_up = up.vision_yaw_error_dps - baseline().vision_yaw_error_dps;
  CHECK(d_down * d_up < 0);
}

TEST_CASE("a camera-gyro time offset: the rotation is removed at the wrong time until replay is told", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_offset");
  o.preset = "flight";  // yaw turns that start and stop: a time offset shows where the rate changes
  o.sensors.gyro_time_offset_s = 0.015;
  const Outcome off = fly(o);
  runtime::ReplayOptions told;
  told.estimator.gyro_time_offset_s = 0.015;
  o.out_dir += "_told";
  const Outcome fixed = fly(o, told);
  report("offset 15 ms, replay not told", off);
  report("offset 15 ms, replay told", fixed);
  CHECK(off.score.yaw_rate_rms_dps > 1.5 * fixed.score.yaw_rate_rms_dps);
  CHECK(off.score.mean_velocity_error_mps > fixed.score.mean_velocity_error_mps);
}

TEST_CASE("a focal length 3 % too long in camera.yaml reads every speed 3 % slow", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_focal");
  o.calibration_error.focal_rel = 0.03;
  const Outcome r = fly(o);
  report("focal +3 %", r);
  CHECK(recorded::read_camera_yaml(o.out_dir + "/camera.yaml").fx == Approx(309.0));
  CHECK(r.speed_ratio / baseline().speed_ratio == Approx(1 / 1.03).margin(0.006));
}

TEST_CASE("a gyro scale error goes into the heading: the fusion takes it for the vision's", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_scale");
  o.sensors.gyro_scale_error = 0.02;
  const Outcome r = fly(o);
  report("gyro scale +2 %", r);
  const auto truth = recorded::read_truth(o.out_dir + "/truth.csv");
  double turned = 0;
  for (std::size_t i = 1; i < truth.size(); ++i) turned += wrap_angle(truth[i].yaw_rad - truth[i - 1].yaw_rad);
  // The gyro turns 2 % too far; the vision, fused, gives back part of it.
  const double gyro_excess_deg = 0.02 * turned / kDeg;
  CHECK(r.heading_error_deg > 0.3 * gyro_excess_deg);
  CHECK(r.heading_error_deg < 1.1 * gyro_excess_deg);
}

// The walk and drift here are ~15× what the L3GD20H's temperature coefficient gives (the filter's
// default walk, YawFusionOptions::bias_walk_rps_per_sqrt_s): a gyro known to drift that fast is
// told so. With the default walk the learnt bias lags by 0.108 °/s at the end.
TEST_CASE("a gyro bias that walks and drifts is followed by the learnt bias", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_walk");
  o.sensors.gyro_bias_sigma_rps = 0.004;
  o.sensors.gyro_bias_walk_rps_per_sqrt_s = 0.01 * kDeg;
  o.sensors.gyro_bias_drift_rps_per_s = 0.02 * kDeg;
  runtime::ReplayOptions ro;
  ro.estimator.yaw.bias_walk_rps_per_sqrt_s = 0.05 * kDeg;  // the drift's 0.12 °/s in 6 s as a walk
  const Outcome r = fly(o, ro);
  report("bias walk + drift", r);
  INFO("true bias at the end " << r.sim.gyro_bias_end_rps.transpose() / kDeg << " deg/s");
  CHECK((r.sim.gyro_bias_end_rps - r.sim.gyro_bias_rps).norm() > 0.1 * kDeg);  // it did move
  CHECK(std::abs(r.bias_rps.z() - r.sim.gyro_bias_end_rps.z()) < 0.1 * kDeg);
}

// Turning at ω about z, a gyro turned by a about x reads a pitch rate of ω·sin(a) (0.031 rad/s
// here); over 6 s the attitude filter does not take it for a y bias (measured −0.0002 rad/s):
// the tilt it leaves is fitted as ground tilt (0.011 rad) and the speed reads 4.5 % high
// (measured: mean velocity error 0.018 m/s against the baseline's 0.002).
TEST_CASE("a gyro turned 3 deg from the camera: a tilt error, read as ground tilt, and speed error", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_misaligned");
  o.sensors.gyro_misalignment_rad = Eigen::Vector3d(3 * kDeg, 0, 0);
  const Outcome r = fly(o);
  report("gyro misaligned 3 deg about x", r);
  CHECK(r.ground_tilt_rad.norm() > 0.005);
  CHECK(r.score.mean_velocity_error_mps > 3 * baseline().score.mean_velocity_error_mps);
}

// Roll and pitch vibrating 90° apart are a coning motion: the body turns about z at a²·ω/2
// (0.39 °/s for 0.3° at 80 Hz) while the heading does not. The gyro, sampled at 200 Hz, carries
// that z rate; integrated without a coning correction the rotation drifts by it, the vision says
// no yaw, and the yaw-bias filter learns it as bias (measured 0.385 °/s), while motion blur and the
// unresolved tilt give 30× the baseline's velocity error (0.067 m/s).
TEST_CASE("vibration above the frame rate: a coning drift learnt as z bias, and velocity error", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_vibration");
  o.vibration.amplitude_rad = 0.3 * kDeg;
  o.vibration.frequency_hz = 80;
  const Outcome r = fly(o);
  report("vibration 0.3 deg at 80 Hz", r);
  const double coning_dps = 0.5 * std::pow(0.3 * kDeg, 2) * 2 * M_PI * 80 / kDeg;
  CHECK(r.valid == r.pairs);
  CHECK(r.bias_rps.z() / kDeg == Approx(coning_dps).epsilon(0.3));
  CHECK(r.score.mean_velocity_error_mps > 5 * baseline().score.mean_velocity_error_mps);
}

// Over ground sloping by 4° the fit's tilt takes only part of it (its prior is the attitude's and
// a slope's σ): the rest is read as a yaw coupled to the motion (measured: −0.43 °/s against the
// baseline's −0.08, heading −0.8°, tilt 0.010 rad).
TEST_CASE("a sloping ground: part of it fitted as tilt, the rest read as yaw", "[sim][real_world]") {
  sim::SimOptions o = base_options("rw_slope");
  o.ground.slope_rad = Eigen::Vector2d(4 * kDeg, 0);
  const Outcome r = fly(o);
  report("ground sloping 4 deg along x", r);
  CHECK(r.valid == r.pairs);
  CHECK(r.ground_tilt_rad.norm() > 0.005);
  CHECK(r.vision_yaw_error_dps < baseline().vision_yaw_error_dps - 0.15);
}
