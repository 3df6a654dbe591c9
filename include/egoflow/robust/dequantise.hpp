#pragma once
// Rounded vectors, dequantised. The Pi's encoder reports vectors rounded to 2 px: a field whose
// blocks all move by 8.83 px reads 8 in most blocks and 10 in some, and a least-squares fit of the
// rounded values is 0.5 px (6 %) short — the same every frame, so it integrates into the position.
// Which blocks round up says where the true value lies between the steps, given the encoder's own
// small error: each rounded value r is the interval [r − q/2, r + q/2] that the encoder's vector,
// ~N(m, σ²) around the model's prediction m, fell into. The model's maximum-likelihood fit to
// these intervals (censored normal regression, the Tobit model) is found by EM (Dempster, Laird &
// Rubin 1977): replace every rounded value by the mean of its interval under N(m, σ²)
//   z = m + σ·(φ(α) − φ(β)) / (Φ(β) − Φ(α)),  α = (r − q/2 − m)/σ,  β = α + q/σ,
// refit by least squares, repeat. With σ large against q this is the plain fit; with σ small it
// uses the step the blocks straddle. σ is the encoder's vector error before rounding (quarter-pel
// encoders ~0.1–0.3 px); an assumed σ above the true one only gives back part of the bias, never
// adds one.
#include <algorithm>
#include <cmath>
#include <vector>

namespace egoflow {

struct DequantiseOptions {
  bool enabled = true;
  double quantum_px = 2.0;       ///< the vectors' resolution (the Pi encoder's: 2 px); 0: off
  double noise_sigma_px = 0.25;  ///< the encoder's vector error before rounding
  int iterations = 3;            ///< EM steps (each a least-squares refit, over-relaxed)
};

/// The interval-mean correction σ·g(α) of a value rounded to width q, tabulated in α (the lower
/// edge's distance from the prediction in σ): no transcendental functions per block.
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
    table_.resize(kSize);
    const double s2 = std::sqrt(2.0);
    for (int i = 0; i < kSize; ++i) {
      const double a = lo_ + step_ * i, b = a + w;
      const double phi_a = std::exp(-0.5 * a * a), phi_b = std::exp(-0.5 * b * b);
      // Φ(b) − Φ(a) through erfc on the side that keeps its digits.
      const double mass = a > 0 ? 0.5 * (std::erfc(a / s2) - std::erfc(b / s2)) : 0.5 * (std::erfc(-b / s2) - std::erfc(-a / s2));
      const double g = mass > 1e-300 ? (phi_a - phi_b) / (std::sqrt(2 * M_PI) * mass) : (a > 0 ? a : b);
      table_[std::size_t(i)] = float(sigma * g);
    }
  }
  bool ready() const noexcept { return !table_.empty(); }
  double quantum() const noexcept { return quantum_; }
  /// z − m for a value rounded to r when the prediction is m (delta = m − r).
  float correction(float delta) const noexcept {
    // Beyond the table, the tails' asymptote: N(0,1) truncated at a has its mean at a + 1/a − 2/a³.
    const float x = x0_ - delta * dx_;
    if (x <= 0.0f || x >= float(kSize - 1)) {
      const float a = float((-0.5 * quantum_ - double(delta)) / sigma_);
      const float edge = x <= 0.0f ? a + float(quantum_ / sigma_) : a;
      return float(sigma_) * (edge + 1.0f / edge - 2.0f / (edge * edge * edge));
    }
    const int i = int(x);
    const float f = x - float(i);
    return table_[std::size_t(i)] + f * (table_[std::size_t(i) + 1] - table_[std::size_t(i)]);
  }

 private:
  static constexpr int kSize = 2048;
  static constexpr double kTail = 6.0;
  double sigma_ = 0, quantum_ = 0, lo_ = 0, step_ = 1;
  float x0_ = 0, dx_ = 0;
  std::vector<float> table_;
};

}  // namespace egoflow
