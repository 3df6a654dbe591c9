#pragma once
// Estimator policies for egoflow::ransac (robust/ransac.hpp): SE(2) and Sim(2) on 2-D point
// correspondences. Both are small value types that reference caller memory. Both models act as
// p ↦ a·p + t with a complex a, so they share the residual code and its vectorised scoring.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>

#include "egoflow/core/geometry/se2.hpp"
#include "egoflow/core/solvers/procrustes.hpp"

namespace egoflow {

// GCC and Clang vector extensions make the two hot loops below SIMD (SSE2 on x86, NEON on the Pi)
// without -ffast-math; elsewhere (or with EGOFLOW_NO_VECTOR_EXTENSIONS) the loops' scalar tails
// do all the work: the same sums in another order.
#if (defined(__GNUC__) || defined(__clang__)) && !defined(EGOFLOW_NO_VECTOR_EXTENSIONS)
#define EGOFLOW_VECTOR_EXTENSIONS 1
#else
#define EGOFLOW_VECTOR_EXTENSIONS 0
#endif

namespace detail {
#if EGOFLOW_VECTOR_EXTENSIONS
// 16-byte vectors of the scalar and the matching lane mask.
template <class S>
struct Simd;
template <>
struct Simd<float> {
  typedef float v __attribute__((vector_size(16)));
  typedef std::int32_t m __attribute__((vector_size(16)));
  static constexpr std::size_t lanes = 4;
};
template <>
struct Simd<double> {
  typedef double v __attribute__((vector_size(16)));
  typedef std::int64_t m __attribute__((vector_size(16)));
  static constexpr std::size_t lanes = 2;
};
template <class V, class S>
V load(const S* p) noexcept {
  V v;
  std::memcpy(&v, p, sizeof(V));  // unaligned load (movups / vld1q)
  return v;
}
#endif

template <class S>
std::complex<S> linear_part(const SE2<S>& m) noexcept {
  return m.unit_complex();
}
template <class S>
std::complex<S> linear_part(const Sim2<S>& m) noexcept {
  return m.complex();
}

template <class S, class Model>
struct PointEstimatorBase {
  using Scalar = S;
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  static constexpr std::size_t sample_size = 2;
  static constexpr std::size_t chunk = 64;  // points between early-exit checks

  Correspondences<S> data;
  /// Samples whose two source points are closer than this are rejected as degenerate.
  S min_sample_separation = S(1);

  std::size_t num_data() const noexcept { return data.size; }
  S weight(std::size_t i) const noexcept { return data.w(i); }
  S squared_error(const Model& m, std::size_t i) const noexcept { return (m * data.src(i) - data.dst(i)).squaredNorm(); }

  // Applies f(e2) to the squared residuals of points [begin, begin + len) as one lazily evaluated
  // Eigen array expression, so the residuals are never stored (SSE on x86, NEON on the Pi).
  template <class F>
  auto on_residuals(const Model& m, std::size_t begin, std::size_t len, F&& f) const noexcept {
    using Map = Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>;
    const std::complex<S> a = linear_part(m);
    const S ar = a.real(), ai = a.imag(), tx = m.translation().x(), ty = m.translation().y();
    const Map sx(data.src_x + begin, Eigen::Index(len)), sy(data.src_y + begin, Eigen::Index(len));
    const Map dx(data.dst_x + begin, Eigen::Index(len)), dy(data.dst_y + begin, Eigen::Index(len));
    return f((ar * sx - ai * sy + (tx - dx)).square() + (ai * sx + ar * sy + (ty - dy)).square());
  }

  /// MSAC cost Σ wᵢ·min(eᵢ², τ²); returns +inf once the model is shown worse than `bail`: the
  /// partial sum is checked after each block of `chunk` points, and since every term is ≥ 0 a
  /// partial sum above `bail` proves the whole one is (exact: the loop's result does not change).
  /// min() maps a NaN residual to τ² (SSE/NEON min returns its second operand on NaN): NaN is an outlier.
  double cost(const Model& m, S tau2, double bail) const noexcept {
    return data.weight ? cost_impl<true>(m, tau2, bail) : cost_impl<false>(m, tau2, bail);
  }
  template <bool Weighted>
  double cost_impl(const Model& m, S tau2, double bail) const noexcept {
    const std::complex<S> a = linear_part(m);
    const S ar = a.real(), ai = a.imag(), tx = m.translation().x(), ty = m.translation().y();
    const S *SX = data.src_x, *SY = data.src_y, *DX = data.dst_x, *DY = data.dst_y, *W = data.weight;
#if EGOFLOW_VECTOR_EXTENSIONS
    using V = typename detail::Simd<S>::v;
    using M = typename detail::Simd<S>::m;
    constexpr std::size_t lanes = detail::Simd<S>::lanes;
    const V vtau2 = V{} + tau2;
#endif
    double total = 0.0;
    for (std::size_t b = 0; b < data.size; b += chunk) {
      const std::size_t end = std::min(b + chunk, data.size);
      std::size_t i = b;
      S part = S(0);
#if EGOFLOW_VECTOR_EXTENSIONS
      V acc{};
      for (; i + lanes <= end; i += lanes) {
        const V x = detail::load<V>(SX + i), y = detail::load<V>(SY + i);
        const V rx = ar * x - ai * y + tx - detail::load<V>(DX + i);
        const V ry = ai * x + ar * y + ty - detail::load<V>(DY + i);
        const V e2 = rx * rx + ry * ry;
        const M in = e2 < vtau2;  // NaN compares false: an outlier
        const V t = V((M(e2) & in) | (M(vtau2) & ~in));
        acc += Weighted ? detail::load<V>(W + i) * t : t;
      }
      for (std::size_t l = 0; l < lanes; ++l) part += acc[l];
#endif
      for (; i < end; ++i) {  // tail
        const S rx = ar * SX[i] - ai * SY[i] + tx - DX[i], ry = ai * SX[i] + ar * SY[i] + ty - DY[i];
        const S e2 = rx * rx + ry * ry;
        part += (Weighted ? W[i] : S(1)) * (e2 < tau2 ? e2 : tau2);
      }
      total += double(part);
      if (total > bail) return std::numeric_limits<double>::infinity();
    }
    return total;
  }

  // Materialises the squared residuals of one block (vectorised by Eigen) into e2.
  void block_residuals(const Model& m, std::size_t begin, std::size_t len, S* e2) const noexcept {
    on_residuals(m, begin, len, [&](const auto& expr) {
      Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>>(e2, Eigen::Index(len)) = expr;
      return 0;
    });
  }

  // Comparisons and selects below are plain loops: GCC vectorises them (an integer reduction and
  // a masked store), Eigen 3.4 does not vectorise select() or count().
  std::size_t count_inliers(const Model& m, S tau2) const noexcept {
    alignas(64) S e2[chunk];
    std::size_t count = 0;
    for (std::size_t b = 0; b < data.size; b += chunk) {
      const std::size_t len = std::min(chunk, data.size - b);
      block_residuals(m, b, len, e2);
      unsigned c = 0;
      for (std::size_t k = 0; k < len; ++k) c += e2[k] < tau2;
      count += c;
    }
    return count;
  }

  /// Moments of the inliers of m (eᵢ² < τ²) in one pass, for a refit without an index list.
  /// One fused loop with `lanes` independent accumulators, which the compiler vectorises without
  /// -ffast-math (no reassociation needed); the lane sums are folded into double every block of
  /// `chunk` points, so float keeps ~1e-7 relative accuracy on raw pixel coordinates.
  /// Also returns, in `cost`, the MSAC cost of m (Σ wᵢ·min(eᵢ², τ²)).
  /// with_qq: also Σw|q|² (only the residual sum of squares needs it).
  SimilarityMoments inlier_moments(const Model& m, S tau2, std::size_t& count, double& cost,
                                   bool with_qq = false) const noexcept {
    if (with_qq)
      return data.weight ? inlier_moments_impl<true, true>(m, tau2, count, cost)
                         : inlier_moments_impl<false, true>(m, tau2, count, cost);
    return data.weight ? inlier_moments_impl<true, false>(m, tau2, count, cost)
                       : inlier_moments_impl<false, false>(m, tau2, count, cost);
  }
  // One fused pass with GCC/Clang vector extensions: 16-byte vectors lower to SSE2 on x86 and NEON
  // on the Pi, and unlike a scalar loop they need no -ffast-math to vectorise the reductions
  // (each lane is its own accumulator). The lane sums are folded into double every block of
  // `chunk` points, so float keeps ~1e-7 relative accuracy on raw pixel coordinates.
  template <bool Weighted, bool WithQQ>
  SimilarityMoments inlier_moments_impl(const Model& m, S tau2, std::size_t& count, double& cost) const noexcept {
    const std::complex<S> a = linear_part(m);
    const S ar = a.real(), ai = a.imag(), tx = m.translation().x(), ty = m.translation().y();
    const S *SX = data.src_x, *SY = data.src_y, *DX = data.dst_x, *DY = data.dst_y, *W = data.weight;
    SimilarityMoments mo;
    count = 0;
    cost = 0;
#if EGOFLOW_VECTOR_EXTENSIONS
    using V = typename detail::Simd<S>::v;
    using M = typename detail::Simd<S>::m;
    constexpr std::size_t lanes = detail::Simd<S>::lanes;
    const V vtau2 = V{} + tau2;
#endif
    for (std::size_t b = 0; b < data.size; b += chunk) {
      const std::size_t end = std::min(b + chunk, data.size);
      std::size_t i = b;
#if EGOFLOW_VECTOR_EXTENSIONS
      V aw{}, apx{}, apy{}, aqx{}, aqy{}, app{}, aqq{}, acr{}, aci{}, acost{};
      M acnt{};
      for (; i + lanes <= end; i += lanes) {
        const V x = detail::load<V>(SX + i), y = detail::load<V>(SY + i);
        const V u = detail::load<V>(DX + i), v = detail::load<V>(DY + i);
        const V rx = ar * x - ai * y + tx - u, ry = ai * x + ar * y + ty - v;
        const V e2 = rx * rx + ry * ry;
        const M in = e2 < vtau2;  // all-ones lanes for inliers (NaN compares false: an outlier)
        const V wall = Weighted ? detail::load<V>(W + i) : V{} + S(1);
        const V w = V(M(wall) & in);
        acnt -= in;
        acost += wall * V((M(e2) & in) | (M(vtau2) & ~in));
        aw += w, apx += w * x, apy += w * y, aqx += w * u, aqy += w * v;
        app += w * (x * x + y * y);
        if (WithQQ) aqq += w * (u * u + v * v);
        acr += w * (u * x + v * y), aci += w * (v * x - u * y);
      }
      for (std::size_t l = 0; l < lanes; ++l) {
        count += std::size_t(acnt[l]);
        mo.w += double(aw[l]), mo.px += double(apx[l]), mo.py += double(apy[l]);
        mo.qx += double(aqx[l]), mo.qy += double(aqy[l]), mo.pp += double(app[l]), mo.qq += double(aqq[l]);
        mo.cr += double(acr[l]), mo.ci += double(aci[l]);
        cost += double(acost[l]);
      }
#endif
      for (; i < end; ++i) {  // tail
        const S x = SX[i], y = SY[i], u = DX[i], v = DY[i];
        const S rx = ar * x - ai * y + tx - u, ry = ai * x + ar * y + ty - v;
        const S e2 = rx * rx + ry * ry;
        const double wi = double(Weighted ? W[i] : S(1));
        if (!(e2 < tau2)) {
          cost += wi * double(tau2);
          continue;
        }
        ++count;
        cost += wi * double(e2);
        mo.add(wi, double(x), double(y), double(u), double(v));
      }
    }
    return mo;
  }

  /// Inlier flags (eᵢ² < τ²) for every datum; returns the count.
  std::size_t inlier_flags(const Model& m, S tau2, std::uint8_t* mask) const noexcept {
    alignas(64) S e2[chunk];
    std::size_t count = 0;
    for (std::size_t b = 0; b < data.size; b += chunk) {
      const std::size_t len = std::min(chunk, data.size - b);
      block_residuals(m, b, len, e2);
      for (std::size_t k = 0; k < len; ++k) {
        const bool in = e2[k] < tau2;
        mask[b + k] = in;
        count += in;
      }
    }
    return count;
  }
};
}  // namespace detail

/// dst ≈ R(θ)·src + t. Parameters for the covariance: (tx, ty, θ).
template <class S>
struct SE2Estimator : detail::PointEstimatorBase<S, SE2<S>> {
  using Model = SE2<S>;
  static constexpr int dof = 3;
  using Base = detail::PointEstimatorBase<S, SE2<S>>;
  using typename Base::Vec2;

  SE2Estimator(const Correspondences<S>& d, S min_sep = S(1)) noexcept : Base{d, min_sep} {}

  bool minimal_solve(const std::uint32_t* s, Model& out) const noexcept {
    const auto& d = this->data;
    return solve_se2_minimal(d.src(s[0]), d.src(s[1]), d.dst(s[0]), d.dst(s[1]),
                             this->min_sample_separation * this->min_sample_separation, out);
  }
  bool least_squares(const std::uint32_t* idx, std::size_t n, Model& out) const noexcept {
    return fit_se2_least_squares(this->data, idx, n, out);
  }
  /// Least squares on the inliers of m in one pass; `count` and `cost` receive m's inlier count
  /// and MSAC cost.
  bool refit_inliers(const Model& m, S tau2, Model& out, std::size_t& count, double& cost) const noexcept {
    return se2_from_moments(this->inlier_moments(m, tau2, count, cost), out);
  }
  /// Information matrix H = Σ wᵢ JᵢᵀJᵢ over the inliers of m and their weighted residual sum of
  /// squares, in closed form from the moments (J as in residual_jacobian).
  void inlier_information(const Model& m, S tau2, Eigen::Matrix<double, dof, dof>& H, double& wrss, double& wsum,
                          std::size_t& count) const noexcept {
    double cost;
    const SimilarityMoments mo = this->inlier_moments(m, tau2, count, cost, true);
    const double c = double(m.unit_complex().real()), sn = double(m.unit_complex().imag());
    const double rpx = c * mo.px - sn * mo.py, rpy = sn * mo.px + c * mo.py;
    H << mo.w, 0, -rpy, 0, mo.w, rpx, -rpy, rpx, mo.pp;
    wsum = mo.w;
    wrss = mo.weighted_rss(c, sn, double(m.translation().x()), double(m.translation().y()));
  }
  /// r = T(p) − q and ∂r/∂(tx, ty, θ).
  void residual_jacobian(const Model& m, std::size_t i, Vec2& r, Eigen::Matrix<S, 2, dof>& J) const noexcept {
    const Vec2 rp = m.rotation() * this->data.src(i);
    r = rp + m.translation() - this->data.dst(i);
    J << S(1), S(0), -rp.y(), S(0), S(1), rp.x();
  }
};

/// dst ≈ s·R(θ)·src + t. Parameters for the covariance: (tx, ty, θ, σ = ln s).
template <class S>
struct Sim2Estimator : detail::PointEstimatorBase<S, Sim2<S>> {
  using Model = Sim2<S>;
  static constexpr int dof = 4;
  using Base = detail::PointEstimatorBase<S, Sim2<S>>;
  using typename Base::Vec2;

  Sim2Estimator(const Correspondences<S>& d, S min_sep = S(1)) noexcept : Base{d, min_sep} {}

  bool minimal_solve(const std::uint32_t* s, Model& out) const noexcept {
    const auto& d = this->data;
    return solve_sim2_minimal(d.src(s[0]), d.src(s[1]), d.dst(s[0]), d.dst(s[1]),
                              this->min_sample_separation * this->min_sample_separation, out);
  }
  bool least_squares(const std::uint32_t* idx, std::size_t n, Model& out) const noexcept {
    return fit_sim2_least_squares(this->data, idx, n, out);
  }
  bool refit_inliers(const Model& m, S tau2, Model& out, std::size_t& count, double& cost) const noexcept {
    return sim2_from_moments(this->inlier_moments(m, tau2, count, cost), out);
  }
  void inlier_information(const Model& m, S tau2, Eigen::Matrix<double, dof, dof>& H, double& wrss, double& wsum,
                          std::size_t& count) const noexcept {
    double cost;
    const SimilarityMoments mo = this->inlier_moments(m, tau2, count, cost, true);
    const double ar = double(m.complex().real()), ai = double(m.complex().imag());
    const double apx = ar * mo.px - ai * mo.py, apy = ai * mo.px + ar * mo.py, s2pp = (ar * ar + ai * ai) * mo.pp;
    H << mo.w, 0, -apy, apx, 0, mo.w, apx, apy, -apy, apx, s2pp, 0, apx, apy, 0, s2pp;
    wsum = mo.w;
    wrss = mo.weighted_rss(ar, ai, double(m.translation().x()), double(m.translation().y()));
  }
  void residual_jacobian(const Model& m, std::size_t i, Vec2& r, Eigen::Matrix<S, 2, dof>& J) const noexcept {
    const Vec2 ap = m.linear() * this->data.src(i);
    r = ap + m.translation() - this->data.dst(i);
    J << S(1), S(0), -ap.y(), ap.x(), S(0), S(1), ap.x(), ap.y();
  }
};

}  // namespace egoflow
