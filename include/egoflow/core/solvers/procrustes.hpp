#pragma once
// Closed-form solvers for dst ≈ T(src), T in SE(2) or Sim(2).
//
// With points as complex numbers, the weighted least-squares problem min Σ wᵢ |a·pᵢ + t − qᵢ|²
// (a = s·e^{iθ}) has, after centring on the weighted centroids p̄, q̄ (Umeyama 1991, Eq. 40–42 in 2-D):
//     Sim(2): a = Σ wᵢ q̃ᵢ conj(p̃ᵢ) / Σ wᵢ |p̃ᵢ|²           t = q̄ − a·p̄
//     SE(2):  e^{iθ} = C/|C| with C = Σ wᵢ q̃ᵢ conj(p̃ᵢ)      t = q̄ − e^{iθ}·p̄   (2-D Procrustes)
// The minimal solvers are the same formulas on two points; they refuse coincident points.
#include <Eigen/Core>
#include <complex>
#include <cstddef>
#include <cstdint>

#include "egoflow/core/geometry/se2.hpp"

namespace egoflow {

/// Correspondences as structure of arrays over caller memory: dst[i] ≈ T(src[i]). Separate
/// coordinate arrays let the scoring loop vectorise (SSE/AVX on x86, NEON on the Pi).
template <class S>
struct Correspondences {
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  const S* src_x = nullptr;
  const S* src_y = nullptr;
  const S* dst_x = nullptr;
  const S* dst_y = nullptr;
  const S* weight = nullptr;  ///< optional, nullptr = all 1
  std::size_t size = 0;

  S w(std::size_t i) const noexcept { return weight ? weight[i] : S(1); }
  Vec2 src(std::size_t i) const noexcept { return {src_x[i], src_y[i]}; }
  Vec2 dst(std::size_t i) const noexcept { return {dst_x[i], dst_y[i]}; }
};

/// Raw weighted moments of a correspondence set, accumulated in double: Σw, Σw·p, Σw·q, Σw|p|²,
/// Σw|q|² and Σw·q·conj(p). Both least-squares solutions, their residual sum of squares and their
/// information matrices follow from these in closed form.
struct SimilarityMoments {
  double w = 0, px = 0, py = 0, qx = 0, qy = 0, pp = 0, qq = 0, cr = 0, ci = 0;
  void add(double wi, double sx, double sy, double tx, double ty) noexcept {
    w += wi;
    px += wi * sx, py += wi * sy, qx += wi * tx, qy += wi * ty;
    pp += wi * (sx * sx + sy * sy);
    qq += wi * (tx * tx + ty * ty);
    cr += wi * (tx * sx + ty * sy);  // Re(q·conj(p))
    ci += wi * (ty * sx - tx * sy);  // Im(q·conj(p))
  }
  // Σ w·|a·p + t − q|² for the model p ↦ a·p + t (clamped at 0 against rounding).
  double weighted_rss(double ar, double ai, double tx, double ty) const noexcept {
    const double apx = ar * px - ai * py, apy = ai * px + ar * py;
    const double rss = (ar * ar + ai * ai) * pp + w * (tx * tx + ty * ty) + qq + 2 * (tx * apx + ty * apy) -
                       2 * (tx * qx + ty * qy) - 2 * (ar * cr + ai * ci);
    return rss > 0 ? rss : 0;
  }
  // Centred terms: p̄, q̄, C = Σw·q̃·conj(p̃), spread = Σw|p̃|². False if weight or spread vanish.
  template <class S>
  bool centred(std::complex<S>& p_bar, std::complex<S>& q_bar, std::complex<S>& cross, S& spread) const noexcept {
    if (!(w > 0)) return false;
    const double mpx = px / w, mpy = py / w, mqx = qx / w, mqy = qy / w;
    const double spread_d = pp - w * (mpx * mpx + mpy * mpy);
    p_bar = {S(mpx), S(mpy)};
    q_bar = {S(mqx), S(mqy)};
    cross = {S(cr - w * (mqx * mpx + mqy * mpy)), S(ci - w * (mqy * mpx - mqx * mpy))};
    spread = S(spread_d);
    return spread_d > 1e-12 * pp && spread_d > 0;
  }
};

namespace detail {
template <class S>
std::complex<S> as_complex(const Eigen::Matrix<S, 2, 1>& v) noexcept {
  return {v.x(), v.y()};
}
template <class S>
Eigen::Matrix<S, 2, 1> as_vec(std::complex<S> c) noexcept {
  return {c.real(), c.imag()};
}

template <class S>
SimilarityMoments moments_of(const Correspondences<S>& d, const std::uint32_t* idx, std::size_t n) noexcept {
  SimilarityMoments m;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = idx ? idx[k] : k;
    m.add(double(d.w(i)), double(d.src_x[i]), double(d.src_y[i]), double(d.dst_x[i]), double(d.dst_y[i]));
  }
  return m;
}
}  // namespace detail

/// Minimal SE(2) from two correspondences (the least-squares solution for two points).
/// Returns false when the two source points are closer than sqrt(min_sep_sq).
template <class S>
bool solve_se2_minimal(const Eigen::Matrix<S, 2, 1>& p0, const Eigen::Matrix<S, 2, 1>& p1, const Eigen::Matrix<S, 2, 1>& q0,
                       const Eigen::Matrix<S, 2, 1>& q1, S min_sep_sq, SE2<S>& out) noexcept {
  const std::complex<S> dp = detail::as_complex<S>(p1 - p0);
  const std::complex<S> dq = detail::as_complex<S>(q1 - q0);
  if (!(std::norm(dp) >= min_sep_sq) || !(std::norm(dq) > S(0))) return false;
  const std::complex<S> c = dq * std::conj(dp);
  const std::complex<S> rot = c / std::sqrt(std::norm(c));
  const std::complex<S> pm = detail::as_complex<S>((p0 + p1) / S(2));
  const std::complex<S> qm = detail::as_complex<S>((q0 + q1) / S(2));
  out = SE2<S>::from_complex(rot, detail::as_vec(qm - rot * pm));
  return true;
}

/// Minimal Sim(2) from two correspondences (exact).
template <class S>
bool solve_sim2_minimal(const Eigen::Matrix<S, 2, 1>& p0, const Eigen::Matrix<S, 2, 1>& p1, const Eigen::Matrix<S, 2, 1>& q0,
                        const Eigen::Matrix<S, 2, 1>& q1, S min_sep_sq, Sim2<S>& out) noexcept {
  const std::complex<S> dp = detail::as_complex<S>(p1 - p0);
  const std::complex<S> dq = detail::as_complex<S>(q1 - q0);
  if (!(std::norm(dp) >= min_sep_sq) || !(std::norm(dq) > S(0))) return false;
  const std::complex<S> a = dq / dp;
  out = Sim2<S>::from_complex(a, detail::as_vec(detail::as_complex(q0) - a * detail::as_complex(p0)));
  return true;
}

/// Least-squares SE(2) from accumulated moments. False if degenerate.
template <class S>
bool se2_from_moments(const SimilarityMoments& mo, SE2<S>& out) noexcept {
  std::complex<S> pb, qb, c;
  S spread;
  if (!mo.centred(pb, qb, c, spread)) return false;
  const S cabs = std::sqrt(std::norm(c));  // |c| without hypot's overflow care: c is bounded
  if (!(cabs > S(0))) return false;
  const std::complex<S> rot = c / cabs;
  out = SE2<S>::from_complex(rot, detail::as_vec(qb - rot * pb));
  return true;
}

/// Least-squares Sim(2) from accumulated moments. False if degenerate.
template <class S>
bool sim2_from_moments(const SimilarityMoments& mo, Sim2<S>& out) noexcept {
  std::complex<S> pb, qb, c;
  S spread;
  if (!mo.centred(pb, qb, c, spread)) return false;
  const std::complex<S> a = c / spread;
  if (!(std::norm(a) > S(0))) return false;
  out = Sim2<S>::from_complex(a, detail::as_vec(qb - a * pb));
  return true;
}

/// Weighted least-squares SE(2) over idx[0..n) (idx == nullptr: all of d). False if degenerate.
template <class S>
bool fit_se2_least_squares(const Correspondences<S>& d, const std::uint32_t* idx, std::size_t n, SE2<S>& out) noexcept {
  return se2_from_moments(detail::moments_of(d, idx, n), out);
}

/// Weighted least-squares Sim(2) (Umeyama with scale) over idx[0..n). False if degenerate.
template <class S>
bool fit_sim2_least_squares(const Correspondences<S>& d, const std::uint32_t* idx, std::size_t n, Sim2<S>& out) noexcept {
  return sim2_from_moments(detail::moments_of(d, idx, n), out);
}

}  // namespace egoflow
