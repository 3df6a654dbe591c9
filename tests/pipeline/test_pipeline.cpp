// The metric pipeline against analytic flights (tests/support/scene.hpp). With exact vectors the
// only errors left are the gyro integration (second order in the 5 ms sample step) and float
// rounding, so the tolerances are ~1e-3 m/s; with 2-px rounding they follow from the rounding
// noise (σ = 2/√12 px per coordinate over ~900 vectors → ~1e-3 m/s per frame at 1 m).
#include <catch2/catch.hpp>
#include <cmath>

#include "harness.hpp"

using namespace egoflow;
using namespace egoflow::testing;

namespace {
template <class S>
double tol_v() {
  return std::is_same<S, float>::value ? 4e-3 : 2e-3;
}
double max_velocity_error(const Flight& f, std::size_t from = 0) {
  double m = 0;
  for (std::size_t i = from; i < f.est.size(); ++i)
    if (f.est[i].valid) m = std::max(m, (f.est[i].velocity_mps - f.v_true[i]).norm());
  return m;
}
double mean_velocity_error(const Flight& f, std::size_t from = 0) {
  double s = 0;
  std::size_t n = 0;
  for (std::size_t i = from; i < f.est.size(); ++i)
    if (f.est[i].valid) s += (f.est[i].velocity_mps - f.v_true[i]).norm(), ++n;
  return n ? s / double(n) : HUGE_VAL;
}
std::size_t valid_count(const Flight& f) {
  std::size_t n = 0;
  for (const auto& e : f.est) n += e.valid;
  return n;
}
}  // namespace

TEMPLATE_TEST_CASE("A pure roll gives zero velocity after compensation", "[pipeline]", float, double) {
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.roll = 0.25 * std::sin(2 * M_PI * 0.7 * t);  // ±14°, up to 1.1 rad/s
    return p;
  };
  FlightOptions fl;
  fl.attitude = true;
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  REQUIRE(valid_count(f) == f.est.size());
  CHECK(max_velocity_error(f) < tol_v<S>());
  for (const auto& e : f.est) CHECK(std::abs(e.yaw_rate_rps) < 2e-3);
  // Without the gyro the same roll reads as metres per second: the test is not vacuous.
  fl.gyro = false;
  const Flight raw = fly<S>(traj, EgoMotionOptions{}, fl);
  CHECK(max_velocity_error(raw) > 0.3);
  CHECK((raw.est[5].flags & flag_gyro_uncompensated) != 0);
}

TEMPLATE_TEST_CASE("A pure yaw gives the yaw rate and no velocity", "[pipeline]", float, double) {
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.yaw = 0.8 * t + 0.3 * t * t;
    return p;
  };
  FlightOptions fl;
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  REQUIRE(valid_count(f) == f.est.size());
  CHECK(max_velocity_error(f) < tol_v<S>());
  for (std::size_t i = 0; i < f.est.size(); ++i) {
    CHECK(f.est[i].yaw_rate_rps == Approx(f.yaw_rate_true[i]).margin(2e-3));
    CHECK(f.est[i].vision_yaw_rate_rps == Approx(f.yaw_rate_true[i]).margin(5e-3));
  }
  // The integrated heading follows.
  CHECK(f.est.back().yaw_rad == Approx(traj(2.0).yaw).margin(5e-3));
}

TEMPLATE_TEST_CASE("A height change gives the scale and the vertical velocity", "[pipeline]", float, double) {
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.2 * t, 0, -(1.0 + 0.4 * t));  // climbing at 0.4 m/s
    return p;
  };
  FlightOptions fl;
  fl.seconds = 2.0;
  EgoMotionOptions sim;
  sim.model = MotionModel::similarity;
  const Flight f = fly<S>(traj, sim, fl);
  REQUIRE(valid_count(f) == f.est.size());
  for (std::size_t i = 3; i < f.est.size(); ++i) {
    CHECK(f.est[i].vz_mps == Approx(-0.4).margin(0.01));  // world z is down: climbing is negative
    CHECK((f.est[i].velocity_mps - f.v_true[i]).norm() < 4e-3);
  }
  // SE(2) with the range ratio and the vision height rate: the same velocity, vz from the filter.
  const Flight g = fly<S>(traj, EgoMotionOptions{}, fl);
  CHECK(max_velocity_error(g, 3) < 5e-3);
  CHECK(g.est.back().vz_mps == Approx(-0.4).margin(0.02));
  CHECK(g.est.back().height_m == Approx(1.8).margin(0.01));
}

TEMPLATE_TEST_CASE("A tilted camera with attitude gives the right velocity and no spurious yaw", "[pipeline]", float, double) {
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.8 * t, -0.3 * t, -1.2);
    p.roll = 0.15;
    p.pitch = -0.10;
    p.yaw = 0.2;
    return p;
  };
  FlightOptions fl;
  fl.attitude = true;
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  REQUIRE(valid_count(f) == f.est.size());
  CHECK(max_velocity_error(f) < 2 * tol_v<S>());
  for (const auto& e : f.est) {
    CHECK(std::abs(e.yaw_rate_rps) < 3e-3);
    CHECK(std::abs(e.vision_yaw_rate_rps) < 5e-3);
    CHECK(e.roll_rad == Approx(0.15).margin(2e-3));
  }
  // Without the attitude source the tilt is unknown (gyro from a level start): it says so. The
  // field then shows the ground tilted by (0.15, −0.10) rad in the "level" frame; a similarity fit
  // reads the translation over it as a rotation of several deg/s (measured 3.6 deg/s here), the
  // fit with the ground's tilt (the default) finds the tilt instead and keeps the yaw.
  fl.attitude = false;
  const Flight g = fly<S>(traj, EgoMotionOptions{}, fl);
  CHECK((g.est[3].flags & flag_attitude_from_gyro) != 0);
  CHECK((g.est[10].flags & flag_ground_tilt) != 0);
  CHECK(std::abs(g.est[10].vision_yaw_rate_rps) < 5e-3);
  // g = (Δpitch, −Δroll) for the attitude's error Δ = (0, 0) − (0.15, −0.10): (0.10, 0.15). The
  // fit takes its component across the translation (the one the yaw needs) and leaves the one
  // along it at zero.
  const Eigen::Vector2d v = g.est[10].velocity_mps.normalized(), across(-v.y(), v.x());
  CHECK(g.est[10].ground_tilt_rad.dot(across) == Approx(Eigen::Vector2d(0.10, 0.15).dot(across)).margin(0.01));
  CHECK(std::abs(g.est[10].ground_tilt_rad.dot(v)) < 1e-4);  // along the start's translation
  EgoMotionOptions similarity_only;
  similarity_only.ground_tilt.enabled = false;
  const Flight h = fly<S>(traj, similarity_only, fl);
  CHECK(std::abs(h.est[10].vision_yaw_rate_rps) > 0.03);
}

TEMPLATE_TEST_CASE("An attitude source's offset does not turn into yaw: the ground's tilt is fitted", "[pipeline]", float,
                   double) {
  // The autopilot's roll/pitch are 0.5° off and the vehicle does not yaw, so the attitude filter
  // cannot tell the offset from a tilt: the level frame stays 0.5° off. Over 1 m at 1 m/s and
  // 30 fps (τ = 1/30 per frame) a similarity fit then reads ≈ |τ|·δ/2 = 1.5e-4 rad per frame
  // (4.4e-3 rad/s, 0.25 deg/s) of rotation, the same sign every frame: 2.6° of heading over 10 s.
  // Fitting the tilt takes it out: on exact vectors to 1 % (measured 3.6e-5 rad/s). On 2-px
  // records of this uniform 17.7-px field hardly any block is near a rounding step, and the
  // intervals cannot tell the 0.1-px pattern from none: the fit keeps close to its prior (the
  // attitude filter's tilt σ, ~0.6° here) and removes only part of the bias (measured 14 %).
  // Real fields vary across the image (perspective, turns, height changes) and show it (README:
  // aero_flight's vectors.bin with and without the tilt fit).
  using S = TestType;
  const double v = 1.0, delta = 0.5 * M_PI / 180;
  const Trajectory traj = [v](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(v * t, 0, -1.0);
    return p;
  };
  FlightOptions fl;
  fl.seconds = 3.0;
  fl.attitude = true;
  fl.attitude_offset_rad = Eigen::Vector2d(delta, delta);
  auto mean_vision_yaw = [](const Flight& f) {
    double s = 0;
    for (std::size_t i = 5; i < f.est.size(); ++i) s += f.est[i].vision_yaw_rate_rps - f.yaw_rate_true[i];
    return s / double(f.est.size() - 5);
  };
  const double expected_bias = (v / 30) * delta / 2 * 30;  // rad/s
  EgoMotionOptions similarity_only;
  similarity_only.ground_tilt.enabled = false;
  for (const bool rounded : {false, true}) {
    INFO((rounded ? "2-px records" : "exact vectors"));
    FlightOptions f2 = fl;
    if (rounded) {
      f2.inline_records = true;
      f2.field.quantum_px = 2.0;
      f2.field.noise_px = 0.2;
    }
    const Flight with = fly<S>(traj, EgoMotionOptions{}, f2);
    const Flight without = fly<S>(traj, similarity_only, f2);
    REQUIRE(valid_count(with) == with.est.size());
    CHECK(std::abs(mean_vision_yaw(without)) > 0.6 * expected_bias);
    CHECK(std::abs(mean_vision_yaw(without)) < 1.6 * expected_bias);
    if (rounded)
      CHECK(std::abs(mean_vision_yaw(with)) < 0.9 * std::abs(mean_vision_yaw(without)));  // measured 0.86
    else
      CHECK(std::abs(mean_vision_yaw(with)) < 0.01 * expected_bias);
    // The fitted tilt is the level frame's error: g = (Δpitch, −Δroll) for the attitude's error
    // Δ = (δ, δ). g_y, across τ, is the part the yaw needs (from the shear): to a tenth of a
    // degree. g_x, along τ, would only show in the divergence, which the scale makes too: it is
    // not fitted.
    const Eigen::Vector2d g = with.est.back().ground_tilt_rad;
    if (rounded) {
      CHECK(g.y() < 0);
    } else {
      CHECK(g.y() == Approx(-delta).margin(3e-4));
      // The sub-pixel tilt guard (robust/tilt_evidence.hpp) keeps a tilt the flight shows.
      CHECK(with.est.back().flags & flag_ground_tilt);
      CHECK(!(with.est.back().flags & flag_plain_fit));
    }
    CHECK(std::abs(g.x()) < 1e-6);
  }
}

TEMPLATE_TEST_CASE("A sub-pixel field that shows no tilt is fitted plain", "[pipeline]", float, double) {
  // Level ground, a true attitude, 0.3-px noise: the tilt's evidence is χ²(2), above its 95 %
  // point on ~5 % of the frames; elsewhere the tilt model is not supported and the plain fit is
  // taken (flag_plain_fit, no flag_ground_tilt). At 0.2 m/s the velocity stays within the noise
  // (σ of one frame's velocity ≈ 0.3 px/√n·h·fps/f ≈ 6e-4 m/s: worst of 150 frames measured
  // 1.7e-3, bound ~7σ).
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.2 * t, 0, -1.0);
    return p;
  };
  FlightOptions fl;
  fl.seconds = 6.0;
  fl.attitude = true;
  fl.field.noise_px = 0.3;
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  REQUIRE(valid_count(f) == f.est.size());
  std::size_t plain = 0, tilted = 0, counted = 0;
  double worst = 0;
  for (std::size_t i = 30; i < f.est.size(); ++i) {
    plain += (f.est[i].flags & flag_plain_fit) != 0;
    tilted += (f.est[i].flags & flag_ground_tilt) != 0;
    ++counted;
    worst = std::max(worst, (f.est[i].velocity_mps - f.v_true[i]).norm());
  }
  INFO("plain " << plain << ", tilted " << tilted << " of " << counted << ", worst velocity error " << worst);
  CHECK(double(plain) > 0.8 * double(counted));
  CHECK(plain + tilted == counted);
  CHECK(worst < 0.004);
}

TEMPLATE_TEST_CASE("Encoder-like vectors: 2-px rounding, outliers, gyro bias and noise", "[pipeline]", float, double) {
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.6 * std::sin(0.5 * t) + 0.3 * t, 0.4 * t, -(1.0 + 0.1 * std::sin(t)));
    p.yaw = 0.4 * t;
    p.roll = 0.05 * std::sin(2 * M_PI * t);
    p.pitch = 0.04 * std::cos(2 * M_PI * 0.8 * t);
    return p;
  };
  FlightOptions fl;
  fl.seconds = 8.0;
  fl.attitude = true;
  fl.field.quantum_px = 2.0;
  fl.field.noise_px = 0.3;
  fl.field.outlier_ratio = 0.2;
  fl.gyro_bias = Eigen::Vector3d(0.005, -0.004, 0.003);
  fl.gyro_noise_rps = 0.003;
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  REQUIRE(valid_count(f) == f.est.size());
  // Rounding (σ = 2/√12 px), noise and outliers: measured 0.0024 m/s mean error; 0.004 fails a 2×
  // regression.
  CHECK(mean_velocity_error(f, 30) < 0.004);
  // The bias is learnt: x/y from the attitude source (measured 1.0e-3 rad/s off), z from the
  // vision yaw. This flight turns at a steady 0.4 rad/s from before its first frame: there the z
  // bias cannot be told from the vision yaw's scale and motion-coupled errors (YawBiasFilter,
  // issue 27), and the priors split the 0.003 rad/s between them (measured 2.6e-3 rad/s left in z;
  // 1.75e-3 with the scale alone modelled, 0.6e-3 with neither). A flight whose rate varies tells
  // them apart (test_filters; "A motion-coupled vision yaw error…" below). What must hold: z no worse
  // than unlearnt, and the heading within 3 of its σ.
  const Eigen::Vector3d b = f.est.back().gyro_bias_rps;
  const double heading_err = wrap_angle(f.est.back().yaw_rad - (traj(fl.seconds).yaw - traj(0).yaw));
  INFO("bias error " << (b - fl.gyro_bias).transpose() << "; heading " << heading_err << " rad, sigma "
                     << f.est.back().yaw_sigma_rad);
  CHECK((b - fl.gyro_bias).head<2>().norm() < 1.5e-3);
  CHECK(std::abs(b.z() - fl.gyro_bias.z()) < std::abs(fl.gyro_bias.z()));
  CHECK(std::abs(heading_err) < 3 * f.est.back().yaw_sigma_rad);
  double yaw2 = 0;
  for (std::size_t i = 30; i < f.est.size(); ++i) yaw2 += std::pow(f.est[i].yaw_rate_rps - f.yaw_rate_true[i], 2);
  // rad/s; measured 3.5e-3 (0.20 deg/s: the z bias's unresolved share), 1.2e-3 without the scale
  CHECK(std::sqrt(yaw2 / double(f.est.size() - 30)) < 0.005);
}

TEMPLATE_TEST_CASE("Rounded vectors are fitted as their intervals: no rounding bias in a uniform field", "[pipeline]", float,
                   double) {
  // 0.5 m/s at 1 m and 30 fps: 8.83 px per frame in every block. Rounded to 2 px most blocks read
  // 8, those whose encoder error (σ = 0.2 px) passed 9 read 10; their plain mean is ~0.5 px short
  // every frame. The interval fit recovers the sub-step position; with the assumed σ (0.25 px)
  // 0.05 px above the true one it is off by ~|Δσ|·|Φ⁻¹(p)| ≈ 0.05 px, plus ~0.01 px from the
  // finite count of blocks: 0.15 px is the tolerance, 0.35 px the plain fit's least error.
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.5 * t, 0, -1.0);
    return p;
  };
  FlightOptions fl;
  fl.seconds = 3.0;
  fl.field.quantum_px = 2.0;
  fl.field.noise_px = 0.2;
  fl.inline_records = true;
  const double px = 1.0 * 30 / 530;  // m/s per pixel of displacement
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  EgoMotionOptions plain;
  plain.dequantise.enabled = false;
  const Flight g = fly<S>(traj, plain, fl);
  REQUIRE(valid_count(f) == f.est.size());
  CHECK(mean_velocity_error(f, 10) < 0.15 * px);
  CHECK(mean_velocity_error(g, 10) > 0.35 * px);
  CHECK((f.est.back().flags & flag_dequantised));
  CHECK_FALSE((g.est.back().flags & flag_dequantised));
  // A sub-pixel field (a partition list) is fitted as it is.
  FlightOptions sub = fl;
  sub.inline_records = false;
  sub.field.quantum_px = 0;
  const Flight h = fly<S>(traj, EgoMotionOptions{}, sub);
  CHECK_FALSE((h.est.back().flags & flag_dequantised));
  CHECK(mean_velocity_error(h, 10) < 0.02 * px + tol_v<S>());
}

TEST_CASE("The tabulated interval mean and curvature match the truncated-normal formulas", "[pipeline]") {
  const double q = 2.0, sigma = 0.25;
  const TruncatedNormalMean tn(q, sigma);
  REQUIRE(tn.ready());
  for (double delta : {-2.9, -2.5, -1.3, -1.0, -0.8, -0.3, 0.0, 0.2, 0.7, 0.95, 1.1, 1.6, 2.5, 2.9}) {
    // x ~ N(m, σ²) with m = r + δ, known to lie in [r − 1, r + 1]: E[x] − m.
    const double a = (-q / 2 - delta) / sigma, b = a + q / sigma;
    const auto Phi = [](double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); };
    const auto phi = [](double x) { return std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI); };
    // Φ(b) − Φ(a) from the tail that keeps its digits.
    const double mass = a > 0 ? 0.5 * (std::erfc(a / std::sqrt(2.0)) - std::erfc(b / std::sqrt(2.0))) : Phi(b) - Phi(a);
    REQUIRE(mass > 1e-300);
    const double expected = sigma * (phi(a) - phi(b)) / mass;
    INFO("delta " << delta);
    CHECK(tn.correction(float(delta)) == Approx(expected).margin(2e-3));
    // κ = 1 − Var/σ², Var of the truncated normal = σ²·(1 + (a·φ(a) − b·φ(b))/Z − ((φ(a) − φ(b))/Z)²).
    const double g = (phi(a) - phi(b)) / mass;
    const double kappa = 1.0 - (1.0 + (a * phi(a) - b * phi(b)) / mass - g * g);
    float c, k;
    tn.moments(float(delta), c, k);
    CHECK(c == Approx(expected).margin(2e-3));
    CHECK(k == Approx(kappa).margin(3e-3));
    CHECK(k >= 0.0f);
    CHECK(k <= 1.0f);
    // The interval mean lies inside the interval, wherever the prediction is.
    CHECK(delta + tn.correction(float(delta)) >= -q / 2 - 1e-3);
    CHECK(delta + tn.correction(float(delta)) <= q / 2 + 1e-3);
  }
}

TEST_CASE("Dropped frames are flagged and still measured, missing fields are bridged", "[pipeline]") {
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.5 * t, 0, -1);
    return p;
  };
  FlightOptions fl;
  fl.drop_frames = {10, 11};
  const Flight f = fly<double>(traj, EgoMotionOptions{}, fl);
  bool saw_gap = false;
  for (std::size_t i = 0; i < f.est.size(); ++i) {
    if (f.est[i].flags & flag_frame_gap) {
      saw_gap = true;
      CHECK(f.est[i].dt_s == Approx(3.0 / 30));
      CHECK(f.est[i].valid);
    }
    CHECK((f.est[i].velocity_mps - f.v_true[i]).norm() < 2e-3);
  }
  CHECK(saw_gap);

  EgoMotionOptions opt;
  opt.camera = test_camera();
  opt.fixed_height_m = 1.0;
  EgoMotionEstimator<double> est(opt);
  est.update_without_field(0.0, Status::first_frame);
  for (double tg = -0.5; tg < 1.0; tg += 0.005) est.add_gyro({tg, Eigen::Vector3d(0, 0, 0.5)});
  const auto f1 = render_field(
      [](double t) {
        Pose p;
        p.centre_w = Eigen::Vector3d(0.5 * t, 0, -1);
        p.yaw = 0.5 * t;
        return p;
      },
      test_camera(), 0.0, 1 / 30.0);
  const auto e1 = est.update(MotionFieldView<double>(f1.data(), f1.size(), 1 / 30.0));
  REQUIRE(e1.valid);
  const auto e2 = est.update_without_field(2 / 30.0, Status::no_consensus);
  CHECK_FALSE(e2.valid);
  CHECK(e2.status == Status::no_consensus);
  CHECK((e2.flags & flag_bridged) != 0);
  CHECK(e2.quality == 0);
  CHECK(e2.yaw_rate_rps == Approx(0.5).margin(1e-3));         // from the gyro
  CHECK((e2.velocity_mps - e1.velocity_mps).norm() < 1e-12);  // held, no jump
  CHECK(std::hypot(e2.x_m - e1.x_m, e2.y_m - e1.y_m) == Approx(0.5 / 30).margin(1e-3));
  // Time going backwards is refused without touching the state.
  CHECK(est.update_without_field(0.01).status == Status::bad_time);
}

TEST_CASE("Range: no echo and below-minimum readings are not heights, stale range is reported", "[pipeline]") {
  HeightFilter hf(RangeOptions{});
  CHECK(hf.classify({0, 5.0, RangeStatus::good}) == RangeStatus::no_echo);
  CHECK(hf.classify({0, 0.2, RangeStatus::good}) == RangeStatus::below_minimum);
  CHECK(hf.classify({0, NAN, RangeStatus::good}) == RangeStatus::not_finite);
  CHECK(hf.at(0).status == Status::no_range);
  for (int i = 0; i < 10; ++i) CHECK(hf.push({0.1 * i, 1.0, RangeStatus::good}, 1.0));
  CHECK_FALSE(hf.push({1.0, 5.0, RangeStatus::good}, 1.0));  // no echo: ignored
  CHECK_FALSE(hf.push({1.1, 0.1, RangeStatus::good}, 1.0));  // below the minimum
  CHECK_FALSE(hf.push({1.2, 1.6, RangeStatus::good}, 1.0));  // a single wild reading is gated
  const HeightEstimate h = hf.at(1.25);
  CHECK(h.status == Status::ok);
  CHECK(h.height_m == Approx(1.0).margin(0.01));
  CHECK(hf.at(1.6).status == Status::range_stale);  // last good reading 0.9 s: older than 0.5 s
  // A real step (flying over a box) is followed after a few consistent readings.
  for (int i = 0; i < 4; ++i) hf.push({1.3 + 0.1 * i, 0.7, RangeStatus::good}, 1.0);
  CHECK(hf.at(1.65).height_m == Approx(0.7).margin(0.02));
  // Tilt correction: a slant range along a 30°-tilted axis.
  HeightFilter tilted(RangeOptions{});
  tilted.push({0, 2.0, RangeStatus::good}, std::cos(M_PI / 6));
  CHECK(tilted.at(0).height_m == Approx(2.0 * std::cos(M_PI / 6)).epsilon(1e-9));
}

TEST_CASE("Quality means something", "[pipeline]") {
  using E = EgoMotionEstimator<double>;
  CHECK(E::quality(false, 1.0, 0.0, 0.05) == 0);
  CHECK(E::quality(true, 0.9, 0.001, 0.05) > 240);
  CHECK(E::quality(true, 0.1, 0.001, 0.05) < E::quality(true, 0.5, 0.001, 0.05));
  CHECK(E::quality(true, 0.9, 0.2, 0.05) < 10);
  CHECK(E::quality(true, 0.0, 10.0, 0.05) >= 1);  // valid estimates never read as 0
}

TEST_CASE("reset() forgets the flight: the same flight again gives the same estimates", "[pipeline]") {
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(0.5 * t, 0.1 * t, -1.0);
    p.yaw = 0.4 * t;
    p.roll = 0.05 * std::sin(3 * t);
    return p;
  };
  EgoMotionOptions opt;
  opt.camera = test_camera();
  EgoMotionEstimator<double> est(opt);
  auto fly_once = [&]() {
    std::vector<EgoMotionEstimate> out;
    double tg = -0.5, tr = -0.5, ta = -0.5;
    for (int k = 0; k <= 30; ++k) {
      const double t = k / 30.0;
      for (; tg <= t + 0.02; tg += 0.005) est.add_gyro({tg, body_rate(traj, tg) + Eigen::Vector3d(0.004, -0.003, 0.002)});
      for (; ta <= t; ta += 0.02) est.add_attitude({ta, traj(ta).roll, traj(ta).pitch});
      for (; tr <= t; tr += 0.1) est.add_range({tr, traj(tr).height() / std::cos(traj(tr).roll), RangeStatus::good});
      if (k == 0) {
        est.update_without_field(t, Status::first_frame);
        continue;
      }
      const auto f = render_field(traj, test_camera(), (k - 1) / 30.0, t);
      out.push_back(est.update(MotionFieldView<double>(f.data(), f.size(), t)));
    }
    return out;
  };
  const auto a = fly_once();
  est.reset();
  const auto b = fly_once();
  REQUIRE(a.size() == b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    CHECK(a[i].velocity_mps == b[i].velocity_mps);
    CHECK(a[i].x_m == b[i].x_m);
    CHECK(a[i].yaw_rad == b[i].yaw_rad);
    CHECK(a[i].gyro_bias_rps == b[i].gyro_bias_rps);
  }
}

TEMPLATE_TEST_CASE("A no-slip turn reads no lateral velocity: the velocity is in the interval's middle heading", "[pipeline]",
                   float, double) {
  // A vehicle drives a circle at v with its heading along the path (no side slip). The chord over
  // a frame interval is parallel to the tangent at the interval's middle, so in that heading the
  // lateral velocity is exactly 0; in the heading of the interval's end it would be
  // −v·sin(ω·Δt/2) on every frame (3.3 cm/s at 2.5 m/s and 45°/s, 30 fps). The estimate's mean
  // lateral velocity must stay below a tenth of that, level and tilted.
  using S = TestType;
  const double v = 2.5, w = 45 * M_PI / 180, r = v / w, dt = 1 / 30.0;
  const double end_heading_vy = v * std::sin(w * dt / 2);
  for (const double tilt : {0.0, 0.12}) {
    INFO("roll " << tilt << " rad");
    const Trajectory traj = [=](double t) {
      Pose p;
      p.centre_w = Eigen::Vector3d(r * std::sin(w * t), r * (1 - std::cos(w * t)), -1.5);
      p.yaw = w * t;
      p.roll = tilt;  // a coordinated turn banks into it
      p.pitch = -0.5 * tilt;
      return p;
    };
    FlightOptions fl;
    fl.seconds = 2.0;
    fl.attitude = true;
    const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
    REQUIRE(valid_count(f) == f.est.size());
    double vy = 0, vx = 0;
    for (std::size_t i = 5; i < f.est.size(); ++i) vy += f.est[i].velocity_mps.y(), vx += f.est[i].velocity_mps.x();
    vy /= double(f.est.size() - 5), vx /= double(f.est.size() - 5);
    CHECK(std::abs(vy) < 0.1 * end_heading_vy);
    // The chord's length: 2r·sin(ωΔt/2)/Δt, a hair below v.
    CHECK(vx == Approx(2 * r * std::sin(w * dt / 2) / dt).margin(0.1 * end_heading_vy));
    // The truth the harness scores against is in the same heading: per frame within the noise.
    CHECK(mean_velocity_error(f, 5) < 2 * tol_v<S>());
    // The pose is the integral of the chords: it stays on the circle.
    const Pose end = traj(f.est.back().t_s);
    CHECK(std::hypot(f.est.back().x_m - end.centre_w.x(), f.est.back().y_m - end.centre_w.y()) < 0.01);
  }
  // A straight flight (no turn) is not touched by the rotation: to the float's digits.
  const Trajectory straight = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(1.5 * t, -0.5 * t, -1.2);
    p.yaw = 0.3;
    return p;
  };
  const Flight g = fly<S>(straight, EgoMotionOptions{}, FlightOptions{});
  REQUIRE(valid_count(g) == g.est.size());
  CHECK(max_velocity_error(g) < tol_v<S>());
}

TEST_CASE("A hovering start that rocks about x/y still gives the z bias at once", "[pipeline]") {
  // Before the first frame the vehicle hovers: ±2° of roll at 1 Hz (no flat x/y rate), no yaw.
  // The z bias is the gyro's mean z then (to the noise of 100 samples); learning it from the
  // vision yaw instead takes seconds while the heading drifts.
  const Trajectory traj = [](double t) {
    Pose p;
    p.roll = 0.035 * std::sin(2 * M_PI * t);
    p.centre_w = Eigen::Vector3d(t > 0 ? 0.5 * t * t : 0.0, 0, -1.0);
    return p;
  };
  FlightOptions fl;
  fl.seconds = 0.5;
  fl.attitude = true;
  fl.gyro_bias = Eigen::Vector3d(0.004, -0.003, 0.0025);
  fl.gyro_noise_rps = 0.002;
  const Flight f = fly<double>(traj, EgoMotionOptions{}, fl);
  REQUIRE(!f.est.empty());
  const double se = fl.gyro_noise_rps / std::sqrt(100.0);  // the mean of 0.5 s at 200 Hz
  CHECK(f.est.front().gyro_bias_rps.z() == Approx(0.0025).margin(4 * se));
  // A level, still start gives all three; a turning one gives none.
  const Trajectory still = [](double) { return Pose{}; };
  const Flight g = fly<double>(still, EgoMotionOptions{}, fl);
  CHECK((g.est.front().gyro_bias_rps - fl.gyro_bias).norm() < 6 * se);
  const Trajectory turning = [](double t) {
    Pose p;
    p.yaw = 0.3 * t;
    return p;
  };
  const Flight h = fly<double>(turning, EgoMotionOptions{}, fl);
  // 0.3 rad/s is not taken for a bias: the start gives none, and the first frame's vision yaw (its
  // variance from the clustered residuals) may already teach part of the true 0.0025.
  CHECK(std::abs(h.est.front().gyro_bias_rps.z()) < 0.0025 + 3 * fl.gyro_noise_rps);
}

TEMPLATE_TEST_CASE("The Pi's I-frames (all vectors and SADs zero) are bridged, never a measured standstill", "[pipeline]", float,
                   double) {
  // A vehicle at 1 m/s: frames 20 and 40 arrive as the Pi's intra frames. Taken as fields they
  // would read v = 0 with every block an inlier; bridged, the velocity is held and flagged.
  using S = TestType;
  const Trajectory traj = [](double t) {
    Pose p;
    p.centre_w = Eigen::Vector3d(1.0 * t, 0.2 * t, -1.0);
    p.yaw = 0.3 * t;
    return p;
  };
  FlightOptions fl;
  fl.inline_records = true;
  fl.field.quantum_px = 2.0;
  fl.field.noise_px = 0.2;
  fl.intra_frames = {20, 40};
  const Flight f = fly<S>(traj, EgoMotionOptions{}, fl);
  REQUIRE(f.est.size() == 60);
  for (const int k : fl.intra_frames) {
    const EgoMotionEstimate& e = f.est[std::size_t(k - 1)];  // est[i] is frame i + 1
    INFO("frame " << k);
    CHECK(e.status == Status::intra_frame);
    CHECK_FALSE(e.valid);
    CHECK((e.flags & flag_bridged) != 0);
    CHECK(e.quality == 0);
    CHECK((e.velocity_mps - f.est[std::size_t(k - 2)].velocity_mps).norm() < 1e-12);  // held
    CHECK(e.velocity_mps.norm() > 0.9);
    CHECK(e.yaw_rate_rps == Approx(0.3).margin(2e-3));  // from the gyro
  }
  std::size_t valid = 0;
  for (const auto& e : f.est) valid += e.valid;
  CHECK(valid == 58);
  // An all-zero buffer is the signature; one block that matched is not.
  const InlineVectorLayout layout = InlineVectorLayout::h264(480, 480);
  std::vector<std::uint8_t> rec(layout.bytes_per_frame(), 0);
  CHECK(InlineVectorFieldView<S>(rec.data(), layout, 0).intra_signature());
  rec[2] = 1;
  CHECK_FALSE(InlineVectorFieldView<S>(rec.data(), layout, 0).intra_signature());
  // The unused 31st record of each row does not count.
  std::fill(rec.begin(), rec.end(), 0);
  rec[30 * 4 + 2] = 7;
  CHECK(InlineVectorFieldView<S>(rec.data(), layout, 0).intra_signature());
}

// Issue 27: a field that reads a spin 1.2 % slow (the size measured on simulated spins) with a
// known gyro calibration. Without one, the yaw-bias filter takes the vision's −0.36 °/s for gyro
// bias and the heading follows the field (measured: 5.6° off after 30 s here); with the bias
// given to σ = 0.02 °/s the heading stays with the gyro.
TEMPLATE_TEST_CASE("A gyro calibration holds against a vision yaw that reads a spin slow", "[pipeline]", float, double) {
  using S = TestType;
  const double rate = 30 * M_PI / 180;
  const Trajectory traj = [rate](double t) {
    Pose p;
    p.yaw = rate * t;
    return p;
  };
  FlightOptions fl;
  fl.seconds = 30;
  fl.gyro_bias = Eigen::Vector3d(0.004, -0.003, 0.005);  // 0.23, −0.17, 0.29 °/s
  fl.gyro_noise_rps = 0.002;
  fl.vision_yaw_scale_error = -0.012;
  EgoMotionOptions opt;
  opt.gyro_calibration.bias_rps = fl.gyro_bias;
  opt.gyro_calibration.bias_sigma_rps = 0.02 * M_PI / 180;
  const Flight f = fly<S>(traj, opt, fl);
  REQUIRE(valid_count(f) == f.est.size());
  double vision = 0;
  for (const auto& e : f.est) vision += e.vision_yaw_rate_rps;
  vision /= double(f.est.size());
  const double heading_err_deg = (f.est.back().yaw_rad - traj(fl.seconds).yaw) * 180 / M_PI;
  const double bias_err_dps = (f.est.back().gyro_bias_rps.z() - fl.gyro_bias.z()) * 180 / M_PI;
  INFO("vision yaw " << (vision - rate) * 180 / M_PI << " deg/s off; heading " << heading_err_deg << " deg, z bias "
                     << bias_err_dps << " deg/s off after 30 s");
  CHECK((vision - rate) * 180 / M_PI == Approx(-0.36).margin(0.05));  // the field does read slow
  CHECK(std::abs(heading_err_deg) < 1.5);
  CHECK(std::abs(bias_err_dps) < 0.1);
}

namespace {
// A level flight that turns left at a varying rate, ω = 0.5 + 0.3·sin(0.4t) rad/s, with a body
// velocity (0.4 + 0.2·sin(0.25t), 0.15·cos(0.35t)) m/s at 1 m: ω·vₓ/h and ω·v_y/h both vary,
// and ω·vₓ/h has a mean (0.2/s²), so a motion-coupled vision yaw error has one too. Positions
// integrated on a 1-ms grid (no closed form), linearly interpolated.
Trajectory varying_turns(double seconds) {
  const double step = 1e-3;
  auto yaw = [](double t) { return 0.5 * t + 0.75 * (1 - std::cos(0.4 * t)); };
  auto v_world = [&](double t) -> Eigen::Vector2d {  // not auto: an Eigen product of temporaries
    return Eigen::Rotation2Dd(yaw(t)).toRotationMatrix() *
           Eigen::Vector2d(0.4 + 0.2 * std::sin(0.25 * t), 0.15 * std::cos(0.35 * t));
  };
  const double t0 = -1.0;
  const std::size_t n = std::size_t((seconds + 2.0) / step) + 2;
  auto xy = std::make_shared<std::vector<Eigen::Vector2d>>(n);
  (*xy)[0].setZero();
  for (std::size_t i = 1; i < n; ++i) {
    const double ta = t0 + double(i - 1) * step;
    (*xy)[i] = (*xy)[i - 1] + 0.5 * step * (v_world(ta) + v_world(ta + step));
  }
  return [xy, yaw, t0, step, n](double t) {
    const double u = std::clamp((t - t0) / step, 0.0, double(n - 2));
    const std::size_t i = std::size_t(u);
    const Eigen::Vector2d p = (*xy)[i] + (u - double(i)) * ((*xy)[i + 1] - (*xy)[i]);
    Pose pose;
    pose.centre_w = Eigen::Vector3d(p.x(), p.y(), -1.0);
    pose.yaw = yaw(t);
    return pose;
  };
}

struct HeadingRun {
  double heading_err_deg = 0, heading_sigma_deg = 0, bias_err_20s_dps = 0, vision_err_dps = 0;
};

template <class S>
HeadingRun fly_heading(const Trajectory& traj, const EgoMotionOptions& opt, const FlightOptions& fl) {
  const Flight f = fly<S>(traj, opt, fl);
  HeadingRun r;
  REQUIRE(valid_count(f) == f.est.size());
  double vision = 0;
  for (std::size_t i = 0; i < f.est.size(); ++i) {
    vision += f.est[i].vision_yaw_rate_rps - f.yaw_rate_true[i];
    if (f.est[i].t_s <= 20.0 + 1e-9) r.bias_err_20s_dps = (f.est[i].gyro_bias_rps.z() - fl.gyro_bias.z()) * 180 / M_PI;
  }
  r.vision_err_dps = vision / double(f.est.size()) * 180 / M_PI;
  r.heading_err_deg = wrap_angle(f.est.back().yaw_rad - (traj(fl.seconds).yaw - traj(0).yaw)) * 180 / M_PI;
  r.heading_sigma_deg = f.est.back().yaw_sigma_rad * 180 / M_PI;
  return r;
}
}  // namespace

// Issue 27's done criteria on a flight whose yaw rate and ω·v/h vary. The field reads the yaw
// increment (1 + k·v/h) times its size with the k a real 320×240 flight's fields showed (+0.03,
// −0.15 s): here a mean vision error of +0.27 °/s, within the real flight's −0.17…−0.32. The gyro
// has a bias of 0.15–0.3 °/s per axis and white noise 0.002 rad/s; the vectors 0.1 px of noise (a
// sub-pixel source: the vision then carries most of each increment). The heading must also stay
// within 3σ of its own sigma_yaw. Measured (double; float within 0.001°): 0.71°, 0.13° and 1.30°.
// The code before the coupling state and the heading's correction (ce86f11, this test ported to
// it) gives 1.22°, 6.09° and 7.68° (the bias 0.56 °/s off): all three sections fail there. With the
// same k at 0.6 m (a mean vision error of 0.45 °/s, above the measured size) the last reads 1.75°.
TEMPLATE_TEST_CASE("A motion-coupled vision yaw error is learnt, not taken for gyro bias or heading", "[pipeline][yaw]", float,
                   double) {
  using S = TestType;
  FlightOptions fl;
  fl.seconds = 30;
  fl.gyro_bias = Eigen::Vector3d(0.0045, -0.0026, 0.0052);  // 0.26, −0.15, 0.30 °/s
  fl.gyro_noise_rps = 0.002;
  fl.field.noise_px = 0.1;
  const Trajectory traj = varying_turns(fl.seconds);
  const Eigen::Vector2d k_true(0.03, -0.15);

  SECTION("unbiased vision, no calibration: the bias within 0.05 deg/s in 20 s, the heading within 1 deg") {
    const HeadingRun r = fly_heading<S>(traj, EgoMotionOptions{}, fl);
    INFO("heading " << r.heading_err_deg << " deg (sigma " << r.heading_sigma_deg << "), bias " << r.bias_err_20s_dps
                    << " deg/s off at 20 s, vision " << r.vision_err_dps << " deg/s");
    CHECK(std::abs(r.bias_err_20s_dps) < 0.05);
    CHECK(std::abs(r.heading_err_deg) < 1.0);
    CHECK(std::abs(r.heading_err_deg) < 3 * r.heading_sigma_deg);
  }
  fl.vision_yaw_coupling_s = k_true;
  SECTION("the coupled error with a calibration (sigma 0.02 deg/s): the heading within 1.5 deg over 30 s") {
    EgoMotionOptions opt;
    opt.gyro_calibration.bias_rps = fl.gyro_bias;
    opt.gyro_calibration.bias_sigma_rps = 0.02 * M_PI / 180;
    const HeadingRun r = fly_heading<S>(traj, opt, fl);
    INFO("heading " << r.heading_err_deg << " deg (sigma " << r.heading_sigma_deg << "), vision " << r.vision_err_dps
                    << " deg/s");
    CHECK(r.vision_err_dps == Approx(0.27).margin(0.05));  // the field does read the error
    CHECK(std::abs(r.heading_err_deg) < 1.5);
    CHECK(std::abs(r.heading_err_deg) < 3 * r.heading_sigma_deg);
  }
  SECTION("the coupled error without a calibration: the heading within 1.5 deg over 30 s") {
    const HeadingRun r = fly_heading<S>(traj, EgoMotionOptions{}, fl);
    INFO("heading " << r.heading_err_deg << " deg (sigma " << r.heading_sigma_deg << "), bias " << r.bias_err_20s_dps
                    << " deg/s off at 20 s, vision " << r.vision_err_dps << " deg/s");
    CHECK(std::abs(r.heading_err_deg) < 1.5);
    CHECK(std::abs(r.heading_err_deg) < 3 * r.heading_sigma_deg);
  }
}

// sigma_yaw is the heading error's σ: over flights whose gyro z bias and vision yaw errors are drawn
// from the filter's own priors (YawFusionOptions: b 0.01 rad/s, s 0.02, k 0.1 s), the heading error
// over σ has an RMS near 1. Measured 0.70 over these 16 flights (±0.18 from the count alone; the
// fixed flight path makes it a little conservative); a σ twice as large reads 0.35, half 1.39.
TEST_CASE("The heading's sigma is the size of the heading's error", "[pipeline][yaw]") {
  const Trajectory traj = varying_turns(10);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n(0, 1);
  double sum_z2 = 0;
  const int flights = 16;
  for (int i = 0; i < flights; ++i) {
    FlightOptions fl;
    fl.seconds = 10;
    const YawFusionOptions prior;
    fl.gyro_bias = Eigen::Vector3d(0.003 * n(rng), 0.003 * n(rng), prior.initial_bias_sigma_rps * n(rng));
    fl.vision_yaw_scale_error = prior.vision_scale_sigma * n(rng);
    fl.vision_yaw_coupling_s = prior.vision_coupling_sigma_s * Eigen::Vector2d(n(rng), n(rng));
    fl.gyro_noise_rps = 0.002;
    fl.field.noise_px = 0.1;
    fl.field.seed = std::uint64_t(100 + i);
    const HeadingRun r = fly_heading<double>(traj, EgoMotionOptions{}, fl);
    INFO("flight " << i << ": heading " << r.heading_err_deg << " deg, sigma " << r.heading_sigma_deg);
    REQUIRE(r.heading_sigma_deg > 0);
    sum_z2 += (r.heading_err_deg / r.heading_sigma_deg) * (r.heading_err_deg / r.heading_sigma_deg);
  }
  const double rms_z = std::sqrt(sum_z2 / flights);
  INFO("RMS of heading error / sigma: " << rms_z);
  CHECK(rms_z > 0.5);
  CHECK(rms_z < 1.25);
}
