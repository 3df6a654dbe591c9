#pragma once
// Rounded vectors, dequantised. The Pi's encoder reports vectors rounded to 2 px: a field whose
// blocks all move by 8.83 px reads 8 in most blocks and 10 in some, and a least-squares fit of the
// rounded values is 0.5 px (6 %) short — the same every frame, so it integrates into the position.
// Which blocks round up says where the true value lies between the steps, given the encoder's own
// small error: each rounded value r is the interval [r − q/2, r + q/2] that the encoder's vector,
// ~N(m, σ²) around the model's prediction m, fell into. The model's maximum-likelihood fit to
// these intervals (censored normal regression, the Tobit model) is found by Newton's method on its
// log-likelihood. Per rounded value, ℓ(m) = ln(Φ(β) − Φ(α)), α = (r − q/2 − m)/σ, β = α + q/σ, has
//   ∂ℓ/∂m = (z − m)/σ²,   ∂²ℓ/∂m² = −κ/σ²,   κ = 1 − Var(x | interval)/σ² ∈ (0, 1]
// where z = m + σ·(φ(α) − φ(β))/(Φ(β) − Φ(α)) is the interval's mean under N(m, σ²). EM
// (Dempster, Laird & Rubin 1977: replace every value by z, refit) is the step with κ = 1; with σ
// small against q, κ ≈ 0 inside an interval (a block far from a rounding step says little), and
// EM then crawls — 30 steps to settle what Newton settles in 3–4. ℓ is concave in m (the normal
// density is log-concave), so Newton with κ floored slightly above 0 is an ascent method. With σ
// large against q this is the plain fit; with σ small it uses the step the blocks straddle. σ is
// the encoder's vector error before rounding (quarter-pel encoders ~0.1–0.3 px); an assumed σ
// above the true one only gives back part of the bias, never adds one.
#include <algorithm>
#include <cmath>
#include <vector>

namespace egoflow {

struct DequantiseOptions {
  bool enabled = true;
  double quantum_px = 2.0;       ///< the vectors' resolution (the Pi encoder's: 2 px); 0: off
  double noise_sigma_px = 0.25;  ///< the encoder's vector error before rounding
  int iterations = 3;            ///< Newton steps (all but the last on every other inlier)
  double min_curvature = 0.05;   ///< κ floor: a Levenberg-like share of the EM step
};

/// The interval-mean correction σ·g(α) of a value rounded to width q and the curvature κ(α),
/// tabulated in α (the lower edge's distance from the prediction in σ): no transcendental
/// functions per block.
class TruncatedNormalMean {
 public:
  TruncatedNormalMean() = default;
  TruncatedNormalMean(double quantum, double sigma) : sigma_(sigma), quantum_(quantum) {
    if (!(quantum > 0) || !(sigma > 0)) return;
    const double w = quantum / sigma;
    lo_ = -w - kTail;
    step_ = (kTail - lo_) / double(kSize - 1);
    // Table position of a prediction offset δ: ((−q/2 − δ)/σ − lo)/step = x0 − δ·dx.
    x0_ = float((-0.5 * quantum / sigma - lo_) / step_);
    dx_ = float(1.0 / (sigma * step_));
    table_.resize(4 * kSize);
    mass_.resize(kSize);
    std::vector<float> c(kSize), kappa(kSize);
    const double s2 = std::sqrt(2.0);
    for (int i = 0; i < kSize; ++i) {
      const double a = lo_ + step_ * i, b = a + w;
      const double phi_a = std::exp(-0.5 * a * a), phi_b = std::exp(-0.5 * b * b);
      // Φ(b) − Φ(a) through erfc on the side that keeps its digits.
      const double mass = a > 0 ? 0.5 * (std::erfc(a / s2) - std::erfc(b / s2)) : 0.5 * (std::erfc(-b / s2) - std::erfc(-a / s2));
      const double k = 1.0 / std::sqrt(2 * M_PI);
      const double g = mass > 1e-300 ? k * (phi_a - phi_b) / mass : (a > 0 ? a : b);
      // Var = 1 + (a·φ(a) − b·φ(b))/mass − g² (standardised).
      const double var = mass > 1e-300 ? 1.0 + k * (a * phi_a - b * phi_b) / mass - g * g : 0.0;
      mass_[std::size_t(i)] = float(mass);
      c[std::size_t(i)] = float(sigma * g);
      kappa[std::size_t(i)] = float(std::clamp(1.0 - var, 0.0, 1.0));
    }
    // Interleaved with the slopes to the next entry: one 16-byte load per look-up.
    for (int i = 0; i < kSize; ++i) {
      const std::size_t u = std::size_t(i), v = std::size_t(std::min(i + 1, kSize - 1));
      table_[4 * u] = c[u], table_[4 * u + 1] = c[v] - c[u];
      table_[4 * u + 2] = kappa[u], table_[4 * u + 3] = kappa[v] - kappa[u];
    }
  }
  bool ready() const noexcept { return !table_.empty(); }
  double sigma() const noexcept { return sigma_; }
  /// Φ(β) − Φ(α): the probability of the rounded value under N(m, σ²) (delta = m − r); 0 beyond the table.
  float mass(float delta) const noexcept {
    const float x = x0_ - delta * dx_;
    if (x <= 0.0f || x >= float(kSize - 1)) return 0.0f;
    const int i = int(x);
    const float f = x - float(i);
    return mass_[std::size_t(i)] + f * (mass_[std::size_t(i) + 1] - mass_[std::size_t(i)]);
  }
  double quantum() const noexcept { return quantum_; }
  /// z − m for a value rounded to r when the prediction is m (delta = m − r).
  float correction(float delta) const noexcept {
    float c, kappa;
    moments(delta, c, kappa);
    return c;
  }
  /// moments() and mass() in one look-up (the same values).
  void moments(float delta, float& c, float& kappa, float& mass) const noexcept {
    const float x = x0_ - delta * dx_;
    if (x <= 0.0f || x >= float(kSize - 1)) {
      moments(delta, c, kappa);
      mass = 0.0f;
      return;
    }
    const int i = int(x);
    const float f = x - float(i);
    const float* e = &table_[4 * std::size_t(i)];
    c = e[0] + f * e[1];
    kappa = e[2] + f * e[3];
    mass = mass_[std::size_t(i)] + f * (mass_[std::size_t(i) + 1] - mass_[std::size_t(i)]);
  }
  /// z − m and κ (see the top) for a value rounded to r when the prediction is m (delta = m − r).
  void moments(float delta, float& c, float& kappa) const noexcept {
    // Beyond the table, the tails' asymptote: N(0,1) truncated at a has its mean at a + 1/a − 2/a³.
    const float x = x0_ - delta * dx_;
    if (x <= 0.0f || x >= float(kSize - 1)) {
      const float a = float((-0.5 * quantum_ - double(delta)) / sigma_);
      // … and its variance at 1/a² − 6/a⁴.
      const float edge = x <= 0.0f ? a + float(quantum_ / sigma_) : a;
      const float inv2 = 1.0f / (edge * edge);
      c = float(sigma_) * (edge + 1.0f / edge - 2.0f * inv2 / edge);
      kappa = std::min(1.0f, 1.0f - inv2 + 6.0f * inv2 * inv2);
      return;
    }
    const int i = int(x);
    const float f = x - float(i);
    const float* e = &table_[4 * std::size_t(i)];
    c = e[0] + f * e[1];
    kappa = e[2] + f * e[3];
  }

 private:
  static constexpr int kSize = 2048;
  static constexpr double kTail = 6.0;
  double sigma_ = 0, quantum_ = 0, lo_ = 0, step_ = 1;
  float x0_ = 0, dx_ = 0;
  std::vector<float> table_;  // per entry: c, its slope, κ, its slope
  std::vector<float> mass_;
};

}  // namespace egoflow
