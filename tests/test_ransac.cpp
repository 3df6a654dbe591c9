// Robust estimator against synthetic fields with known truth. Tolerances come from the noise
// model: for k inliers with per-coordinate noise σ, least squares gives σ_θ = σ / sqrt(Σ|p̃|²) and
// σ_t = sqrt(σ²/k + σ_θ²·|p̄|²) at the image origin; we accept 5 standard deviations.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>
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
Bounds analytic_sigma(const std::vector<MotionVector<double>>& f, const std::vector<std::uint8_t>& inl, double sigma) {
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

// The estimators offer the closed-form information matrix and weight sum (the covariance's fast
// path): a signature drifting from the trait's would silently fall back to the per-datum loop.
static_assert(detail::has_inlier_information<SE2Estimator<float>>::value, "SE2Estimator: inlier_information");
static_assert(detail::has_inlier_information<Sim2Estimator<double>>::value, "Sim2Estimator: inlier_information");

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

TEST_CASE("Same seed, same result, different seed, same answer", "[ransac]") {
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
  auto fit = [&](const std::vector<MV>& f) { return fit_field_se2(MotionFieldView<S>(f.data(), f.size(), 0.0), opt, ws); };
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
  InlineVectorLayout layout = InlineVectorLayout::h264(480, 480);
  REQUIRE(layout.mb_cols() == 30);
  REQUIRE(layout.stride_records() == 31);
  REQUIRE(layout.bytes_per_frame() == 31 * 30 * 4);
  InlineVectorLayout odd = InlineVectorLayout::h264(1640, 1232);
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

namespace {
// The smallest policy ransac() accepts (PoseLib style): a 2-D translation, one-point samples, no
// optional hook at all. It counts its residual evaluations, which is the work the loop does.
struct TranslationOnly {
  using Scalar = double;
  struct Model {
    using Scalar = double;
    static constexpr int dof = 2;
    Eigen::Vector2d t = Eigen::Vector2d::Zero();
  };
  static constexpr std::size_t sample_size = 1;
  static constexpr int dof = 2;
  const std::vector<Eigen::Vector2d>* d = nullptr;
  mutable std::size_t evaluations = 0;
  std::size_t num_data() const { return d->size(); }
  double weight(std::size_t) const { return 1.0; }
  bool minimal_solve(const std::uint32_t* s, Model& m) const {
    m.t = (*d)[s[0]];
    return true;
  }
  double squared_error(const Model& m, std::size_t i) const {
    ++evaluations;
    return ((*d)[i] - m.t).squaredNorm();
  }
};

std::vector<Eigen::Vector2d> translation_data(std::size_t n, double outliers, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, 0.3);
  std::uniform_real_distribution<double> u(-50, 50);
  std::vector<Eigen::Vector2d> d(n);
  for (std::size_t i = 0; i < n; ++i)
    d[i] = double(i) < outliers * double(n) ? Eigen::Vector2d(u(rng), u(rng)) : Eigen::Vector2d(3 + noise(rng), -2 + noise(rng));
  return d;
}
}  // namespace

TEST_CASE("A policy with no optional hook runs, its covariance is unknown (NaN), never zero", "[ransac]") {
  const auto data = translation_data(400, 0.4, seed_from("hookless"));
  TranslationOnly est;
  est.d = &data;
  RansacWorkspace ws(data.size());
  RansacOptions opt;
  opt.max_error_px = 1.5;
  const auto r = ransac(est, opt, ws);
  REQUIRE(r.ok());
  // No least squares: the model is the best sample, within the noise (σ = 0.3) of the truth.
  CHECK((r.model.t - Eigen::Vector2d(3, -2)).norm() < 1.0);
  CHECK(r.num_inliers >= 220);  // 240 inliers, ≥ 92 % of them within 1.5 px of any one of them
  CHECK(r.num_inliers <= 250);
  for (std::size_t i = 0; i < 160; ++i)
    if (r.inlier_mask[i]) CHECK((data[i] - Eigen::Vector2d(3, -2)).norm() < 5);  // no outlier taken in
  CHECK_FALSE(r.has_covariance());
  CHECK(std::isnan(r.covariance(0, 0)));
  CHECK(std::isnan(r.covariance(1, 1)));
  CHECK(r.residual_rms > 0);
  // The library's own SE(2) policy has the hooks: a finite covariance.
  const Sim2d truth(1.0, 0.01, Eigen::Vector2d(2.0, -1.0));
  FieldSpec spec;
  spec.noise_px = 0.5;
  const auto field = make_field<double>(truth, spec, seed_from("hooked"));
  FieldFitWorkspace<double> fws(field.size());
  const auto s = fit_field_se2(MotionFieldView<double>(field.data(), field.size(), 0.0), RansacOptions{}, fws);
  REQUIRE(s.ok());
  CHECK(s.has_covariance());
  CHECK(s.covariance(0, 0) > 0);
}

TEST_CASE("The early bail-out changes the work done, not the result", "[ransac]") {
  const auto data = translation_data(600, 0.6, seed_from("bailout"));
  RansacOptions opt;
  opt.max_error_px = 1.5;
  opt.adaptive = false;
  opt.min_iterations = opt.max_iterations = 300;
  RansacWorkspace ws(data.size());
  TranslationOnly with, without;
  with.d = without.d = &data;
  opt.early_bailout = true;
  const auto a = ransac(with, opt, ws);
  const std::vector<std::uint8_t> mask_a(a.inlier_mask.begin(), a.inlier_mask.end());
  opt.early_bailout = false;
  const auto b = ransac(without, opt, ws);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  CHECK(a.iterations == b.iterations);
  CHECK(a.best_iteration == b.best_iteration);
  CHECK(a.model.t == b.model.t);
  CHECK(a.cost == b.cost);
  CHECK(a.num_inliers == b.num_inliers);
  CHECK(std::equal(mask_a.begin(), mask_a.end(), b.inlier_mask.begin()));
  // 300 samples of 600 points: without the bail-out every sample is scored in full (180,000
  // evaluations plus the final pass). With it, a sample drawn from the 60 % outliers (cost ≈ n·τ²)
  // stops once it passes the best's cost, ≈ (0.6 + 0.4·E[e²]/τ²)·n·τ² with E[e²] = 4·0.3² for a
  // best that is itself a noisy inlier: after ~66 % of the points. Expected total ≈ (0.4 + 0.6·0.66)
  // = 0.80 of the full count (measured 0.73); 0.85 is the bound.
  INFO("evaluations with " << with.evaluations << ", without " << without.evaluations);
  CHECK(without.evaluations >= 300 * 600);
  CHECK(double(with.evaluations) < 0.85 * double(without.evaluations));
  // The vectorised SE(2) policy: the same result either way.
  FieldSpec spec;
  spec.noise_px = 0.5;
  spec.outlier_ratio = 0.5;
  const auto field = make_field<double>(Sim2d(1.0, 0.02, Eigen::Vector2d(5, -3)), spec, seed_from("bailout se2"));
  FieldFitWorkspace<double> fws(field.size());
  const MotionFieldView<double> view(field.data(), field.size(), 0.0);
  RansacOptions o2;
  const auto c = fit_field_se2(view, o2, fws);
  const auto c_t = c.model.translation();
  const auto c_iter = c.iterations;
  o2.early_bailout = false;
  const auto d = fit_field_se2(view, o2, fws);
  CHECK(c_iter == d.iterations);
  CHECK(c_t == d.model.translation());
  CHECK(c.num_inliers == d.num_inliers);
}
