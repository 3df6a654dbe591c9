// The interval fit of rounded values (robust/dequantise.hpp) on fields made from the model itself:
// it recovers a motion that rounding hides from least squares, to within the Cramér–Rao bound of
// the rounded data, and its interval means stay inside their intervals.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "egoflow/core/robust/dequantise.hpp"

using namespace egoflow;

namespace {
constexpr double kF = 530, kQ = 2.0, kSigma = 0.3;

template <class S>
struct Rounded {
  std::vector<S> sx, sy, dx, dy;  // dst rounded to kQ
  std::vector<double> tx, ty;     // dst before rounding
  std::vector<S> jac;             // identity: the level frame is the raw one
  std::vector<std::uint8_t> mask;
  Correspondences<S> corr() const { return {sx.data(), sy.data(), dx.data(), dy.data(), nullptr, sx.size()}; }
};

// A 40×30 grid of 16-px blocks centred on the optical axis, moved by m, plus N(0, σ²), rounded.
template <class S>
Rounded<S> make(const GroundMotion& m, std::uint64_t seed) {
  Eigen::Matrix2d A;
  Eigen::Vector2d b;
  m.affine(kF, A, b);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, kSigma);
  Rounded<S> r;
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x) {
      const Eigen::Vector2d p(16.0 * x - 312, 16.0 * y - 232);
      const Eigen::Vector2d q = A * p + b + Eigen::Vector2d(noise(rng), noise(rng));
      r.sx.push_back(S(p.x())), r.sy.push_back(S(p.y()));
      r.tx.push_back(q.x()), r.ty.push_back(q.y());
      // The encoder rounds the displacement, the block centre is exact.
      r.dx.push_back(S(p.x() + kQ * std::round((q.x() - p.x()) / kQ)));
      r.dy.push_back(S(p.y() + kQ * std::round((q.y() - p.y()) / kQ)));
      r.jac.insert(r.jac.end(), {S(1), S(0), S(0), S(1)});
      r.mask.push_back(1);
    }
  return r;
}

// Fisher information about t_x of the rounded x components at the truth: Σ (φ(a) − φ(b))²/(σ²·P),
// a, b the interval's edges in σ from the prediction, P its probability.
double information_tx(const GroundMotion& m, const std::vector<double>& sx, const std::vector<double>& sy) {
  Eigen::Matrix2d A;
  Eigen::Vector2d b;
  m.affine(kF, A, b);
  const auto phi = [](double x) { return std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI); };
  double info = 0;
  for (std::size_t i = 0; i < sx.size(); ++i) {
    const double u = (A.row(0).dot(Eigen::Vector2d(sx[i], sy[i])) + b.x()) - sx[i];  // true displacement
    const double r = kQ * std::round(u / kQ);
    const double a = (r - kQ / 2 - u) / kSigma, c = a + kQ / kSigma;
    const double P = 0.5 * (std::erfc(a / std::sqrt(2.0)) - std::erfc(c / std::sqrt(2.0)));
    if (P > 1e-12) info += (phi(a) - phi(c)) * (phi(a) - phi(c)) / (kSigma * kSigma * P);
  }
  return info;
}

IntervalFitSettings settings(const TruncatedNormalMean& tn) {
  IntervalFitSettings s;
  s.table = &tn;
  s.focal_px = kF;
  return s;
}
}  // namespace

TEMPLATE_TEST_CASE("The interval fit recovers the motion that rounding hides from least squares", "[dequantise]", float, double) {
  using S = TestType;
  GroundMotion truth;
  truth.tx = 0.7, truth.ty = -0.45, truth.theta = 0.0015;
  const auto r = make<S>(truth, 7);
  const auto c = r.corr();
  const TruncatedNormalMean tn(kQ, kSigma);
  const AffineMoments rounded = affine_moments(c, r.mask.data());
  // The least-squares fit of the rounded values: what the interval fit must do better than.
  const TiltedGroundFit ls = fit_ground_motion(rounded, kF, GroundMotion{}, false, false, TiltPrior{}, 3);
  REQUIRE(ls.ok);

  std::vector<S> qx(r.dx), qy(r.dy);
  TiltedGroundFit fit;
  IntervalFit<S> interval(r.sx.size());
  REQUIRE(interval.fit(IntervalFitInput<S>{&c, r.jac.data(), Span<const std::uint8_t>(r.mask.data(), r.mask.size()), rounded,
                                           ls.motion, false, false, TiltPrior{}},
                       settings(tn), qx.data(), qy.data(), fit));
  // 4 σ of the Cramér–Rao bound of these rounded values (the tables' float precision adds ~1e-3 px).
  std::vector<double> sx(r.sx.begin(), r.sx.end()), sy(r.sy.begin(), r.sy.end());
  const double sd_tx = 1 / std::sqrt(information_tx(truth, sx, sy));
  const double tol = 4 * sd_tx + 2e-3;
  INFO("sd(t_x) bound " << sd_tx << " px; least squares off by " << ls.motion.tx - truth.tx << ", the interval fit by "
                        << fit.motion.tx - truth.tx << ", " << fit.motion.ty - truth.ty);
  CHECK(std::abs(fit.motion.tx - truth.tx) < tol);
  CHECK(std::abs(fit.motion.ty - truth.ty) < tol);
  CHECK(std::abs(fit.motion.theta - truth.theta) < tol / 200);  // the grid's half width ~ 200 px
  // Rounding moves least squares by far more: a fit that fell back to it would fail above.
  CHECK(std::abs(ls.motion.tx - truth.tx) > 2 * tol);
  // The interval means stay in their intervals and are nearer the unrounded values on average.
  double err_rounded = 0, err_means = 0;
  for (std::size_t i = 0; i < qx.size(); ++i) {
    CHECK(std::abs(double(qx[i]) - double(r.dx[i])) <= kQ / 2 + 1e-3);
    err_rounded += std::abs(double(r.dx[i]) - r.tx[i]);
    err_means += std::abs(double(qx[i]) - r.tx[i]);
  }
  CHECK(err_means < 0.6 * err_rounded);
}

TEMPLATE_TEST_CASE("The interval fit refuses what it cannot fit and leaves outliers' values alone", "[dequantise]", float,
                   double) {
  using S = TestType;
  GroundMotion truth;
  truth.tx = 0.5;
  auto r = make<S>(truth, 3);
  const auto corr = r.corr();
  const TruncatedNormalMean tn(kQ, kSigma);
  std::vector<S> qx(r.dx), qy(r.dy);
  TiltedGroundFit fit;
  IntervalFit<S> interval(r.sx.size());
  const auto span = [&] { return Span<const std::uint8_t>(r.mask.data(), r.mask.size()); };
  // Every tenth block an outlier: its value is not an interval of this model and stays as it came.
  for (std::size_t i = 0; i < r.mask.size(); i += 10) r.mask[i] = 0;
  AffineMoments rounded = affine_moments(r.corr(), r.mask.data());
  REQUIRE(interval.fit(IntervalFitInput<S>{&corr, r.jac.data(), span(), rounded, GroundMotion{}, false, false, TiltPrior{}},
                       settings(tn), qx.data(), qy.data(), fit));
  for (std::size_t i = 0; i < r.mask.size(); i += 10) CHECK(qx[i] == r.dx[i]);
  // No table, too few inliers, more data than capacity: refused, nothing written.
  IntervalFitSettings none = settings(tn);
  none.table = nullptr;
  CHECK_FALSE(interval.fit(IntervalFitInput<S>{&corr, r.jac.data(), span(), rounded, GroundMotion{}, false, false, TiltPrior{}},
                           none, qx.data(), qy.data(), fit));
  std::fill(r.mask.begin() + 5, r.mask.end(), std::uint8_t{0});
  rounded = affine_moments(r.corr(), r.mask.data());
  CHECK_FALSE(interval.fit(IntervalFitInput<S>{&corr, r.jac.data(), span(), rounded, GroundMotion{}, false, false, TiltPrior{}},
                           settings(tn), qx.data(), qy.data(), fit));
  IntervalFit<S> small(10);
  CHECK_FALSE(small.fit(IntervalFitInput<S>{&corr, r.jac.data(), span(), rounded, GroundMotion{}, false, false, TiltPrior{}},
                        settings(tn), qx.data(), qy.data(), fit));
}
