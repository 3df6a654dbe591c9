#pragma once
// Pinhole camera with OpenCV's 5-coefficient distortion (k1 k2 p1 p2 k3), point-wise. Macroblock
// positions are undistorted one by one; the image itself is never remapped.
#include <Eigen/Core>
#include <cmath>

namespace egoflow {

template <class S>
struct CameraModel {
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  int width_px = 0;
  int height_px = 0;
  S fx = S(1), fy = S(1), cx = S(0), cy = S(0);
  S k1 = S(0), k2 = S(0), p1 = S(0), p2 = S(0), k3 = S(0);
  double fps = 0.0;  ///< nominal frame rate (0 = unknown)

  bool has_distortion() const noexcept { return k1 != S(0) || k2 != S(0) || p1 != S(0) || p2 != S(0) || k3 != S(0); }
  bool valid() const noexcept {
    return width_px > 0 && height_px > 0 && std::isfinite(fx) && std::isfinite(fy) && fx > S(0) && fy > S(0) &&
           std::isfinite(cx) && std::isfinite(cy);
  }

  /// Distortion of a normalised point (OpenCV's model).
  Vec2 distort(const Vec2& n) const noexcept {
    const S x = n.x(), y = n.y(), r2 = x * x + y * y;
    const S radial = S(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    return {x * radial + S(2) * p1 * x * y + p2 * (r2 + S(2) * x * x), y * radial + p1 * (r2 + S(2) * y * y) + S(2) * p2 * x * y};
  }
  /// Jacobian of distort() at n.
  Eigen::Matrix<S, 2, 2> distort_jacobian(const Vec2& n) const noexcept {
    const S x = n.x(), y = n.y(), r2 = x * x + y * y;
    const S radial = S(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    const S dradial = k1 + r2 * (S(2) * k2 + S(3) * r2 * k3);  // d radial / d r²
    Eigen::Matrix<S, 2, 2> J;
    J << radial + S(2) * x * x * dradial + S(2) * p1 * y + S(6) * p2 * x, S(2) * x * y * dradial + S(2) * p1 * x + S(2) * p2 * y,
        S(2) * x * y * dradial + S(2) * p1 * x + S(2) * p2 * y, radial + S(2) * y * y * dradial + S(6) * p1 * y + S(2) * p2 * x;
    return J;
  }
  Vec2 project(const Vec2& n) const noexcept {
    const Vec2 d = distort(n);
    return {fx * d.x() + cx, fy * d.y() + cy};
  }
  /// Pixel → normalised undistorted coordinates. Fixed-point iteration as in OpenCV's
  /// cvUndistortPoints (x ← (x_d − tangential(x)) / radial(x)); exact and free without distortion.
  Vec2 undistort(const Vec2& px, int iterations = 8) const noexcept {
    const Vec2 d((px.x() - cx) / fx, (px.y() - cy) / fy);
    if (!has_distortion()) return d;
    Vec2 n = d;
    for (int i = 0; i < iterations; ++i) {
      const S x = n.x(), y = n.y(), r2 = x * x + y * y;
      const S radial = S(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
      const S dx = S(2) * p1 * x * y + p2 * (r2 + S(2) * x * x);
      const S dy = p1 * (r2 + S(2) * y * y) + S(2) * p2 * x * y;
      n = Vec2((d.x() - dx) / radial, (d.y() - dy) / radial);
    }
    return n;
  }
  S focal() const noexcept { return (fx + fy) / S(2); }

  template <class T>
  CameraModel<T> cast() const noexcept {
    CameraModel<T> c;
    c.width_px = width_px, c.height_px = height_px;
    c.fx = T(fx), c.fy = T(fy), c.cx = T(cx), c.cy = T(cy);
    c.k1 = T(k1), c.k2 = T(k2), c.p1 = T(p1), c.p2 = T(p2), c.k3 = T(k3);
    c.fps = fps;
    return c;
  }
};

}  // namespace egoflow
