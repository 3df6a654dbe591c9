#include <catch2/catch.hpp>
#include <cmath>

#include "egoflow/core/geometry/se2.hpp"

using namespace egoflow;

namespace {
template <class S>
S tol() {
  return std::is_same<S, float>::value ? S(2e-5) : S(1e-12);
}
}  // namespace

TEMPLATE_TEST_CASE("SE2 exp/log round trip, compose, inverse, act", "[geometry]", float, double) {
  using S = TestType;
  using G = SE2<S>;
  using V = typename G::Vec2;
  for (const S theta : {S(0), S(1e-9), S(1e-4), S(0.3), S(-2.5), S(3.1)}) {
    const typename G::Tangent xi(S(0.7), S(-1.3), theta);
    const G g = G::exp(xi);
    const typename G::Tangent back = g.log();
    CHECK((back - xi).norm() < tol<S>() * 10);
    // exp of a pure rotation keeps the origin fixed; exp of (ρ, 0) is a translation by ρ.
    CHECK((G::exp(typename G::Tangent(xi[0], xi[1], S(0))).translation() - V(xi[0], xi[1])).norm() < tol<S>());
  }
  const G a(S(0.4), V(S(1), S(2)));
  const G b(S(-1.1), V(S(-3), S(0.5)));
  const V p(S(5), S(-7));
  CHECK(((a * b) * p - a * (b * p)).norm() < tol<S>() * 10);
  CHECK(((a * a.inverse()) * p - p).norm() < tol<S>() * 10);
  CHECK((a.matrix() * b.matrix() - (a * b).matrix()).norm() < tol<S>() * 10);
  CHECK(std::abs((a * b).angle() - S(0.4 - 1.1)) < tol<S>());
  // Acting: rotation then translation.
  const V q = a * p;
  CHECK(std::abs(q.x() - (std::cos(S(0.4)) * 5 + std::sin(S(0.4)) * 7 + 1)) < tol<S>() * 10);
}

TEMPLATE_TEST_CASE("Sim2 exp/log round trip and group laws", "[geometry]", float, double) {
  using S = TestType;
  using G = Sim2<S>;
  using V = typename G::Vec2;
  for (const S sigma : {S(0), S(1e-8), S(0.05), S(-0.4)}) {
    for (const S theta : {S(0), S(1e-7), S(0.2), S(-2.9)}) {
      const typename G::Tangent xi(S(0.3), S(2.0), theta, sigma);
      const G g = G::exp(xi);
      CHECK(std::abs(g.scale() - std::exp(sigma)) < tol<S>() * 10);
      CHECK((g.log() - xi).norm() < tol<S>() * 50);
    }
  }
  const G a(S(1.2), S(0.3), V(S(1), S(-1)));
  const G b(S(0.8), S(-0.7), V(S(2), S(3)));
  const V p(S(-4), S(6));
  CHECK(((a * b) * p - a * (b * p)).norm() < tol<S>() * 20);
  CHECK(((a.inverse() * a) * p - p).norm() < tol<S>() * 20);
  CHECK(std::abs((a * b).scale() - S(1.2 * 0.8)) < tol<S>() * 10);
  // The rigid part drops the scale only.
  CHECK(std::abs(a.se2().angle() - S(0.3)) < tol<S>());
  // SE2 embedded in Sim2 acts identically.
  const SE2<S> r(S(0.9), V(S(4), S(5)));
  CHECK((Sim2<S>(r) * p - r * p).norm() < tol<S>() * 10);
}

TEST_CASE("SE2 cast keeps the transform", "[geometry]") {
  const SE2d g(0.25, Eigen::Vector2d(3, 4));
  const SE2f f = g.cast<float>();
  CHECK(std::abs(f.angle() - 0.25f) < 1e-6f);
  CHECK((f.translation() - Eigen::Vector2f(3, 4)).norm() < 1e-6f);
}
