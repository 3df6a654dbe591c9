#pragma once
// The encoder's vector error, learnt from the data. A real encoder's vectors are not the truth plus a
// small, known error: the Raspberry Pi's are one 2-px step off in 3.3 % of the components of a static
// scene (an error σ = 0.25 px before rounding gives that ~6·10⁻⁵), and decoded H.264 partitions
// scatter by 0.75 px (docs/encoder-statistics.md). An assumed σ far below the real one makes the
// interval fit (robust/dequantise.hpp) follow the few off-step blocks — inside its interval a block
// says almost nothing — and outweighs hundreds of exact zeros.
//
// Model of one vector component r given the fit's prediction μ (δ = r − μ, raw pixels): a mixture
//     p(δ) = (1 − ε)·L_σ(δ) + ε·u
// of the encoder's error N(0, σ²) seen through its rounding to the quantum q,
//     L_σ(δ) = Φ((δ + q/2)/σ) − Φ((δ − q/2)/σ)        (q = 0: the density φ(δ/σ)/σ per pixel),
// and a broad component u, uniform over the inlier window (±T px: what RANSAC let in, u = q/(2T)
// per value, 1/(2T) per pixel) for the blocks the encoder got wrong. Per frame the components'
// log-likelihood is evaluated on a grid of σ (geometric, kGrid values from min to max) and summed
// over frames with exponential forgetting (time constant forget_s): σ̂ is its maximum (parabolic in
// ln σ), a per-flight estimate that a single odd frame does not move. ε is the mixture's EM
// update (the mean posterior of the broad component at the grid value nearest σ̂), smoothed the
// same way.
//
// Written here: no library estimates a censored-normal mixture online without allocation.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "egoflow/core/constants.hpp"

namespace egoflow {

struct EncoderNoiseOptions {
  bool estimate = true;  ///< false: σ stays the initial value (DequantiseOptions::noise_sigma_px)
  double min_sigma_px = 0.1;
  double max_sigma_px = 1.6;
  double forget_s = 3.0;  ///< time constant of the per-flight sums
  double initial_outlier_share = 0.02;
  std::size_t max_samples = 256;  ///< components used per observed frame (evenly spaced over the inliers)
  /// Every this many frames one is observed (a per-flight estimate needs no more; it keeps the
  /// cost to ~kGrid·max_samples/every likelihoods per frame).
  int every_frames = 3;
};

class EncoderNoiseEstimator {
 public:
  static constexpr int kGrid = 16;
  static constexpr int kRun = 16;  ///< likelihoods multiplied before one logarithm

  EncoderNoiseEstimator() = default;
  /// quantum_px: the values' resolution (0: continuous); window_px: the inlier window's half width;
  /// sigma0_px: the value until the data say otherwise.
  EncoderNoiseEstimator(const EncoderNoiseOptions& opt, double quantum_px, double window_px, double sigma0_px) noexcept
      : opt_(opt), q_(quantum_px > 0 ? quantum_px : 0.0), window_(window_px > 0 ? window_px : 3.0) {
    const double lo = std::max(1e-3, opt.min_sigma_px), hi = std::max(lo * 1.01, opt.max_sigma_px);
    for (int j = 0; j < kGrid; ++j) grid_[std::size_t(j)] = lo * std::pow(hi / lo, double(j) / double(kGrid - 1));
    sigma_ = sigma_init_ = std::clamp(sigma0_px, lo, hi);
    eps_ = std::clamp(opt.initial_outlier_share, 1e-4, 0.5);
  }

  double sigma_px() const noexcept { return sigma_; }
  double outlier_share() const noexcept { return eps_; }
  /// u: the broad component's probability of one value (quantum > 0) or density per pixel.
  double broad() const noexcept { return (q_ > 0 ? q_ : 1.0) / (2 * window_); }
  double grid(int j) const noexcept { return grid_[std::size_t(j)]; }
  /// The grid index nearest σ in ln σ (the interval fit's tables are built per grid value).
  int grid_index(double sigma) const noexcept {
    // Geometric grid: the nearest in ln σ is the rounded position on it.
    const double x = std::log(sigma / grid_[0]) / std::log(grid_[1] / grid_[0]);
    return std::isfinite(x) ? int(std::clamp(std::round(x), 0.0, double(kGrid - 1))) : 0;
  }
  /// One frame's components: offsets(i) gives δ of component i < n (the estimator picks at most
  /// max_samples of them, evenly spaced), dt_s the frame interval. Returns false (nothing learnt)
  /// for too few components.
  template <class Offsets>
  bool observe(const Offsets& offsets, std::size_t n, double dt_s) noexcept {
    return observe(offsets, n, dt_s, [this](int j, double d) { return likelihood(d, grid_[std::size_t(j)]); });
  }
  /// The same with L at grid value j given by grid_likelihood(j, δ) (tables: no erfc per block).
  template <class Offsets, class GridLikelihood>
  bool observe(const Offsets& offsets, std::size_t n, double dt_s, const GridLikelihood& grid_likelihood) noexcept {
    if (!opt_.estimate || n < 16 || !(dt_s > 0)) return false;
    pending_s_ += dt_s;
    if (++skipped_ < std::max(1, opt_.every_frames)) return false;
    skipped_ = 0;
    dt_s = pending_s_;
    pending_s_ = 0;
    const std::size_t m = std::min(n, std::max<std::size_t>(16, opt_.max_samples));
    std::array<double, kGrid> ll{};
    // The likelihoods are multiplied in runs of kRun and the run's product's logarithm added: each
    // is ≥ ε·u ≥ 1e-4·u, so a run cannot underflow, and it takes kRun times fewer logarithms.
    std::array<double, kGrid> run;
    run.fill(1.0);
    int in_run = 0;
    double post_broad = 0;
    const double u = broad();
    std::size_t used = 0;
    // The E-step's posteriors at the grid value nearest σ̂ (its likelihoods are computed anyway).
    const int at = grid_index(sigma_);
    for (std::size_t k = 0; k < m; ++k) {
      const double d = offsets(k * n / m);
      if (!std::isfinite(d)) continue;
      for (int j = 0; j < kGrid; ++j) {
        const double a = (1 - eps_) * grid_likelihood(j, d), b = eps_ * u;
        run[std::size_t(j)] *= a + b;
        if (j == at) post_broad += a + b > 0 ? b / (a + b) : 1.0;
      }
      if (++in_run == kRun) {
        for (int j = 0; j < kGrid; ++j) ll[std::size_t(j)] += std::log(run[std::size_t(j)]);
        run.fill(1.0);
        in_run = 0;
      }
      ++used;
    }
    if (used < 16) return false;
    if (in_run > 0)
      for (int j = 0; j < kGrid; ++j) ll[std::size_t(j)] += std::log(run[std::size_t(j)]);
    const double lambda = std::exp(-dt_s / std::max(1e-3, opt_.forget_s));
    const double w = 1 - lambda;
    for (int j = 0; j < kGrid; ++j) sum_[std::size_t(j)] = lambda * sum_[std::size_t(j)] + w * ll[std::size_t(j)] / double(used);
    weight_ = lambda * weight_ + w;
    eps_ = std::clamp(lambda * eps_ + w * post_broad / double(used), 1e-4, 0.5);
    // Until a second's worth of frames is in, the sums are mostly the first frames': σ̂ moves
    // from its initial value as the data's weight grows.
    int best = 0;
    for (int j = 1; j < kGrid; ++j)
      if (sum_[std::size_t(j)] > sum_[std::size_t(best)]) best = j;
    double ln_s = std::log(grid_[std::size_t(best)]);
    if (best > 0 && best < kGrid - 1) {
      const double a = sum_[std::size_t(best - 1)], b = sum_[std::size_t(best)], c = sum_[std::size_t(best + 1)];
      const double den = a - 2 * b + c;
      const double step = std::log(grid_[1] / grid_[0]);
      if (den < 0) ln_s += std::clamp(0.5 * (a - c) / den, -0.5, 0.5) * step;
    }
    // The data's share of the blend: the sums' weight against a second's worth.
    const double data = std::min(1.0, weight_ / (1 - std::exp(-1.0 / std::max(1e-3, opt_.forget_s))));
    sigma_ = std::exp((1 - data) * std::log(sigma_init_) + data * ln_s);
    return true;
  }

  /// L_σ(δ) (see the top).
  double likelihood(double delta, double sigma) const noexcept {
    if (q_ > 0) {
      const double k = 1.0 / (sigma * std::sqrt(2.0));
      const double a = (delta - 0.5 * q_) * k, b = (delta + 0.5 * q_) * k;
      // Φ(b) − Φ(a) through erfc on the side that keeps its digits.
      return a > 0 ? 0.5 * (std::erfc(a) - std::erfc(b)) : 0.5 * (std::erfc(-b) - std::erfc(-a));
    }
    const double z = delta / sigma;
    return std::exp(-0.5 * z * z) / (sigma * std::sqrt(2 * kPi));
  }

 private:
  EncoderNoiseOptions opt_;
  double q_ = 0, window_ = 3;
  std::array<double, kGrid> grid_{};
  std::array<double, kGrid> sum_{};
  double weight_ = 0;
  double sigma_ = 0.25, eps_ = 0.02;
  double sigma_init_ = 0.25;
  double pending_s_ = 0;  // time since the last observed frame
  int skipped_ = 0;
};

}  // namespace egoflow
