// The estimator's filters on their own (filters/): the attitude filter learns the gyro's x/y bias
// and keeps a source's roll/pitch offset apart from it, the yaw-bias filter converges within its
// own σ from missed-yaw and still-rate measurements, the stationary detector's three parts, and
// the sub-pixel tilt guard's evidence (robust/tilt_evidence.hpp).
// Truth is simulated here; tolerances are the filters' own σ or the noise put in.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "egoflow/core/filters/attitude_filter.hpp"
#include "egoflow/core/filters/stationary.hpp"
#include "egoflow/core/filters/yaw_bias_filter.hpp"
#include "egoflow/core/robust/tilt_evidence.hpp"

using namespace egoflow;

namespace {
constexpr double kDt = 1.0 / 30;  // frame interval

// A flight of the attitude filter as the estimator runs it: the estimate propagated with the
// measured (biased) gyro minus the bias estimate, corrected each frame with the source's sample.
struct AttitudeRun {
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();  // estimate
  Eigen::Matrix3d world_R_cam = Eigen::Matrix3d::Identity();
  AttitudeFilter filter;
};

// Truth: level, yawing at yaw_rate(t); gyro = truth + true_bias; source = truth's roll/pitch +
// offset + N(0, σ²).
template <class YawRate>
AttitudeRun fly_attitude(const YawRate& yaw_rate, const Eigen::Vector3d& true_bias, const Eigen::Vector2d& offset, double seconds,
                         std::uint64_t seed) {
  AttitudeOptions opt;
  AttitudeRun run{Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(), AttitudeFilter(opt)};
  run.filter.start(false);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, opt.noise_rad);
  const int frames = int(seconds / kDt);
  const double gyro_density2 = 1e-8;  // a quiet gyro: the test is about the bias and the offset
  for (int k = 1; k <= frames; ++k) {
    const Eigen::Vector3d measured = Eigen::Vector3d(0, 0, yaw_rate(k * kDt)) + true_bias;
    const Eigen::Matrix3d prev_R_cur = so3_exp((measured - run.bias) * kDt).toRotationMatrix();
    run.world_R_cam = run.world_R_cam * prev_R_cur;
    run.filter.predict(prev_R_cur, kDt, gyro_density2);
    const AttitudeSample s{k * kDt, offset.x() + n(rng), offset.y() + n(rng)};
    run.filter.correct(run.world_R_cam, s, run.world_R_cam, run.bias, true);
  }
  return run;
}
}  // namespace

TEST_CASE("The attitude filter learns the gyro's x/y bias from a level source", "[filters][attitude]") {
  const Eigen::Vector3d true_bias(0.01, -0.006, 0);
  const AttitudeRun run = fly_attitude([](double) { return 0.0; }, true_bias, Eigen::Vector2d::Zero(), 20, 1);
  for (int a = 0; a < 2; ++a) {
    const double sd = std::sqrt(run.filter.bias_variance(a));
    CHECK(sd < 1e-3);  // it has learnt: the turn-on σ was 0.01 rad/s
    CHECK(std::abs(run.bias[a] - true_bias[a]) < 4 * sd + 1e-5);
  }
  // And the tilt it holds is the source's (level) within the source's noise.
  const Eigen::Vector3d rpy = rpy_from_rotation(run.world_R_cam);
  CHECK(std::abs(rpy.x()) < 3 * AttitudeOptions{}.noise_rad);
  CHECK(std::abs(rpy.y()) < 3 * AttitudeOptions{}.noise_rad);
}

TEST_CASE("The attitude filter keeps a source's roll offset apart from the gyro bias while yawing", "[filters][attitude]") {
  // A source 0.6° off in roll on a vehicle whose yaw rate swings ±0.6 rad/s, the gyro without bias.
  // At a steady rate ω the offset and a bias ω × o look alike (the tilt error a bias drives settles
  // at b/ω in the body); a changing rate tells them apart. A filter without the offset state reads
  // up to 0.006 rad/s of x/y bias here.
  const Eigen::Vector2d offset(0.0105, 0.0);
  const AttitudeRun run = fly_attitude([](double t) { return 0.6 * std::sin(0.5 * t); }, Eigen::Vector3d::Zero(), offset, 60, 2);
  CHECK(run.bias.head<2>().norm() < 1e-3);
  CHECK(run.filter.source_offset_rad().x() == Approx(offset.x()).margin(0.002));
  CHECK(std::abs(run.filter.source_offset_rad().y()) < 0.002);
}

namespace {
MissedYaw missed(double eps_rad, double theta_var) {
  MissedYaw m;
  m.eps_rad = eps_rad, m.dt_s = kDt, m.theta_var = theta_var;
  return m;
}
}  // namespace

TEST_CASE("The yaw-bias filter converges within its own sigma from missed-yaw measurements", "[filters][yaw]") {
  YawFusionOptions opt;
  YawBiasFilter f(opt);
  f.start(false);
  std::mt19937_64 rng(3);
  const double theta_sd = 1e-3;  // per-frame σ of the field's rotation
  std::normal_distribution<double> n(0, theta_sd);
  const double true_bias = 0.008;
  double bias = 0;  // estimate
  for (int k = 0; k < 900; ++k) {
    // The field sees the yaw the bias-corrected gyro missed: (b̂ − b)·Δt.
    f.predict(kDt);
    f.observe_missed_yaw(bias, missed((bias - true_bias) * kDt + n(rng), theta_sd * theta_sd));
  }
  // Its σ: near the steady state √(q·r) of a random walk q = (1e-4)²·Δt measured with
  // r = σ_θ²/Δt² per frame: 0.74e-3 rad/s (900 frames is about 0.7 of a time constant √(r/q) in).
  const double sd = std::sqrt(f.variance());
  CHECK(sd > 0.65e-3);
  CHECK(sd < 1.1e-3);
  CHECK(std::abs(bias - true_bias) < 4 * sd);
  // A tilt error makes the vision yaw worth less: same data, far larger measurement variance.
  YawBiasFilter tilted(opt);
  tilted.start(false);
  double b2 = 0;
  MissedYaw m = missed((0 - true_bias) * kDt, theta_sd * theta_sd);
  m.velocity_over_height_hz = Eigen::Vector2d(2.0, 0.0);
  m.tilt_var = 0.05 * 0.05;
  tilted.observe_missed_yaw(b2, m);
  double b1 = 0;
  YawBiasFilter level(opt);
  level.start(false);
  m.tilt_var = 0;
  level.observe_missed_yaw(b1, m);
  CHECK(std::abs(b2) < 0.5 * std::abs(b1));
}

// Issue 27: the field reads the yaw (1 + s) times its size. Where the yaw rate varies, the
// scale error s and the bias are told apart; without the scale state the bias takes s·ω̄.
TEST_CASE("The yaw-bias filter tells the vision's scale error from the gyro's bias where the rate varies", "[filters][yaw]") {
  const double theta_sd = 1e-4, true_bias = 0.004, s = -0.012;
  auto run = [&](double scale_sigma, double& bias, double& scale) {
    YawFusionOptions opt;
    opt.vision_scale_sigma = scale_sigma;
    YawBiasFilter f(opt);
    f.start(false);
    std::mt19937_64 rng(5);
    std::normal_distribution<double> n(0, theta_sd);
    bias = 0;
    for (int k = 0; k < 600; ++k) {  // 20 s at 30 fps, turning at 0.5 ± 0.4 rad/s
      const double w = 0.5 + 0.4 * std::sin(0.6 * k * kDt);
      const double dpsi_gyro = (w + true_bias - bias) * kDt;
      const double eps = (1 + s) * w * kDt - dpsi_gyro + n(rng);
      MissedYaw m = missed(eps, theta_sd * theta_sd);
      m.gyro_dyaw_rad = dpsi_gyro;
      f.predict(kDt);
      f.observe_missed_yaw(bias, m);
    }
    scale = f.scale();
  };
  double bias = 0, scale = 0;
  run(0.02, bias, scale);
  INFO("bias " << bias << " rad/s (true " << true_bias << "), scale " << scale << " (true " << s << ")");
  CHECK(std::abs(bias - true_bias) < 0.05 * M_PI / 180);  // the 0.05 °/s
  CHECK(scale == Approx(s).margin(0.002));
  run(0.0, bias, scale);  // the scale not modelled: the bias takes much of s·ω (measured 0.19 °/s off)
  CHECK(std::abs(bias - true_bias) > 0.1 * M_PI / 180);
}

TEST_CASE("The yaw-bias filter takes a still gyro's mean as the bias", "[filters][yaw]") {
  YawBiasFilter f;
  f.start(false);
  std::mt19937_64 rng(4);
  const double rate_sd = 0.003;  // σ of one frame's mean rate
  std::normal_distribution<double> n(0, rate_sd);
  double bias = 0;
  for (int k = 0; k < 300; ++k) {
    f.predict(kDt);
    f.observe_still_rate(bias, -0.004 + n(rng), rate_sd * rate_sd);
  }
  const double sd = std::sqrt(f.variance());
  CHECK(sd < 5e-4);
  CHECK(std::abs(bias + 0.004) < 4 * sd);
  // A known start (a stationary stretch before the first frame) is a hundredth of the variance.
  YawBiasFilter known;
  known.start(true);
  YawBiasFilter unknown;
  unknown.start(false);
  CHECK(known.variance() == Approx(0.01 * unknown.variance()));
}

TEST_CASE("The stationary detector: a flat gyro at its bias, a still height, a field still for min_frames",
          "[filters][stationary]") {
  GyroBuffer g(1024);
  std::mt19937_64 rng(5);
  const double sd = 0.002;
  std::normal_distribution<double> n(0, sd);
  const Eigen::Vector3d bias(0.001, -0.002, 0.003);
  for (int i = 0; i <= 200; ++i) g.push(GyroSample{i * 0.005, bias + Eigen::Vector3d(n(rng), n(rng), n(rng))});
  Eigen::Vector3d mean;
  std::size_t count = 0;
  const Eigen::Vector3d bias_var = Eigen::Vector3d::Constant(1e-8);
  CHECK(StationaryDetector::gyro_still(g, 0.5, 0.5 + kDt, bias, bias_var, sd * sd, mean, count));
  CHECK(count == 6);
  // A slow turn (0.02 rad/s off the bias) is not still, nor is a bias estimate that far off.
  CHECK_FALSE(
      StationaryDetector::gyro_still(g, 0.5, 0.5 + kDt, bias - Eigen::Vector3d(0, 0, 0.02), bias_var, sd * sd, mean, count));
  GyroBuffer turning(1024);
  for (int i = 0; i <= 200; ++i) turning.push(GyroSample{i * 0.005, bias + Eigen::Vector3d(0, 0, 0.3 * std::sin(i * 0.2))});
  CHECK_FALSE(StationaryDetector::gyro_still(turning, 0.5, 0.5 + kDt, bias, bias_var, sd * sd, mean, count));

  StationaryOptions opt;
  StationaryDetector d(opt);
  CHECK(d.height_still(0.01, false));
  CHECK_FALSE(d.height_still(0.05, false));
  CHECK(d.height_still(0.05, true));
  // The field: still within chi2 of its covariance, for min_frames frames in a row.
  const Eigen::Matrix3d cov = Eigen::Vector3d(0.01, 0.01, 1e-6).asDiagonal();
  const Eigen::Vector3d small(0.05, -0.05, 5e-4), moved(2.0, 0, 0);
  CHECK_FALSE(d.field_still(small, cov, 0.0));
  CHECK_FALSE(d.field_still(small, cov, 0.0));
  CHECK(d.field_still(small, cov, 0.0));  // the third in a row
  CHECK_FALSE(d.field_still(moved, cov, 0.0));
  CHECK(d.still_frames() == 0);
  d.field_still(small, cov, 0.0);
  d.interrupt();  // the gyro moved
  CHECK(d.still_frames() == 0);
  // The gyro's increment variance widens the rotation's gate: a rotation 6σ off the fit's alone
  // is still once the gyro's noise is counted.
  const Eigen::Vector3d turned(0, 0, 6e-3);
  StationaryDetector d2(opt);
  for (int k = 0; k < 3; ++k) CHECK_FALSE(d2.field_still(turned, cov, 0.0));
  for (int k = 0; k < 2; ++k) d2.field_still(turned, cov, 4e-6);
  CHECK(d2.field_still(turned, cov, 4e-6));
  StationaryOptions off;
  off.enabled = false;
  StationaryDetector disabled(off);
  for (int k = 0; k < 5; ++k) CHECK_FALSE(disabled.field_still(small, cov, 0.0));
}

namespace {
// A turning flight's per-frame tilt estimates: each frame fits g's component across its heading
// (turning once per 10 s), with σ_frame = 2 mrad. Returns the share of frames after the first
// second that keep the tilt, and the evidence at the end.
struct EvidenceRun {
  double kept_share = 0;
  TiltEvidence evidence;
};
EvidenceRun run_evidence(const Eigen::Vector2d& true_tilt, std::size_t frames, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 2e-3);
  EvidenceRun r;
  std::size_t kept = 0, counted = 0;
  for (std::size_t k = 0; k < frames; ++k) {
    const double heading = 2 * M_PI * double(k) * kDt / 10.0;
    const Eigen::Vector2d n(-std::sin(heading), std::cos(heading));
    const double gamma = n.dot(true_tilt) + noise(rng);
    Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
    cov(0, 0) = 4e-6;
    const bool keep = r.evidence.observe(gamma * n, n, cov, kDt);
    if (k >= 30) kept += keep, ++counted;
  }
  r.kept_share = double(kept) / double(counted);
  return r;
}
}  // namespace

TEST_CASE("The tilt evidence keeps a persistent tilt and rejects none at its test size", "[filters][tilt]") {
  // A 3.6-mrad tilt, 1.8 σ of one frame at best: its evidence over a 3-s window (90 frames) is
  // ~100 against the keep threshold 5.99.
  const Eigen::Vector2d g(3e-3, -2e-3);
  const EvidenceRun with = run_evidence(g, 900, 1);
  CHECK(with.kept_share > 0.99);
  // ĝ's σ per component with the heading turning: √(2·v·(1 + λ)/(1 − λ)·(1 − λ)²…) ≈ 3e-4; 4σ.
  CHECK((with.evidence.tilt_rad() - g).cwiseAbs().maxCoeff() < 1.2e-3);
  // No tilt: χ² is χ²(2), kept on 5 % of the frames (the window makes neighbouring frames
  // agree: the share over 30,000 frames, ~330 windows, is within 2–9 %).
  const EvidenceRun without = run_evidence(Eigen::Vector2d::Zero(), 30000, 2);
  INFO("kept without a tilt: " << without.kept_share);
  CHECK(without.kept_share > 0.02);
  CHECK(without.kept_share < 0.09);
  // A flight in one direction informs only g's component across it.
  TiltEvidence one;
  for (int k = 0; k < 90; ++k)
    one.observe(Eigen::Vector2d(0, 3e-3), Eigen::Vector2d(0, 1), Eigen::Matrix2d::Identity() * 4e-6, kDt);
  CHECK(one.chi2() > 5.99);
  CHECK(std::isfinite(one.chi2()));
  // Disabled: always kept.
  TiltEvidenceOptions off;
  off.enabled = false;
  TiltEvidence disabled(off);
  CHECK(disabled.observe(Eigen::Vector2d::Zero(), Eigen::Vector2d(1, 0), Eigen::Matrix2d::Identity(), kDt));
}
