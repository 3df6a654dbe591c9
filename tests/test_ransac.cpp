// Robust estimator against synthetic fields with known truth. Tolerances come from the noise
// model: for k inliers with per-coordinate noise σ, least squares gives σ_θ = σ / sqrt(Σ|p̃|²) and
// σ_t = sqrt(σ²/k + σ_θ²·|p̄|²) at the image origin; we accept 5 standard deviations.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

#include "egoflow/egoflow.hpp"
#include "support/synthetic.hpp"

using namespace egoflow;
using egoflow::testing::FieldSpec;
using egoflow::testing::make_field;
using egoflow::testing::seed_from;

namespace {

struct Bounds {
  double theta, t;
};

// Analytic 1-σ bounds of the least-squares SE(2) on the inliers of a 480×480 grid.
Bounds analytic_sigma(const std::vector<MotionVector<double>>& f, const std::vector<std::uint8_t>& inl,
                      double sigma) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  double k = 0;
  for (std::size_t i = 0; i < f.size(); ++i)
    if (inl[i]) mean += f[i].centre_px, ++k;
  mean /= k;
  double spread = 0;
  for (std::size_t i = 0; i < f.size(); ++i)
    if (inl[i]) spread += (f[i].centre_px - mean).squaredNorm();
  const double st = sigma / std::sqrt(spread);
  return {st, std::sqrt(sigma * sigma / k + st * st * mean.squaredNorm())};
}

template <class S>
std::vector<MotionVector<S>> cast_field(const std::vector<MotionVector<double>>& f) {
  std::vector<MotionVector<S>> out(f.size());
  for (std::size_t i = 0; i < f.size(); ++i) {
    out[i].centre_px = f[i].centre_px.cast<S>();
    out[i].displacement_px = f[i].displacement_px.cast<S>();
  }
  return out;
}

}  // namespace

TEMPLATE_TEST_CASE("SE2 fit: noise sweep 0-2 px and outliers 0-85 %", "[ransac]", float, double) {
  using S = TestType;
  const Sim2d truth(1.0, 0.035, Eigen::Vector2d(-6.3, 4.1));  // 2° yaw, a few px of translation
  for (const double sigma : {0.0, 0.25, 0.5, 1.0, 2.0}) {
    for (const double outliers : {0.0, 0.3, 0.5, 0.7, 0.85}) {
      FieldSpec spec;
      spec.noise_px = sigma;
      spec.outlier_ratio = outliers;
      std::vector<std::uint8_t> inl;
      const std::string name = "se2 sweep " + std::to_string(sigma) + " " + std::to_string(outliers);
      const auto fd = make_field<double>(truth, spec, seed_from(name), &inl);
      const auto field = cast_field<S>(fd);
      RansacOptions opt;
      opt.max_error_px = std::max(1.0, 3.0 * sigma);
      opt.seed = seed_from(name);
      FieldFitWorkspace<S> ws(field.size());
      const auto res = fit_field_se2(MotionFieldView<S>(field.data(), field.size(), 0.0), opt, ws);
      INFO("sigma " << sigma << " outliers " << outliers << " status " << to_string(res.status));
      REQUIRE(res.ok());
      // Nearly every true inlier is kept, and few outliers get in (a random vector lands within τ
      // of the model with probability about π τ² / (128 px)²).
      std::size_t true_kept = 0, false_in = 0, n_in = 0;
      for (std::size_t i = 0; i < field.size(); ++i) {
        n_in += inl[i];
        if (res.inlier_mask[i] && inl[i]) ++true_kept;
        if (res.inlier_mask[i] && !inl[i]) ++false_in;
      }
      CHECK(double(true_kept) >= 0.97 * double(n_in));
      CHECK(double(false_in) <= 0.02 * double(field.size()) + 3);
      const Bounds b = analytic_sigma(fd, inl, std::max(sigma, 1e-3));
      // Each admitted outlier has a residual below τ and moves the least squares by at most
      // τ/k in translation and τ·r_max/Σ|p̃|² in angle (r_max ≈ 340 px from the centroid).
      const double k = double(true_kept);
      const double spread = b.theta > 0 ? std::pow(std::max(sigma, 1e-3) / b.theta, 2) : 1.0;
      const double contam_t = double(false_in) * opt.max_error_px / k * 2.0;
      const double contam_th = double(false_in) * opt.max_error_px * 340.0 / spread;
      // float rounding of ~300 px coordinates adds ~1e-4 px
      const double fl = std::is_same<S, float>::value ? 2e-4 : 1e-9;
      CHECK(std::abs(double(res.model.angle()) - truth.angle()) < 5 * b.theta + contam_th + fl / 200);
      CHECK((res.model.translation().template cast<double>() - truth.translation()).norm() <
            5 * b.t + contam_t + contam_th * 340.0 + fl);
      if (sigma > 0) {
        // The covariance agrees with the analytic variance within sampling error.
        CHECK(std::sqrt(double(res.covariance(2, 2))) == Approx(b.theta).epsilon(0.35));
      }
    }
  }
}

TEMPLATE_TEST_CASE("Similarity fit recovers the scale of a height change", "[ransac]", float, double) {
  using S = TestType;
  for (const double scale : {0.95, 1.0, 1.04}) {
    const Sim2d truth(scale, -0.02, Eigen::Vector2d(240 * (1 - scale) + 3.0, 240 * (1 - scale) - 1.5));
    FieldSpec spec;
    spec.noise_px = 0.5;
    spec.outlier_ratio = 0.5;
    std::vector<std::uint8_t> inl;
    const auto field = cast_field<S>(make_field<double>(truth, spec, seed_from("sim" + std::to_string(scale)), &inl));
    RansacOptions opt;
    opt.max_error_px = 1.5;
    FieldFitWorkspace<S> ws(field.size());
    const auto res = fit_field_sim2(MotionFieldView<S>(field.data(), field.size(), 0.0), opt, ws);
    REQUIRE(res.ok());
    // σ_s ≈ σ / sqrt(Σ|p̃|²) ≈ 0.5 / (sqrt(450)·196) ≈ 1.2e-4
    CHECK(std::abs(double(res.model.scale()) - scale) < 6e-4);
    CHECK(std::abs(double(res.model.angle()) + 0.02) < 6e-4);
    CHECK(std::sqrt(double(res.covariance(3, 3))) < 3e-4);
  }
}

TEMPLATE_TEST_CASE("2-pixel quantised vectors like the Pi encoder's", "[ransac]", float, double) {
  using S = TestType;
  // With a rotation the rounding error varies over the field and behaves like uniform noise of
  // σ = 2/√12 ≈ 0.58 px per coordinate; the threshold must admit the ±1 px rounding.
  const Sim2d truth(1.0, 0.021, Eigen::Vector2d(7.3, -3.7));
  FieldSpec spec;
  spec.quantum_px = 2.0;
  spec.clamp_px = 64.0;
  spec.outlier_ratio = 0.3;
  spec.noise_px = 0.25;
  std::vector<std::uint8_t> inl;
  const auto fd = make_field<double>(truth, spec, seed_from("quantised"), &inl);
  const auto field = cast_field<S>(fd);
  RansacOptions opt;
  opt.max_error_px = 2.5;
  FieldFitWorkspace<S> ws(field.size());
  const auto res = fit_field_se2(MotionFieldView<S>(field.data(), field.size(), 0.0), opt, ws);
  REQUIRE(res.ok());
  const Bounds b = analytic_sigma(fd, inl, std::sqrt(4.0 / 12.0 + 0.0625));
  CHECK(std::abs(double(res.model.angle()) - truth.angle()) < 5 * b.theta);
  CHECK((res.model.translation().template cast<double>() - truth.translation()).norm() < 5 * b.t);
}

TEST_CASE("Adaptive termination stops at exactly N = log(1-p)/log(1-e^2) samples", "[ransac]") {
  const Sim2d truth(1.0, 0.01, Eigen::Vector2d(2.0, -1.0));
  for (const double outliers : {0.2, 0.5, 0.7}) {
    FieldSpec spec;
    spec.outlier_ratio = outliers;  // noise-free inliers, uniform outliers
    const auto field = make_field<double>(truth, spec, seed_from("termination" + std::to_string(outliers)));
    RansacOptions opt;
    opt.max_error_px = 0.5;
    opt.confidence = 0.99;
    opt.min_iterations = 1;
    opt.local_optimization_steps = 0;
    FieldFitWorkspace<double> ws(field.size());
    const auto res = fit_field_se2(MotionFieldView<double>(field.data(), field.size(), 0.0), opt, ws);
    REQUIRE(res.ok());
    const std::size_t n_in = field.size() - static_cast<std::size_t>(std::llround(outliers * double(field.size())));
    REQUIRE(res.num_inliers == n_in);
    const double eps = double(n_in) / double(field.size());
    const auto expected = static_cast<std::size_t>(std::ceil(std::log(0.01) / std::log(1 - eps * eps)));
    INFO("outliers " << outliers << " best at " << res.best_iteration);
    CHECK(res.iterations == std::max(expected, res.best_iteration + 1));
    CHECK(ransac_required_iterations(eps, 2, 0.99, 100000) == expected);
  }
  // Closed-form values: 50 % inliers, p = 0.99 → 17; all inliers → 0; none → the cap.
  CHECK(ransac_required_iterations(0.5, 2, 0.99, 1000) == 17);
  CHECK(ransac_required_iterations(1.0, 2, 0.99, 1000) == 0);
  CHECK(ransac_required_iterations(0.0, 2, 0.99, 1000) == 1000);
}

TEST_CASE("The paper's mode draws exactly 210 samples", "[ransac]") {
  FieldSpec spec;
  spec.noise_px = 0.5;
  spec.outlier_ratio = 0.5;
  const Sim2d truth(1.0, 0.0, Eigen::Vector2d(4.0, 0.0));
  const auto field = make_field<double>(truth, spec, seed_from("paper"));
  FieldFitWorkspace<double> ws(field.size());
  const auto res = fit_field_se2(MotionFieldView<double>(field.data(), field.size(), 0.0), RansacOptions::paper(), ws);
  REQUIRE(res.ok());
  CHECK(res.iterations == 210);
  CHECK((res.model.translation() - truth.translation()).norm() < 0.2);
}

TEST_CASE("Same seed, same result; different seed, same answer", "[ransac]") {
  FieldSpec spec;
  spec.noise_px = 1.0;
  spec.outlier_ratio = 0.6;
  const Sim2d truth(1.0, 0.05, Eigen::Vector2d(-10.0, 3.0));
  const auto field = make_field<double>(truth, spec, seed_from("reproducible"));
  FieldFitWorkspace<double> ws(field.size());
  MotionFieldView<double> view(field.data(), field.size(), 0.0);
  RansacOptions opt;
  opt.max_error_px = 3.0;
  const auto a = fit_field_se2(view, opt, ws);
  const auto b = fit_field_se2(view, opt, ws);
  CHECK(a.iterations == b.iterations);
  CHECK(a.model.translation() == b.model.translation());
  opt.seed = 12345;
  const auto c = fit_field_se2(view, opt, ws);
  CHECK((c.model.translation() - a.model.translation()).norm() < 0.05);
}

TEMPLATE_TEST_CASE("Degenerate fields give a status, never a NaN", "[ransac]", float, double) {
  using S = TestType;
  using MV = MotionVector<S>;
  FieldFitWorkspace<S> ws(64);
  RansacOptions opt;
  auto fit = [&](const std::vector<MV>& f) {
    return fit_field_se2(MotionFieldView<S>(f.data(), f.size(), 0.0), opt, ws);
  };
  std::vector<MV> f;
  CHECK(fit(f).status == Status::too_few_vectors);  // empty
  f.resize(1);
  CHECK(fit(f).status == Status::too_few_vectors);  // one vector
  f.resize(10);
  for (auto& v : f) v.centre_px = {S(100), S(100)}, v.displacement_px = {S(2), S(0)};
  auto r = fit(f);
  CHECK(r.status == Status::degenerate);  // all at one point
  CHECK(std::isfinite(double(r.model.angle())));
  for (std::size_t i = 0; i < f.size(); ++i) f[i].centre_px = {S(16 * i), S(8)};
  for (std::size_t i = 2; i < f.size(); ++i) f[i].valid = false;
  CHECK(fit(f).status == Status::no_consensus);  // two usable vectors: below the minimum consensus
  for (auto& v : f) v.valid = true;
  CHECK(fit(f).status == Status::ok);
  f[3].displacement_px.x() = std::numeric_limits<S>::quiet_NaN();
  CHECK(fit(f).status == Status::non_finite_input);
  f[3].displacement_px.x() = std::numeric_limits<S>::infinity();
  CHECK(fit(f).status == Status::non_finite_input);
  f[3].displacement_px.x() = S(2);
  f[4].centre_px.y() = -std::numeric_limits<S>::infinity();
  CHECK(fit(f).status == Status::non_finite_input);
  // An invalid entry may hold anything.
  f[4].valid = false;
  CHECK(fit(f).status == Status::ok);
  // Too small a workspace is reported, not overrun.
  std::vector<MV> big(100);
  CHECK(fit(big).status == Status::workspace_too_small);
}

TEST_CASE("Minimal solvers reject coincident points and are exact", "[solvers]") {
  const Eigen::Vector2d p0(10, 20), p1(50, -5);
  const Sim2d t(1.3, 0.4, Eigen::Vector2d(3, -2));
  Sim2d s;
  REQUIRE(solve_sim2_minimal(p0, p1, Eigen::Vector2d(t * p0), Eigen::Vector2d(t * p1), 1.0, s));
  CHECK(std::abs(s.scale() - 1.3) < 1e-12);
  CHECK((s.translation() - t.translation()).norm() < 1e-12);
  SE2d g;
  CHECK_FALSE(solve_se2_minimal(p0, Eigen::Vector2d(p0 + Eigen::Vector2d(0.5, 0)), p0, p1, 1.0, g));
  CHECK_FALSE(solve_sim2_minimal(p0, p0, p0, p1, 1.0, s));
  const SE2d r(-0.7, Eigen::Vector2d(1, 1));
  REQUIRE(solve_se2_minimal(p0, p1, Eigen::Vector2d(r * p0), Eigen::Vector2d(r * p1), 1.0, g));
  CHECK(std::abs(g.angle() + 0.7) < 1e-12);
}

TEST_CASE("Raspivid inline layout: extra column skipped, little-endian SAD", "[field]") {
  InlineVectorLayout layout{480, 480, 16};
  REQUIRE(layout.mb_cols() == 30);
  REQUIRE(layout.stride_records() == 31);
  REQUIRE(layout.bytes_per_frame() == 31 * 30 * 4);
  InlineVectorLayout odd{1640, 1232, 16};
  CHECK(odd.mb_cols() == 103);  // ceil(1640/16)
  CHECK(odd.mb_rows() == 77);
  std::vector<std::uint8_t> buf(layout.bytes_per_frame(), 0);
  // Block (row 1, col 0) is record 31; mark the unused record 30 with junk.
  buf[30 * 4] = 0x7f;
  buf[31 * 4 + 0] = static_cast<std::uint8_t>(-6);
  buf[31 * 4 + 1] = 4;
  buf[31 * 4 + 2] = 0x34;
  buf[31 * 4 + 3] = 0x12;
  InlineVectorFieldView<float> view(buf.data(), layout, 1.5);
  REQUIRE(view.size() == 900);
  const auto mv = view[30];
  CHECK(mv.centre_px.x() == 7.5f);
  CHECK(mv.centre_px.y() == 23.5f);
  CHECK(mv.displacement_px.x() == -6.0f);
  CHECK(mv.displacement_px.y() == 4.0f);
  CHECK(mv.sad == 0x1234u);
  CHECK(view[29].displacement_px.x() == 0.0f);  // last real block of row 0, not the junk record
  CHECK(view.time_s() == 1.5);
}
