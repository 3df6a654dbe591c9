// Generic Lie-group tests for SE2 and Sim2, after Sophus's LieGroupTests: one set of laws run on
// every group and scalar — exp/log, composition and its matrix, inverse, action, the one-parameter
// subgroups — and the derivatives a solver relies on checked against central finite differences:
// exp's differential at 0 (the hat map), the action's Jacobian in the tangent, the adjoint.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "egoflow/core/geometry/se2.hpp"

using namespace egoflow;

namespace {

// What a group's tangent means, written out here (independently of the header): the hat map into
// 3×3 matrices, and the analytic adjoint in Sophus's convention g·exp(ξ)·g⁻¹ = exp(Adj(g)·ξ).
template <class G>
struct Traits;

template <class S>
struct Traits<SE2<S>> {
  using G = SE2<S>;
  static typename G::Mat3 hat(const typename G::Tangent& x) {
    typename G::Mat3 m = G::Mat3::Zero();
    m << 0, -x[2], x[0], x[2], 0, x[1], 0, 0, 0;
    return m;
  }
  static Eigen::Matrix<S, 3, 3> adjoint(const G& g) {
    Eigen::Matrix<S, 3, 3> a = Eigen::Matrix<S, 3, 3>::Identity();
    a.template topLeftCorner<2, 2>() = g.rotation();
    a(0, 2) = g.translation().y();
    a(1, 2) = -g.translation().x();
    return a;
  }
  // d (exp(δ)·q) / dδ at δ = 0: the translation's identity, the rotation's (−q_y, q_x).
  static Eigen::Matrix<S, 2, 3> action_jacobian(const typename G::Vec2& q) {
    Eigen::Matrix<S, 2, 3> j;
    j << 1, 0, -q.y(), 0, 1, q.x();
    return j;
  }
  static std::vector<G> elements() {
    return {G(), G(S(0.4), {S(1), S(2)}), G(S(-2.8), {S(-3), S(0.5)}), G(S(1e-6), {S(0.01), S(-0.02)})};
  }
  static std::vector<typename G::Tangent> tangents() {
    using T = typename G::Tangent;
    return {T(0, 0, 0), T(S(0.7), S(-1.3), S(0.3)), T(S(0.1), S(0.2), S(-2.5)), T(S(1), S(0), S(1e-7))};
  }
};

template <class S>
struct Traits<Sim2<S>> {
  using G = Sim2<S>;
  static typename G::Mat3 hat(const typename G::Tangent& x) {
    typename G::Mat3 m = G::Mat3::Zero();
    m << x[3], -x[2], x[0], x[2], x[3], x[1], 0, 0, 0;
    return m;
  }
  static Eigen::Matrix<S, 4, 4> adjoint(const G& g) {
    Eigen::Matrix<S, 4, 4> a = Eigen::Matrix<S, 4, 4>::Identity();
    a.template topLeftCorner<2, 2>() = g.linear();
    a(0, 2) = g.translation().y();
    a(1, 2) = -g.translation().x();
    a(0, 3) = -g.translation().x();
    a(1, 3) = -g.translation().y();
    return a;
  }
  // ... and the scale's (q_x, q_y).
  static Eigen::Matrix<S, 2, 4> action_jacobian(const typename G::Vec2& q) {
    Eigen::Matrix<S, 2, 4> j;
    j << 1, 0, -q.y(), q.x(), 0, 1, q.x(), q.y();
    return j;
  }
  static std::vector<G> elements() {
    return {G(), G(S(1.2), S(0.3), {S(1), S(-1)}), G(S(0.8), S(-2.9), {S(2), S(3)}), G(S(1.000001), S(1e-6), {S(0.01), S(0)})};
  }
  static std::vector<typename G::Tangent> tangents() {
    using T = typename G::Tangent;
    return {T(0, 0, 0, 0), T(S(0.3), S(2), S(0.2), S(-0.4)), T(S(-1), S(0.5), S(-2.9), S(0.05)),
            T(S(0.2), S(0.1), S(1e-7), S(1e-8))};
  }
};

// Tolerances: a few ulps of the values involved (|x| ≤ ~5) for the laws; finite differences with
// step h have error ~ h² (truncation) + eps/h (rounding), least at h ~ eps^(1/3).
template <class S>
S law_tol() {
  return std::is_same<S, float>::value ? S(5e-5) : S(1e-12);
}
template <class S>
S fd_step() {
  return std::is_same<S, float>::value ? S(3e-3) : S(1e-5);
}
template <class S>
S fd_tol() {
  return std::is_same<S, float>::value ? S(2e-3) : S(1e-8);
}

template <class G>
void check_group_laws() {
  using S = typename G::Scalar;
  using Tr = Traits<G>;
  using V = typename G::Vec2;
  const V p(S(-4), S(6));
  for (const G& a : Tr::elements()) {
    CHECK((G::exp(a.log()).matrix() - a.matrix()).norm() < law_tol<S>() * 10);
    CHECK(((a * a.inverse()).matrix() - G::identity().matrix()).norm() < law_tol<S>() * 10);
    CHECK((a * p - (a.matrix() * Eigen::Matrix<S, 3, 1>(p.x(), p.y(), 1)).template head<2>()).norm() < law_tol<S>() * 10);
    for (const G& b : Tr::elements()) {
      CHECK(((a * b).matrix() - a.matrix() * b.matrix()).norm() < law_tol<S>() * 20);
      CHECK(((a * b).inverse().matrix() - (b.inverse() * a.inverse()).matrix()).norm() < law_tol<S>() * 20);
      CHECK(((a * b) * p - a * (b * p)).norm() < law_tol<S>() * 20);
      for (const G& c : Tr::elements()) CHECK((((a * b) * c).matrix() - (a * (b * c)).matrix()).norm() < law_tol<S>() * 50);
    }
  }
  for (const typename G::Tangent& x : Tr::tangents()) {
    CHECK((G::exp(x).log() - x).norm() < law_tol<S>() * 20);
    // One-parameter subgroups: exp(s·ξ)·exp(t·ξ) = exp((s + t)·ξ).
    CHECK(((G::exp(S(0.3) * x) * G::exp(S(0.5) * x)).matrix() - G::exp(S(0.8) * x).matrix()).norm() < law_tol<S>() * 20);
  }
}

template <class G>
void check_derivatives() {
  using S = typename G::Scalar;
  using Tr = Traits<G>;
  using T = typename G::Tangent;
  using V = typename G::Vec2;
  const S h = fd_step<S>();
  for (const T& x : Tr::tangents()) {
    // exp's differential at 0: d/dt exp(t·ξ) = hat(ξ).
    const typename G::Mat3 d = (G::exp(h * x).matrix() - G::exp(-h * x).matrix()) / (2 * h);
    CHECK((d - Tr::hat(x)).norm() < fd_tol<S>() * (1 + x.norm()));
  }
  const V p(S(1.5), S(-0.7));
  for (const G& g : Tr::elements()) {
    const V q = g * p;
    Eigen::Matrix<S, 2, G::dof> num;
    Eigen::Matrix<S, G::dof, G::dof> adj;
    for (int i = 0; i < G::dof; ++i) {
      T e = T::Zero();
      e[i] = h;
      // The action's Jacobian in the (left) tangent: d (exp(δ)·g·p) / dδ.
      num.col(i) = ((G::exp(e) * g) * p - (G::exp(-e) * g) * p) / (2 * h);
      // The adjoint's column: d log(g·exp(δ)·g⁻¹) / dδ.
      adj.col(i) = ((g * G::exp(e) * g.inverse()).log() - (g * G::exp(-e) * g.inverse()).log()) / (2 * h);
    }
    CHECK((num - Tr::action_jacobian(q)).norm() < fd_tol<S>() * (1 + q.norm()));
    CHECK((adj - Tr::adjoint(g)).norm() < fd_tol<S>() * (1 + g.translation().norm()) * 4);
  }
}

}  // namespace

TEMPLATE_TEST_CASE("Lie group laws: exp/log, composition, inverse, action, one-parameter subgroups", "[geometry][lie]",
                   SE2<float>, SE2<double>, Sim2<float>, Sim2<double>) {
  check_group_laws<TestType>();
}

TEMPLATE_TEST_CASE("Lie group derivatives against finite differences: exp at 0, the action, the adjoint", "[geometry][lie]",
                   SE2<float>, SE2<double>, Sim2<float>, Sim2<double>) {
  check_derivatives<TestType>();
}
