// The encoder's error learnt from the data (robust/encoder_noise.hpp): rounded and continuous
// values with a known σ and a known share of unrelated ones; the estimate must find both.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "egoflow/core/robust/encoder_noise.hpp"

using namespace egoflow;

namespace {
// Frames of n components: δ = round_q(μ + σ·N) − μ with μ uniform (a moving field) or 0 (a
// still one), a share eps of them uniform over ±window.
double learn(double quantum, double sigma, double eps, bool still, EncoderNoiseEstimator& est, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> N(0, 1);
  std::uniform_real_distribution<double> U(-1, 1);
  std::uniform_real_distribution<double> V(0, 1);
  std::vector<double> d(1200);
  for (int frame = 0; frame < 300; ++frame) {
    for (double& x : d) {
      const double mu = still ? 0.0 : 5 * U(rng);
      double v = V(rng) < eps ? mu + 3.0 * U(rng) : mu + sigma * N(rng);
      if (quantum > 0) v = quantum * std::round(v / quantum);
      x = v - mu;
    }
    est.observe([&](std::size_t k) { return d[k]; }, d.size(), 1.0 / 30);
  }
  return est.sigma_px();
}
}  // namespace

TEST_CASE("the encoder's error is learnt from rounded and from continuous values", "[encoder_noise]") {
  EncoderNoiseOptions o;
  o.max_samples = 1200;
  // Over 300 frames of 1200 components the estimate's own scatter is ~1 %; the grid's
  // interpolation adds a few: 10 % fails a 2× error either way.
  SECTION("Pi-like: 2-px steps, sigma 0.45 px, a still scene, 3 % unrelated") {
    EncoderNoiseEstimator est(o, 2.0, 3.0, 0.25);
    CHECK(learn(2.0, 0.45, 0.03, true, est, 1) == Approx(0.45).epsilon(0.10));
    CHECK(est.outlier_share() == Approx(0.03).margin(0.015));
  }
  SECTION("2-px steps on a moving field, sigma 0.25") {
    EncoderNoiseEstimator est(o, 2.0, 3.0, 0.6);
    CHECK(learn(2.0, 0.25, 0.0, false, est, 2) == Approx(0.25).epsilon(0.10));
    CHECK(est.outlier_share() < 0.01);
  }
  SECTION("continuous values (decoded partitions), sigma 0.75, 5 % unrelated") {
    EncoderNoiseEstimator est(o, 0.0, 3.0, 0.25);
    CHECK(learn(0.0, 0.75, 0.05, false, est, 3) == Approx(0.75).epsilon(0.10));
    CHECK(est.outlier_share() == Approx(0.05).margin(0.02));
  }
  SECTION("without estimation the initial value stays") {
    o.estimate = false;
    EncoderNoiseEstimator est(o, 2.0, 3.0, 0.25);
    CHECK(learn(2.0, 0.45, 0.03, true, est, 4) == Approx(0.25));
  }
}
