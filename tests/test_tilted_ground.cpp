// The fit of motion plus ground tilt (solvers/tilted_ground.hpp) against fields made from the
// model itself: exact recovery, a covariance that matches the scatter, the similarity's yaw bias
// it removes, and the Newton step's agreement with least squares.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "egoflow/core/solvers/tilted_ground.hpp"

using namespace egoflow;

namespace {
constexpr double kF = 530;  // px

struct Points {
  std::vector<double> sx, sy, dx, dy;
};

// A 30×30 grid of 16-px blocks centred on the optical axis, moved by the model, plus N(0, σ²).
Points make_points(const GroundMotion& m, double sigma, std::uint64_t seed) {
  Eigen::Matrix2d A;
  Eigen::Vector2d b;
  m.affine(kF, A, b);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  Points p;
  for (int r = 0; r < 30; ++r)
    for (int c = 0; c < 30; ++c) {
      const Eigen::Vector2d s(16 * c - 232, 16 * r - 232);
      const Eigen::Vector2d q = A * s + b + sigma * Eigen::Vector2d(n(rng), n(rng));
      p.sx.push_back(s.x()), p.sy.push_back(s.y()), p.dx.push_back(q.x()), p.dy.push_back(q.y());
    }
  return p;
}

AffineMoments moments_of(const Points& p) {
  AffineMoments mo;
  for (std::size_t i = 0; i < p.sx.size(); ++i) mo.add(1.0, p.sx[i], p.sy[i], p.dx[i], p.dy[i]);
  return mo;
}

GroundMotion motion(double tx, double ty, double theta, double gx, double gy, double log_s) {
  GroundMotion m;
  m.tx = tx, m.ty = ty, m.theta = theta, m.log_scale = log_s;
  m.tilt = Eigen::Vector2d(gx, gy);
  return m;
}

GroundMotion start_of(const GroundMotion& m) {  // what RANSAC would give: no tilt, rough values
  return motion(m.tx + 0.5, m.ty - 0.5, m.theta + 0.002, 0, 0, 0);
}
}  // namespace

TEST_CASE("The tilted-ground fit recovers an exact field", "[tilted_ground]") {
  TiltPrior none;
  none.sigma_rad = 0;  // no prior: exact data must come back exactly
  const GroundMotion truth = motion(17.7, -6.0, 0.012, 0.010, -0.020, 0.004);
  const AffineMoments mo = moments_of(make_points(truth, 0, 1));
  const TiltedGroundFit fit = fit_ground_motion(mo, kF, start_of(truth), true, true, none, 6);
  REQUIRE(fit.ok);
  CHECK(fit.motion.tx == Approx(truth.tx).margin(1e-8));
  CHECK(fit.motion.ty == Approx(truth.ty).margin(1e-8));
  CHECK(fit.motion.theta == Approx(truth.theta).margin(1e-10));
  CHECK(fit.motion.tilt.x() == Approx(truth.tilt.x()).margin(1e-8));
  CHECK(fit.motion.tilt.y() == Approx(truth.tilt.y()).margin(1e-8));
  CHECK(fit.motion.log_scale == Approx(truth.log_scale).margin(1e-10));
  CHECK(fit.residual_rms < 1e-4);  // from moments: Σ|q|² ≈ 1e8 px² cancels to ~1e-8
  // The scale held at its true value: the same answer from five parameters.
  const GroundMotion level = motion(17.7, -6.0, 0.012, 0.010, -0.020, 0.0);
  const TiltedGroundFit held = fit_ground_motion(moments_of(make_points(level, 0, 1)), kF, start_of(level), false, true, none, 6);
  REQUIRE(held.ok);
  CHECK(held.motion.tilt.y() == Approx(level.tilt.y()).margin(1e-8));
  CHECK(held.motion.log_scale == 0.0);
  CHECK(held.covariance(3, 3) == 0.0);  // not fitted
  // Restricted to a direction: that component of g comes back, the other stays at the start's.
  TiltPrior across;
  across.sigma_rad = 0;
  across.direction = Eigen::Vector2d(0, 1);
  const TiltedGroundFit one = fit_ground_motion(mo, kF, start_of(truth), true, true, across, 6);
  REQUIRE(one.ok);
  CHECK(one.motion.tilt.x() == 0.0);
  CHECK(one.covariance(5, 5) == 0.0);
  // Without g_x (0.01) in the model its divergence goes to the scale and its trace term: the fit
  // is no longer exact, but θ and g_y stay close.
  CHECK(one.motion.tilt.y() == Approx(truth.tilt.y()).margin(2e-3));
  CHECK(one.motion.theta == Approx(truth.theta).margin(2e-4));
}

TEST_CASE("The tilt fit removes the similarity's yaw bias, and its covariance matches the scatter", "[tilted_ground]") {
  // 1 m/s over 1 m at 30 fps (17.7 px per frame) across a ground tilted by 0.5° in g_y: a
  // similarity fit takes the antisymmetric half of t·gᵀ/f for rotation, −t_x·g_y/2 = 7.7e-5 rad.
  const double sigma = 0.3;
  const GroundMotion truth = motion(17.7, 0.0, 0.0, 0.0, -0.5 * M_PI / 180, 0.0);
  const double bias = -truth.tx * truth.tilt.y() / (2 * kF);
  const TiltPrior opt;
  double sum_tilt = 0, sum_sim = 0, sum_z2 = 0;
  const int runs = 200;
  for (int k = 0; k < runs; ++k) {
    const AffineMoments mo = moments_of(make_points(truth, sigma, 100 + std::uint64_t(k)));
    const TiltedGroundFit fit = fit_ground_motion(mo, kF, start_of(truth), false, true, opt);
    const TiltedGroundFit sim = fit_ground_motion(mo, kF, start_of(truth), false, false, opt);
    REQUIRE(fit.ok);
    REQUIRE(sim.ok);
    sum_tilt += fit.motion.theta;
    sum_sim += sim.motion.theta;
    sum_z2 += std::pow(fit.motion.tilt.y() - truth.tilt.y(), 2) / fit.covariance(5, 5);
    CHECK(fit.theta_variance_inflation >= 1.0);
    CHECK(sim.motion.tilt.isZero());
  }
  // Means over 200 runs: the similarity's carries the bias, the tilt fit's is ±4 σ/√200 of 0.
  const TiltedGroundFit one = fit_ground_motion(moments_of(make_points(truth, sigma, 7)), kF, start_of(truth), false, true, opt);
  const double theta_sd = std::sqrt(one.covariance(2, 2));
  CHECK(std::abs(sum_tilt / runs) < 4 * theta_sd / std::sqrt(double(runs)));
  CHECK(sum_sim / runs == Approx(bias).epsilon(0.1));
  CHECK(bias > 10 * theta_sd / std::sqrt(double(runs)));  // the test can tell them apart
  // Normalised squared errors of g_y average 1 (χ² with 200 degrees of freedom: ±0.3 at 3σ).
  CHECK(sum_z2 / runs == Approx(1.0).margin(0.3));
}

TEST_CASE("Without motion the tilt is unobservable and the prior holds it at zero", "[tilted_ground]") {
  const GroundMotion truth = motion(0.0, 0.0, 0.02, 0.0, 0.0, 0.01);
  const AffineMoments mo = moments_of(make_points(truth, 0.2, 3));
  const TiltedGroundFit fit = fit_ground_motion(mo, kF, motion(0.3, -0.2, 0.0, 0, 0, 0), true, true, TiltPrior{});
  REQUIRE(fit.ok);
  CHECK(fit.motion.tilt.norm() < 1e-3);
  CHECK(fit.motion.theta == Approx(0.02).margin(1e-4));
  // The tilt's σ is the prior's.
  CHECK(std::sqrt(fit.covariance(4, 4)) == Approx(TiltPrior{}.sigma_rad).epsilon(0.05));
  // Too few points, or none: refused, not a guess.
  AffineMoments few;
  few.add(1, 0, 0, 1, 1);
  CHECK_FALSE(fit_ground_motion(few, kF, truth, true, true).ok);
  CHECK_FALSE(fit_ground_motion(AffineMoments{}, kF, truth, true, true).ok);
}

TEST_CASE("A Newton step with unit curvature is the least-squares step", "[tilted_ground]") {
  // With M = I and g = q − prediction per point (a Gaussian likelihood), the Newton step on the
  // curvature moments is Gauss–Newton on the same points: both converge to the same fit.
  const GroundMotion truth = motion(-9.0, 12.0, -0.03, 0.02, 0.01, -0.006);
  const Points p = make_points(truth, 0.25, 11);
  const TiltPrior opt;
  const TiltedGroundFit ls = fit_ground_motion(moments_of(p), kF, start_of(truth), true, true, opt, 8);
  REQUIRE(ls.ok);
  // The likelihood in σ² units (curvature I, gradient r) with the least-squares fit's σ², which
  // also sets its prior's weight σ²/σ_g².
  const double sigma2 = std::pow(ls.residual_rms, 2) * 2 * 900 / (2 * 900 - 6);
  const double prior = sigma2 / (opt.sigma_rad * opt.sigma_rad);
  GroundMotion m = start_of(truth);
  Eigen::Matrix<double, 6, 6> H;
  for (int it = 0; it < 8; ++it) {
    Eigen::Matrix2d A;
    Eigen::Vector2d b;
    m.affine(kF, A, b);
    CurvatureMoments cm;
    for (std::size_t i = 0; i < p.sx.size(); ++i) {
      const double x = p.sx[i], y = p.sy[i];
      const Eigen::Vector2d r = Eigen::Vector2d(p.dx[i], p.dy[i]) - (A * Eigen::Vector2d(x, y) + b);
      const double mono[6] = {x * x, x * y, x, y * y, y, 1};
      for (int c = 0; c < 6; ++c) cm.m[0][c] += mono[c], cm.m[2][c] += mono[c];  // M = I: m01 = 0
      const double lin[3] = {x, y, 1};
      for (int c = 0; c < 3; ++c) cm.g[0][c] += r.x() * lin[c], cm.g[1][c] += r.y() * lin[c];
    }
    REQUIRE(ground_motion_newton_step(cm, kF, true, true, prior, opt, m, H));
  }
  CHECK(m.tx == Approx(ls.motion.tx).margin(1e-7));
  CHECK(m.ty == Approx(ls.motion.ty).margin(1e-7));
  CHECK(m.theta == Approx(ls.motion.theta).margin(1e-9));
  CHECK(m.tilt.x() == Approx(ls.motion.tilt.x()).margin(1e-7));
  CHECK(m.tilt.y() == Approx(ls.motion.tilt.y()).margin(1e-7));
  CHECK(m.log_scale == Approx(ls.motion.log_scale).margin(1e-9));
  // Its covariance σ²·H⁻¹ is the least-squares one.
  const TiltedGroundFit r = ground_motion_result(m, H, true, true, sigma2);
  REQUIRE(r.ok);
  for (int k = 0; k < 6; ++k) CHECK(r.covariance(k, k) == Approx(ls.covariance(k, k)).epsilon(1e-3));
}
