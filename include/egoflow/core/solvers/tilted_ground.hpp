#pragma once
// The rectified field when the level frame is not quite level: SE(2)/Sim(2) plus a ground tilt.
//
// Rectification puts the ground fronto-parallel only as well as the attitude is known (the
// autopilot's roll/pitch carries an offset that the attitude filter can only separate from the
// tilt once the vehicle has yawed), and real ground slopes. If the ground's normal in the level
// frame is off the optical axis by a small angle, a ray m (normalised level coordinates) meets it
// at depth h/(1 + gᵀm) instead of h, and the camera's displacement d (τ = d/h), level in truth,
// has a vertical part −gᵀd in that frame. A ray then moves by (first order in g)
//     m_prev = s·(1 + gᵀτ)·R(θ)·m + τ·(1 + gᵀm)
// with g = (Δpitch, −Δroll) for an attitude estimate off by (Δroll, Δpitch). The term τ·gᵀm is
// a linear field of rank one along τ; a similarity fit takes its antisymmetric half,
// (τ_y·g_x − τ_x·g_y)/2, for yaw. At 1 m/s over 1 m with a 0.4° tilt error that is 1e-4 rad per
// frame at 30 fps — the same sign for as long as the vehicle keeps its course, so it integrates
// into the heading and from there into the position. Fitting g with the motion removes it: g is
// seen in the field's shear and divergence along τ, which the similarity has no parameters for.
//
// The fit works on the correspondences' second moments only (the model is affine in the source
// point, so Σ w·ŝŝᵀ and Σ w·q·ŝᵀ with ŝ = (p, 1) are sufficient statistics) and refines a given
// SE(2)/Sim(2) fit by Gauss–Newton. With no motion g is not observable; a prior N(g₀, σ_g²) keeps
// the problem well posed there (the data's σ for g is ~0.2° per frame at 1 m/s over 1 m on 2-px
// vectors). The fit can be restricted to g's component across the translation (TiltPrior::
// direction), the only one that touches the yaw: along it g makes a divergence ∝ |t|, which a
// range-ratio error makes too, and for a small translation that would read as a large tilt.
#include <Eigen/Cholesky>  // LDLT on fixed 6×6: no allocation
#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "egoflow/core/geometry/se2.hpp"
#include "egoflow/core/solvers/procrustes.hpp"

namespace egoflow {

/// Σ w·ŝŝᵀ, Σ w·q·ŝᵀ and Σ w·|q|² over a correspondence set, ŝ = (p_x, p_y, 1).
struct AffineMoments {
  Eigen::Matrix3d ss = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 2, 3> qs = Eigen::Matrix<double, 2, 3>::Zero();
  double qq = 0;
  std::size_t count = 0;

  void add(double w, double px, double py, double qx, double qy) noexcept {
    ss(0, 0) += w * px * px, ss(0, 1) += w * px * py, ss(1, 1) += w * py * py;
    ss(0, 2) += w * px, ss(1, 2) += w * py, ss(2, 2) += w;
    qs(0, 0) += w * qx * px, qs(0, 1) += w * qx * py, qs(0, 2) += w * qx;
    qs(1, 0) += w * qy * px, qs(1, 1) += w * qy * py, qs(1, 2) += w * qy;
    qq += w * (qx * qx + qy * qy);
    ++count;
  }
  Eigen::Matrix3d symmetric() const noexcept {
    Eigen::Matrix3d m = ss;
    m(1, 0) = m(0, 1), m(2, 0) = m(0, 2), m(2, 1) = m(1, 2);
    return m;
  }
};

/// Moments over the correspondences whose mask entry is set.
template <class S>
AffineMoments affine_moments(const Correspondences<S>& d, const std::uint8_t* mask) noexcept {
  AffineMoments m;
  for (std::size_t i = 0; i < d.size; ++i)
    if (!mask || mask[i]) m.add(double(d.w(i)), double(d.src_x[i]), double(d.src_y[i]), double(d.dst_x[i]), double(d.dst_y[i]));
  return m;
}

struct TiltedGroundOptions {
  bool enabled = true;
  /// Largest prior σ of the ground's tilt in the level frame (≈ 3°: no attitude source).
  double prior_sigma_rad = 0.05;
  /// σ of the ground's slope; the pipeline adds the attitude filter's tilt σ (EgoMotionEstimator).
  double slope_sigma_rad = 0.005;
  int iterations = 3;  ///< Gauss–Newton steps (the model is nearly linear: 2 suffice)
};

/// Prior N(mean, σ²·I) on g for one fit, and which part of g the fit may change.
struct TiltPrior {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  double sigma_rad = 0.05;  ///< ≤ 0: no prior
  /// Unit vector: only g's component along it is fitted (the rest stays at the start's); zero:
  /// both. Across the translation is the part a similarity would take for yaw; along it g only
  /// makes a divergence, which the range ratio's error makes too, and for a small translation
  /// that would read as a large tilt.
  Eigen::Vector2d direction = Eigen::Vector2d::Zero();
};

/// q ≈ s·(1 + gᵀt/f)·R(θ)·p + t·(1 + gᵀp/f) in the correspondences' units (focal-scaled
/// coordinates: t in px; g, the ground normal's offset in the level frame, in rad).
struct GroundMotion {
  double tx = 0, ty = 0, theta = 0, log_scale = 0;
  Eigen::Vector2d tilt = Eigen::Vector2d::Zero();

  /// As an affine map q ≈ A·p + b (f: the focal length in px).
  void affine(double f, Eigen::Matrix2d& A, Eigen::Vector2d& b) const noexcept {
    const double s = std::exp(log_scale) * (1 + (tx * tilt.x() + ty * tilt.y()) / f);
    const double c = std::cos(theta), sn = std::sin(theta);
    A << s * c + tx * tilt.x() / f, -s * sn + tx * tilt.y() / f, s * sn + ty * tilt.x() / f, s * c + ty * tilt.y() / f;
    b << tx, ty;
  }
};

struct TiltedGroundFit {
  bool ok = false;
  GroundMotion motion;
  /// Of (t_x, t_y, θ, ln s, g_x, g_y) — the library's one order: SE2/Sim2's tangent and RANSAC's
  /// covariance start (t, θ, σ) too; rows of parameters not fitted are zero.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  double residual_rms = 0;
  /// var(θ) with g fitted over var(θ) with g held at zero (≥ 1): what separating the tilt costs.
  double theta_variance_inflation = 1;
};

namespace detail {
// Parameter slots, in the library's order (t, θ, σ) followed by the tilt.
enum GroundSlot : int { k_tx = 0, k_ty = 1, k_theta = 2, k_log_scale = 3, k_gx = 4, k_gy = 5 };
// ∂X/∂p_k for X = [A | b] of GroundMotion, p = (t_x, t_y, θ, ln s, g_x, g_y):
// A = s·(1 + gᵀt/f)·R(θ) + t·gᵀ/f, b = t.
inline void ground_motion_jacobians(const Eigen::Matrix<double, 6, 1>& p, double f,
                                    Eigen::Matrix<double, 2, 3> (&D)[6]) noexcept {
  const double gx = p(k_gx), gy = p(k_gy);
  const double s0 = std::exp(p(k_log_scale)), s = s0 * (1 + (p(0) * gx + p(1) * gy) / f);
  const double c = std::cos(p(2)), sn = std::sin(p(2));
  const double kx = s0 * gx / f, ky = s0 * gy / f, lx = s0 * p(0) / f, ly = s0 * p(1) / f;
  D[k_tx] << kx * c + gx / f, -kx * sn + gy / f, 1, kx * sn, kx * c, 0;
  D[k_ty] << ky * c, -ky * sn, 0, ky * sn + gx / f, ky * c + gy / f, 1;
  D[k_theta] << -s * sn, -s * c, 0, s * c, -s * sn, 0;
  D[k_log_scale] << s * c, -s * sn, 0, s * sn, s * c, 0;
  D[k_gx] << lx * c + p(0) / f, -lx * sn, 0, lx * sn + p(1) / f, lx * c, 0;
  D[k_gy] << ly * c, -ly * sn + p(0) / f, 0, ly * sn, ly * c + p(1) / f, 0;
}
// With a tilt direction n, the parameters' g_x slot stands for γ (g = g₀ + γ·n): its Jacobian is
// n_x·∂X/∂g_x + n_y·∂X/∂g_y and g_y is not fitted.
inline void restrict_tilt(const Eigen::Vector2d& n, Eigen::Matrix<double, 2, 3> (&D)[6]) noexcept {
  if (n.isZero()) return;
  D[k_gx] = n.x() * D[k_gx] + n.y() * D[k_gy];
}
inline void apply_step(const Eigen::Vector2d& n, const Eigen::Matrix<double, 6, 1>& step,
                       Eigen::Matrix<double, 6, 1>& p) noexcept {
  if (n.isZero()) {
    p += step;
    return;
  }
  for (int k = 0; k < 6; ++k)
    if (k != k_gx && k != k_gy) p(k) += step(k);
  p(k_gx) += step(k_gx) * n.x(), p(k_gy) += step(k_gx) * n.y();
}
inline Eigen::Matrix<double, 6, 1> ground_motion_vector(const GroundMotion& m, bool fit_tilt) noexcept {
  Eigen::Matrix<double, 6, 1> p;
  p << m.tx, m.ty, m.theta, m.log_scale, fit_tilt ? m.tilt.x() : 0.0, fit_tilt ? m.tilt.y() : 0.0;
  return p;
}
// Which slots a fit estimates (with a tilt direction, g_x's slot stands for γ and g_y is held).
inline void fitted_slots(bool fit_scale, bool fit_tilt, const Eigen::Vector2d& direction, bool (&fitted)[6]) noexcept {
  fitted[k_tx] = fitted[k_ty] = fitted[k_theta] = true;
  fitted[k_log_scale] = fit_scale;
  fitted[k_gx] = fit_tilt;
  fitted[k_gy] = fit_tilt && direction.isZero();
}
// A symmetric positive definite H (a normal matrix; unfitted parameters carry identity rows)
// factored by LDLT, a third of a full-pivot LU's cost; false where H is not positive definite to
// working precision (a pivot below 1e-13 of the largest).
using Ldlt6 = Eigen::LDLT<Eigen::Matrix<double, 6, 6>>;
inline bool spd_factor(const Eigen::Matrix<double, 6, 6>& H, Ldlt6& ldlt) noexcept {
  ldlt.compute(H);
  if (ldlt.info() != Eigen::Success) return false;
  const auto d = ldlt.vectorD();
  return d.maxCoeff() > 0 && d.minCoeff() > 1e-13 * d.maxCoeff();
}
inline bool spd_inverse(const Eigen::Matrix<double, 6, 6>& H, Eigen::Matrix<double, 6, 6>& H_inv) noexcept {
  Ldlt6 ldlt;
  if (!spd_factor(H, ldlt)) return false;
  H_inv = ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
  return H_inv.allFinite();
}
}  // namespace detail

/// The sufficient statistics of one Newton step of a likelihood whose per-point curvature is a
/// 2×2 matrix M_i and gradient g_i (both in the correspondences' units, σ² factored out), for a
/// model affine in the source point: Σ M_i,ab·ŝ_c·ŝ_d and Σ g_i,a·ŝ_c, ŝ = (p_x, p_y, 1).
struct CurvatureMoments {
  double m[3][6] = {};  ///< ab ∈ {00, 01, 11} × cd ∈ {xx, xy, x1, yy, y1, 11}
  double g[2][3] = {};
};

/// One Newton step on `m` from the moments (prior_weight: σ²/σ_g², the prior N(prior_mean, σ_g²)
/// on g in σ² units).
/// H receives the normal matrix at the step's start (identity rows for parameters not fitted).
inline bool ground_motion_newton_step(const CurvatureMoments& cm, double f, bool fit_scale, bool fit_tilt, double prior_weight,
                                      const TiltPrior& prior, GroundMotion& m, Eigen::Matrix<double, 6, 6>& H) noexcept {
  const Eigen::Vector2d& n = prior.direction;
  bool fitted[6];
  detail::fitted_slots(fit_scale, fit_tilt, n, fitted);
  Eigen::Matrix<double, 6, 1> p = detail::ground_motion_vector(m, fit_tilt);
  Eigen::Matrix<double, 2, 3> D[6];
  detail::ground_motion_jacobians(p, f, D);
  detail::restrict_tilt(n, D);
  // T[a][b][c][d] = Σ M_ab·ŝ_c·ŝ_d unpacked from the symmetric storage.
  static constexpr int ab_index[2][2] = {{0, 1}, {1, 2}};
  static constexpr int cd_index[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
  H.setIdentity();
  Eigen::Matrix<double, 6, 1> G = Eigen::Matrix<double, 6, 1>::Zero();
  // H_kl = Σ_bd E_k[b][d]·D_l[b][d] with E_k[b][d] = Σ_ac D_k[a][c]·T[a][b][c][d].
  Eigen::Matrix<double, 2, 3> E[6];
  for (int k = 0; k < 6; ++k) {
    if (!fitted[k]) continue;
    for (int a = 0; a < 2; ++a)
      for (int c = 0; c < 3; ++c) G(k) += D[k](a, c) * cm.g[a][c];
    for (int b = 0; b < 2; ++b)
      for (int d = 0; d < 3; ++d) {
        double e = 0;
        for (int a = 0; a < 2; ++a)
          for (int c = 0; c < 3; ++c) e += D[k](a, c) * cm.m[ab_index[a][b]][cd_index[c][d]];
        E[k](b, d) = e;
      }
    for (int l = 0; l <= k; ++l)
      if (fitted[l]) H(k, l) = H(l, k) = E[k].cwiseProduct(D[l]).sum();
  }
  using detail::k_gx;
  const Eigen::Vector2d dev = p.segment<2>(k_gx) - prior.mean;
  if (fit_tilt && !n.isZero()) {
    G(k_gx) -= prior_weight * n.dot(dev), H(k_gx, k_gx) += prior_weight;
  } else if (fit_tilt) {
    for (int k = k_gx; k < k_gx + 2; ++k) G(k) -= prior_weight * dev(k - k_gx), H(k, k) += prior_weight;
  }
  detail::Ldlt6 ldlt;
  if (!detail::spd_factor(H, ldlt)) return false;
  const Eigen::Matrix<double, 6, 1> step = ldlt.solve(G);
  if (!step.allFinite()) return false;
  detail::apply_step(n, step, p);
  m.tx = p(0), m.ty = p(1), m.theta = p(2), m.log_scale = p(detail::k_log_scale);
  m.tilt = p.segment<2>(k_gx);
  return true;
}

/// The result of Newton steps: covariance σ²·H⁻¹ from the last step's normal matrix H (σ² units,
/// identity rows for parameters not fitted).
inline TiltedGroundFit ground_motion_result(const GroundMotion& m, const Eigen::Matrix<double, 6, 6>& H, bool fit_scale,
                                            bool fit_tilt, double sigma2, const Eigen::Vector2d& direction = {0, 0}) noexcept {
  bool fitted[6];
  detail::fitted_slots(fit_scale, fit_tilt, direction, fitted);
  TiltedGroundFit out;
  Eigen::Matrix<double, 6, 6> H_inv;
  if (!detail::spd_inverse(H, H_inv) || !detail::ground_motion_vector(m, fit_tilt).allFinite()) return out;
  out.covariance = sigma2 * H_inv;
  for (int k = 0; k < 6; ++k)
    if (!fitted[k]) out.covariance.row(k).setZero(), out.covariance.col(k).setZero();
  out.motion = m;
  if (!fit_tilt) out.motion.tilt.setZero();
  if (fit_tilt) {
    // θ's variance with g held: the same information without g's rows and columns.
    Eigen::Matrix<double, 6, 6> Hf = H;
    using detail::k_gx;
    using detail::k_gy;
    Hf.row(k_gx).setZero(), Hf.row(k_gy).setZero(), Hf.col(k_gx).setZero(), Hf.col(k_gy).setZero();
    Hf(k_gx, k_gx) = Hf(k_gy, k_gy) = 1;
    Eigen::Matrix<double, 6, 6> Hf_inv;
    if (detail::spd_inverse(Hf, Hf_inv)) {
      const double held = Hf_inv(2, 2) * sigma2;
      if (held > 0) out.theta_variance_inflation = std::max(1.0, out.covariance(2, 2) / held);
    }
  }
  out.ok = true;
  return out;
}

/// Least squares of GroundMotion to the moments by Gauss–Newton from `init`: t and θ always, ln s
/// if fit_scale (else held at init's), g if fit_tilt (else zero). f: the focal length in px.
inline TiltedGroundFit fit_ground_motion(const AffineMoments& mo, double f, const GroundMotion& init, bool fit_scale,
                                         bool fit_tilt, const TiltPrior& tilt_prior = {}, int iterations = 3) noexcept {
  TiltedGroundFit out;
  const Eigen::Matrix3d S2 = mo.symmetric();
  const double W = S2(2, 2);
  if (!(W > 0) || !(f > 0) || mo.count < 6) return out;
  const int P = 3 + (fit_tilt ? (tilt_prior.direction.isZero() ? 2 : 1) : 0) + (fit_scale ? 1 : 0);
  // A Gaussian likelihood is the Newton step's special case: per point the curvature w·I (its
  // moments Σ w·ŝŝᵀ for M₀₀ and M₁₁, none for M₀₁) and the gradient w·(q − X·ŝ), whose moments
  // are qs − X·S2 (X = [A | b]).
  CurvatureMoments cm;
  static constexpr int cd[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
  for (int c = 0; c < 6; ++c) cm.m[0][c] = cm.m[2][c] = S2(cd[c][0], cd[c][1]);
  GroundMotion m = init;
  if (!fit_tilt) m.tilt.setZero();
  Eigen::Matrix<double, 6, 6> H;
  double rss = 0, sigma2 = 1;
  for (int it = 0; it <= iterations; ++it) {
    Eigen::Matrix2d A;
    Eigen::Vector2d b;
    m.affine(f, A, b);
    Eigen::Matrix<double, 2, 3> X;
    X << A, b;
    // Σ w|q − X·ŝ|² = qq − 2·tr(X·qsᵀ) + tr(X·S2·Xᵀ).
    rss = std::max(0.0, mo.qq - 2 * X.cwiseProduct(mo.qs).sum() + (X * S2 * X.transpose()).trace());
    // Data σ² from the current residuals (at least 0.1 px): it sets the prior's weight.
    sigma2 = std::max(1e-2, rss / std::max(1.0, 2 * W - P));
    const double prior = tilt_prior.sigma_rad > 0 ? sigma2 / (tilt_prior.sigma_rad * tilt_prior.sigma_rad) : 0;
    const Eigen::Matrix<double, 2, 3> G = mo.qs - X * S2;
    for (int a = 0; a < 2; ++a)
      for (int c = 0; c < 3; ++c) cm.g[a][c] = G(a, c);
    GroundMotion next = m;
    if (!ground_motion_newton_step(cm, f, fit_scale, fit_tilt, prior, tilt_prior, next, H)) return out;
    if (it == iterations) break;  // the last pass only evaluates H at the solution
    m = next;
  }
  out = ground_motion_result(m, H, fit_scale, fit_tilt, sigma2, tilt_prior.direction);
  out.residual_rms = std::sqrt(rss / std::max(1.0, 2 * W));
  return out;
}

}  // namespace egoflow
