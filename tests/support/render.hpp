#pragma once
// Test helper: a procedural ground texture rendered under a known similarity (no dependencies).
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

#include "egoflow/core/geometry/se2.hpp"

namespace egoflow::testing {

/// Value noise with 4 octaves: rich texture at many scales, deterministic.
inline double texture(double x, double y) {
  auto hash = [](int i, int j) {
    std::uint32_t h = std::uint32_t(i) * 374761393u + std::uint32_t(j) * 668265263u;
    h = (h ^ (h >> 13)) * 1274126177u;
    return double((h ^ (h >> 16)) & 0xffff) / 65535.0;
  };
  auto smooth = [&](double u, double v) {
    const int i = int(std::floor(u)), j = int(std::floor(v));
    const double fu = u - i, fv = v - j;
    const double su = fu * fu * (3 - 2 * fu), sv = fv * fv * (3 - 2 * fv);
    const double a = hash(i, j), b = hash(i + 1, j), c = hash(i, j + 1), d = hash(i + 1, j + 1);
    return (a * (1 - su) + b * su) * (1 - sv) + (c * (1 - su) + d * su) * sv;
  };
  double v = 0, amp = 0.5, freq = 1.0 / 24.0;
  for (int o = 0; o < 4; ++o, amp *= 0.5, freq *= 2.1) v += amp * smooth(x * freq + 17.3 * o, y * freq - 5.1 * o);
  return v;
}

/// One grey frame showing the texture through world_T_frame: pixel p shows texture(T·p), with
/// 2×2 supersampling against aliasing.
inline std::vector<std::uint8_t> render_luma(int w, int h, const Sim2d& T) {
  std::vector<std::uint8_t> img(std::size_t(w) * std::size_t(h));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double v = 0;
      for (int s = 0; s < 4; ++s) {
        const Eigen::Vector2d p = T * Eigen::Vector2d(x + 0.25 + 0.5 * (s & 1) - 0.5, y + 0.25 + 0.5 * (s >> 1) - 0.5);
        v += texture(p.x(), p.y());
      }
      img[std::size_t(y) * std::size_t(w) + std::size_t(x)] = std::uint8_t(std::lround(16 + 219 * v / 4.0));
    }
  return img;
}

}  // namespace egoflow::testing
