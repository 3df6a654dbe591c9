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
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "egoflow/core/constants.hpp"
#include "egoflow/core/detail/scratch.hpp"
#include "egoflow/core/solvers/procrustes.hpp"
#include "egoflow/core/solvers/tilted_ground.hpp"
#include "egoflow/core/span.hpp"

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
      const double k = 1.0 / std::sqrt(2 * kPi);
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
    if (!look_up(x, delta, c, kappa)) {
      mass = 0.0f;
      return;
    }
    const int i = int(x);
    const float f = x - float(i);
    mass = mass_[std::size_t(i)] + f * (mass_[std::size_t(i) + 1] - mass_[std::size_t(i)]);
  }
  /// z − m and κ (see the top) for a value rounded to r when the prediction is m (delta = m − r).
  void moments(float delta, float& c, float& kappa) const noexcept { look_up(x0_ - delta * dx_, delta, c, kappa); }

 private:
  // c and κ at table position x of offset delta; false beyond the table (then from the tails).
  bool look_up(float x, float delta, float& c, float& kappa) const noexcept {
    // Beyond the table, the tails' asymptote: N(0,1) truncated at a has its mean at a + 1/a − 2/a³.
    if (x <= 0.0f || x >= float(kSize - 1)) {
      const float a = float((-0.5 * quantum_ - double(delta)) / sigma_);
      // … and its variance at 1/a² − 6/a⁴.
      const float edge = x <= 0.0f ? a + float(quantum_ / sigma_) : a;
      const float inv2 = 1.0f / (edge * edge);
      c = float(sigma_) * (edge + 1.0f / edge - 2.0f * inv2 / edge);
      kappa = std::min(1.0f, 1.0f - inv2 + 6.0f * inv2 * inv2);
      return false;
    }
    const int i = int(x);
    const float f = x - float(i);
    const float* e = &table_[4 * std::size_t(i)];
    c = e[0] + f * e[1];
    kappa = e[2] + f * e[3];
    return true;
  }

  static constexpr int kSize = 2048;
  static constexpr double kTail = 6.0;
  double sigma_ = 0, quantum_ = 0, lo_ = 0, step_ = 1;
  float x0_ = 0, dx_ = 0;
  std::vector<float> table_;  // per entry: c, its slope, κ, its slope
  std::vector<float> mass_;
};

/// What the interval fit takes besides the data.
struct IntervalFitSettings {
  const TruncatedNormalMean* table = nullptr;  ///< the intervals at this frame's σ
  double focal_px = 1;                         ///< of the level frame the correspondences are in
  double outlier_share = 0;                    ///< ε of the encoder's error mixture (robust/encoder_noise.hpp)
  double broad = 0;                            ///< u: the broad component's probability of one value
  int iterations = 3;                          ///< Newton steps (DequantiseOptions)
  double min_curvature = 0.05;
  int tilt_iterations = 3;  ///< of the least-squares start with the tilt (TiltedGroundOptions)
};

/// The data of one interval fit. corr: the correspondences, dst rounded; jac: 4 per correspondence
/// (row-major 2×2, d dst / d raw px); mask: the inliers; rounded: their moments (the tilted fit's
/// least-squares start); init: the start without the tilt (RANSAC's).
template <class S>
struct IntervalFitInput {
  const Correspondences<S>* corr = nullptr;
  const S* jac = nullptr;
  Span<const std::uint8_t> mask;
  AffineMoments rounded;
  GroundMotion init;
  bool fit_scale = false;
  bool fit_tilt = false;
  TiltPrior tilt_prior;
};

/// The maximum-likelihood fit of GroundMotion to rounded values' intervals by Newton's method (see
/// the top), in raw pixels through each correspondence's Jacobian J = d dst / d raw px (the
/// rounding happened in the raw image, the fit runs in the level frame). The inliers are first
/// packed contiguously (no gathers in the steps). A ground tilt has to be fitted inside this fit:
/// with σ small against the step the interval means sit on the model's own predictions wherever
/// these are inside the interval, so a fit of them afterwards would return the model it was given.
/// Sized once; fit() does not allocate.
template <class S>
class IntervalFit {
 public:
  IntervalFit() = default;
  explicit IntervalFit(std::size_t capacity) : pack_(kPack * capacity), newton_(kNewton * capacity), index_(capacity) {}
  std::size_t capacity() const noexcept { return index_.size(); }

  /// On success `result` is the fit and dequantised_x/y[i] hold each packed inlier's interval mean
  /// at the model the last step starts from (the height-rate refit reads them; they may be corr's
  /// own dst arrays: each is read once, before it is written). Inliers whose Jacobian is singular
  /// keep their rounded values. Fails for fewer than 6.
  bool fit(const IntervalFitInput<S>& in, const IntervalFitSettings& set, S* dequantised_x, S* dequantised_y,
           TiltedGroundFit& result) noexcept {
    const TruncatedNormalMean* const tn = set.table;
    if (!in.corr || !tn || !tn->ready() || in.mask.size() > capacity()) return false;
    const std::size_t k = pack_inliers(*in.corr, in.jac, in.mask);
    if (k < 6) return false;
    const double f = set.focal_px;
    const double sigma2 = tn->sigma() * tn->sigma();
    const double prior =
        in.fit_tilt && in.tilt_prior.sigma_rad > 0 ? sigma2 / (in.tilt_prior.sigma_rad * in.tilt_prior.sigma_rad) : 0.0;
    GroundMotion m = in.init;
    // Start from the least-squares fit to the rounded values themselves: where no block is near a
    // rounding step the likelihood is flat and Newton keeps its start, which must then not be
    // one without the tilt (RANSAC's).
    if (in.fit_tilt) {
      const TiltedGroundFit ls =
          fit_ground_motion(in.rounded, f, in.init, in.fit_scale, true, in.tilt_prior, set.tilt_iterations);
      if (ls.ok) m = ls.motion;
    }
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Identity();
    const int iterations = std::max(1, set.iterations);
    for (int it = 0; it < iterations; ++it) {
      // The steps before the last use every other inlier: where the rounding steps fall is
      // as clear in half of them, at half the cost.
      const bool last = it + 1 == iterations;
      const std::size_t stride = !last && k >= 64 ? 2 : 1;
      const std::size_t cnt = newton_terms(m, k, stride, set, last ? dequantised_x : nullptr, dequantised_y);
      const CurvatureMoments cm = sum_terms(cnt);
      if (!ground_motion_newton_step(cm, f, in.fit_scale, in.fit_tilt, prior / double(stride), in.tilt_prior, m, H)) return false;
    }
    result = ground_motion_result(m, H, in.fit_scale, in.fit_tilt, sigma2, in.tilt_prior.direction);
    return result.ok;
  }

 private:
  // One packed inlier's floats, by name: src, rounded dst, J, J⁻¹, the weighted products of J⁻¹
  // for the curvature J⁻ᵀ·diag(κ)·J⁻¹, and w·J⁻¹ for the gradient J⁻ᵀ·c.
  // clang-format off
  enum Slot : std::size_t {
    src_x, src_y, dst_x, dst_y,
    j00, j01, j10, j11,
    inv00, inv01, inv10, inv11,
    w_inv00_inv00, w_inv00_inv01, w_inv01_inv01, w_inv10_inv10, w_inv10_inv11, w_inv11_inv11,
    w_inv00, w_inv01, w_inv10, w_inv11,
    kPack
  };
  // clang-format on
  // Per point of a Newton pass, structure of arrays: x, y, curvature m00, m01, m11, gradient g_x, g_y.
  enum Term : std::size_t { t_x, t_y, t_m00, t_m01, t_m11, t_gx, t_gy, kNewton };

  float* term(Term t) noexcept { return newton_.data() + std::size_t(t) * (newton_.size() / kNewton); }

  // The inliers with an invertible Jacobian, packed contiguously; returns their number.
  std::size_t pack_inliers(const Correspondences<S>& corr, const S* jac, Span<const std::uint8_t> mask) noexcept {
    std::size_t k = 0;
    for (std::size_t i = 0; i < mask.size(); ++i) {
      if (!mask[i]) continue;
      const S* j = &jac[4 * i];
      const S det = j[0] * j[3] - j[1] * j[2];
      if (!(std::abs(det) > S(1e-12))) continue;  // keeps its rounded value
      index_[k] = static_cast<std::uint32_t>(i);
      float* q = &pack_[kPack * k];
      const float w = float(corr.w(i));
      const S inv_det = S(1) / det;
      const float i00 = float(j[3] * inv_det), i01 = float(-j[1] * inv_det), i10 = float(-j[2] * inv_det),
                  i11 = float(j[0] * inv_det);
      q[src_x] = float(corr.src_x[i]), q[src_y] = float(corr.src_y[i]);
      q[dst_x] = float(corr.dst_x[i]), q[dst_y] = float(corr.dst_y[i]);
      q[j00] = float(j[0]), q[j01] = float(j[1]), q[j10] = float(j[2]), q[j11] = float(j[3]);
      q[inv00] = i00, q[inv01] = i01, q[inv10] = i10, q[inv11] = i11;
      q[w_inv00_inv00] = w * i00 * i00, q[w_inv00_inv01] = w * i00 * i01, q[w_inv01_inv01] = w * i01 * i01;
      q[w_inv10_inv10] = w * i10 * i10, q[w_inv10_inv11] = w * i10 * i11, q[w_inv11_inv11] = w * i11 * i11;
      q[w_inv00] = w * i00, q[w_inv01] = w * i01, q[w_inv10] = w * i10, q[w_inv11] = w * i11;
      ++k;
    }
    return k;
  }

  // The per-point terms of one Newton step at model m (table look-ups, not vectorisable) into the
  // structure-of-arrays scratch, every stride-th packed inlier; with dequantised_x the interval
  // means are written too (the last step). Returns the number of points. In float whatever S is:
  // coordinates centred on the optical axis (|p| < ~10³ px), sums over thousands of points keep
  // ~1e-6 relative, far below what the step needs.
  std::size_t newton_terms(const GroundMotion& m, std::size_t k, std::size_t stride, const IntervalFitSettings& set,
                           S* dequantised_x, S* dequantised_y) noexcept {
    const TruncatedNormalMean* const tn = set.table;
    Eigen::Matrix2d A;
    Eigen::Vector2d b;
    m.affine(set.focal_px, A, b);
    const float a00 = float(A(0, 0)), a01 = float(A(0, 1)), a10 = float(A(1, 0)), a11 = float(A(1, 1));
    const float bx = float(b.x()), by = float(b.y());
    const float kmin = float(std::clamp(set.min_curvature, 1e-3, 1.0));
    const float keep = float(1 - set.outlier_share), broad = float(std::max(1e-9, set.outlier_share * set.broad));
    float *const px = term(t_x), *const py = term(t_y), *const p00 = term(t_m00), *const p01 = term(t_m01),
                 *const p11 = term(t_m11), *const pgx = term(t_gx), *const pgy = term(t_gy);
    std::size_t cnt = 0;
    for (std::size_t t = 0; t < k; t += stride, ++cnt) {
      const float* q = &pack_[kPack * t];
      const float ex = a00 * q[src_x] + a01 * q[src_y] + bx - q[dst_x], ey = a10 * q[src_x] + a11 * q[src_y] + by - q[dst_y];
      // δ = J⁻¹·e: the prediction's offset from the rounded value in raw pixels, where the
      // rounding happened; gradient J⁻ᵀ·c and curvature J⁻ᵀ·diag(κ)·J⁻¹ back in level units.
      const float dx = q[inv00] * ex + q[inv01] * ey, dy = q[inv10] * ex + q[inv11] * ey;
      float cx, kx, mx, cy, ky, my;
      tn->moments(dx, cx, kx, mx);
      tn->moments(dy, cy, ky, my);
      kx = std::max(kx, kmin), ky = std::max(ky, kmin);
      // The mixture's M-step: each component weighted by its posterior of being the encoder's
      // error rather than the broad component (robust/encoder_noise.hpp).
      // (a/(a+u), c/(c+u) through one division: it was a sixth of this loop's time with two.)
      const float ax = keep * mx, ay = keep * my, sx = ax + broad, sy = ay + broad, inv = 1.0f / (sx * sy);
      const float wx = ax * sy * inv, wy = ay * sx * inv;
      cx *= wx, kx *= wx, cy *= wy, ky *= wy;
      if (dequantised_x) {
        const float zx = dx + cx, zy = dy + cy;
        dequantised_x[index_[t]] = S(q[dst_x] + q[j00] * zx + q[j01] * zy);
        dequantised_y[index_[t]] = S(q[dst_y] + q[j10] * zx + q[j11] * zy);
      }
      px[cnt] = q[src_x], py[cnt] = q[src_y];
      pgx[cnt] = cx * q[w_inv00] + cy * q[w_inv10], pgy[cnt] = cx * q[w_inv01] + cy * q[w_inv11];
      p00[cnt] = kx * q[w_inv00_inv00] + ky * q[w_inv10_inv10];
      p01[cnt] = kx * q[w_inv00_inv01] + ky * q[w_inv10_inv11];
      p11[cnt] = kx * q[w_inv01_inv01] + ky * q[w_inv11_inv11];
    }
    return cnt;
  }

  // The terms' 24 moments (curvature × {x², xy, x, y², y, 1}, gradient × {x, y, 1}) with lane-wise
  // partial sums (vectorisable without reassociating float additions).
  CurvatureMoments sum_terms(std::size_t cnt) noexcept {
    const float *const px = term(t_x), *const py = term(t_y), *const p00 = term(t_m00), *const p01 = term(t_m01),
                       *const p11 = term(t_m11), *const pgx = term(t_gx), *const pgy = term(t_gy);
    constexpr std::size_t L = 8;
    float part[24][L] = {};
    auto add = [&](std::size_t i, std::size_t j) {
      const float sx = px[i], sy = py[i], xx = sx * sx, xy = sx * sy, yy = sy * sy;
      const float m0 = p00[i], m1 = p01[i], m2 = p11[i], g0 = pgx[i], g1 = pgy[i];
      part[0][j] += m0 * xx, part[1][j] += m0 * xy, part[2][j] += m0 * sx, part[3][j] += m0 * yy, part[4][j] += m0 * sy,
          part[5][j] += m0;
      part[6][j] += m1 * xx, part[7][j] += m1 * xy, part[8][j] += m1 * sx, part[9][j] += m1 * yy, part[10][j] += m1 * sy,
          part[11][j] += m1;
      part[12][j] += m2 * xx, part[13][j] += m2 * xy, part[14][j] += m2 * sx, part[15][j] += m2 * yy, part[16][j] += m2 * sy,
          part[17][j] += m2;
      part[18][j] += g0 * sx, part[19][j] += g0 * sy, part[20][j] += g0, part[21][j] += g1 * sx, part[22][j] += g1 * sy,
          part[23][j] += g1;
    };
    std::size_t i = 0;
    for (; i + L <= cnt; i += L)
      for (std::size_t j = 0; j < L; ++j) add(i + j, j);
    for (std::size_t j = 0; i < cnt; ++i, ++j) add(i, j);
    float acc[24];
    for (int r = 0; r < 24; ++r) {
      acc[r] = 0;
      for (std::size_t j = 0; j < L; ++j) acc[r] += part[r][j];
    }
    CurvatureMoments cm;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 6; ++c) cm.m[r][c] = double(acc[6 * r + c]);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 3; ++c) cm.g[r][c] = double(acc[18 + 3 * r + c]);
    return cm;
  }

  detail::ScratchVector<float> pack_;
  detail::ScratchVector<float> newton_;
  std::vector<std::uint32_t> index_;  // packed inlier → correspondence
};

}  // namespace egoflow
