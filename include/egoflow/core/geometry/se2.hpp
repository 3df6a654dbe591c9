#pragma once
// SE(2) and Sim(2) (4-DOF similarity) on the scalar of your choice.
//
// Both store the linear part as a complex number a = s·e^{iθ} (s = 1 for SE(2)), so composition and
// action are a handful of multiply-adds. Tangent order, as in Sophus: SE(2) ξ = (ρx, ρy, θ);
// Sim(2) ξ = (ρx, ρy, θ, σ) with s = e^σ. exp(ξ) = (e^{z}, W(z)·ρ) with z = σ + iθ and
// W(z) = (e^z − 1)/z, the closed form of ∫₀¹ e^{zu} du (evaluated without cancellation near 0).
#include <Eigen/Core>
#include <cmath>
#include <complex>

namespace egoflow {

namespace detail {
// (e^z − 1)/z for z = sigma + i·theta, accurate for small |z|: the real part of e^z − 1 is
// expm1(σ)·cos θ − 2 sin²(θ/2), which has no cancellation.
template <class S>
std::complex<S> expm1_over_z(S sigma, S theta) noexcept {
  const S es = std::exp(sigma);
  const S half_sin = std::sin(theta / S(2));
  const std::complex<S> num(std::expm1(sigma) * std::cos(theta) - S(2) * half_sin * half_sin, es * std::sin(theta));
  const std::complex<S> z(sigma, theta);
  if (std::abs(z) < S(1e-12)) return {S(1) + sigma / S(2), theta / S(2)};
  return num / z;
}
}  // namespace detail

template <class S>
class SE2 {
 public:
  using Scalar = S;
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  using Mat2 = Eigen::Matrix<S, 2, 2>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  using Tangent = Eigen::Matrix<S, 3, 1>;  ///< (ρx, ρy, θ)
  static constexpr int dof = 3;

  SE2() noexcept : rot_(S(1), S(0)), t_(Vec2::Zero()) {}
  SE2(S theta_rad, const Vec2& t) noexcept : rot_(std::cos(theta_rad), std::sin(theta_rad)), t_(t) {}
  /// From a unit complex number; it is renormalised.
  static SE2 from_complex(std::complex<S> unit, const Vec2& t) noexcept {
    SE2 g;
    const S n = std::sqrt(std::norm(unit));
    g.rot_ = n > S(0) ? unit / n : std::complex<S>(S(1), S(0));
    g.t_ = t;
    return g;
  }
  static SE2 identity() noexcept { return SE2(); }

  S angle() const noexcept { return std::arg(rot_); }
  std::complex<S> unit_complex() const noexcept { return rot_; }
  Mat2 rotation() const noexcept {
    Mat2 r;
    r << rot_.real(), -rot_.imag(), rot_.imag(), rot_.real();
    return r;
  }
  const Vec2& translation() const noexcept { return t_; }
  Mat3 matrix() const noexcept {
    Mat3 m = Mat3::Identity();
    m.template topLeftCorner<2, 2>() = rotation();
    m.template topRightCorner<2, 1>() = t_;
    return m;
  }

  Vec2 operator*(const Vec2& p) const noexcept {
    return {rot_.real() * p.x() - rot_.imag() * p.y() + t_.x(), rot_.imag() * p.x() + rot_.real() * p.y() + t_.y()};
  }
  SE2 operator*(const SE2& o) const noexcept {
    SE2 g;
    g.rot_ = rot_ * o.rot_;
    g.t_ = (*this) * o.t_;
    return g;
  }
  SE2 inverse() const noexcept {
    SE2 g;
    g.rot_ = std::conj(rot_);
    const std::complex<S> t = -(g.rot_ * std::complex<S>(t_.x(), t_.y()));
    g.t_ = Vec2(t.real(), t.imag());
    return g;
  }

  static SE2 exp(const Tangent& xi) noexcept {
    const std::complex<S> w = detail::expm1_over_z(S(0), xi[2]);
    const std::complex<S> t = w * std::complex<S>(xi[0], xi[1]);
    return SE2(xi[2], Vec2(t.real(), t.imag()));
  }
  Tangent log() const noexcept {
    const S theta = angle();
    const std::complex<S> rho = std::complex<S>(t_.x(), t_.y()) / detail::expm1_over_z(S(0), theta);
    return Tangent(rho.real(), rho.imag(), theta);
  }

  template <class T>
  SE2<T> cast() const noexcept {
    return SE2<T>::from_complex(std::complex<T>(T(rot_.real()), T(rot_.imag())), t_.template cast<T>());
  }

 private:
  std::complex<S> rot_;
  Vec2 t_;
};

/// 4-DOF similarity p ↦ s·R(θ)·p + t. In the image a height change shows as this scale.
template <class S>
class Sim2 {
 public:
  using Scalar = S;
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  using Mat2 = Eigen::Matrix<S, 2, 2>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  using Tangent = Eigen::Matrix<S, 4, 1>;  ///< (ρx, ρy, θ, σ), s = e^σ
  static constexpr int dof = 4;

  Sim2() noexcept : a_(S(1), S(0)), t_(Vec2::Zero()) {}
  Sim2(S scale, S theta_rad, const Vec2& t) noexcept : a_(std::polar(scale, theta_rad)), t_(t) {}
  explicit Sim2(const SE2<S>& g) noexcept : a_(g.unit_complex()), t_(g.translation()) {}
  static Sim2 from_complex(std::complex<S> a, const Vec2& t) noexcept {
    Sim2 g;
    g.a_ = a;
    g.t_ = t;
    return g;
  }
  static Sim2 identity() noexcept { return Sim2(); }

  S scale() const noexcept { return std::abs(a_); }
  S angle() const noexcept { return std::arg(a_); }
  std::complex<S> complex() const noexcept { return a_; }
  const Vec2& translation() const noexcept { return t_; }
  Mat2 linear() const noexcept {
    Mat2 r;
    r << a_.real(), -a_.imag(), a_.imag(), a_.real();
    return r;
  }
  Mat3 matrix() const noexcept {
    Mat3 m = Mat3::Identity();
    m.template topLeftCorner<2, 2>() = linear();
    m.template topRightCorner<2, 1>() = t_;
    return m;
  }
  /// The rigid part (scale dropped).
  SE2<S> se2() const noexcept { return SE2<S>::from_complex(a_, t_); }

  Vec2 operator*(const Vec2& p) const noexcept {
    return {a_.real() * p.x() - a_.imag() * p.y() + t_.x(), a_.imag() * p.x() + a_.real() * p.y() + t_.y()};
  }
  Sim2 operator*(const Sim2& o) const noexcept { return from_complex(a_ * o.a_, (*this) * o.t_); }
  Sim2 inverse() const noexcept {
    const std::complex<S> ai = S(1) / a_;
    const std::complex<S> t = -(ai * std::complex<S>(t_.x(), t_.y()));
    return from_complex(ai, Vec2(t.real(), t.imag()));
  }

  static Sim2 exp(const Tangent& xi) noexcept {
    const std::complex<S> w = detail::expm1_over_z(xi[3], xi[2]);
    const std::complex<S> t = w * std::complex<S>(xi[0], xi[1]);
    return from_complex(std::polar(std::exp(xi[3]), xi[2]), Vec2(t.real(), t.imag()));
  }
  Tangent log() const noexcept {
    const S sigma = std::log(scale());
    const S theta = angle();
    const std::complex<S> rho = std::complex<S>(t_.x(), t_.y()) / detail::expm1_over_z(sigma, theta);
    return Tangent(rho.real(), rho.imag(), theta, sigma);
  }

  template <class T>
  Sim2<T> cast() const noexcept {
    return Sim2<T>::from_complex(std::complex<T>(T(a_.real()), T(a_.imag())), t_.template cast<T>());
  }

 private:
  std::complex<S> a_;
  Vec2 t_;
};

using SE2f = SE2<float>;
using SE2d = SE2<double>;
using Sim2f = Sim2<float>;
using Sim2d = Sim2<double>;

}  // namespace egoflow
