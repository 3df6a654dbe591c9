#pragma once
// Synthetic motion-vector fields with known truth, shared by tests and benchmarks.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "egoflow/core/field/motion_field.hpp"
#include "egoflow/core/geometry/se2.hpp"

namespace egoflow::testing {

/// Stable seed from a test name (FNV-1a), so each test has its own reproducible stream.
inline std::uint64_t seed_from(const std::string& name) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : name) h = (h ^ c) * 1099511628211ull;
  return h;
}

struct FieldSpec {
  int width_px = 480;
  int height_px = 480;
  int block_px = 16;
  double noise_px = 0.0;  ///< σ of Gaussian noise per coordinate
  double outlier_ratio = 0.0;
  double outlier_range_px = 64.0;
  double quantum_px = 0.0;  ///< round displacements to multiples of this (2 = Pi encoder); 0 = off
  double clamp_px = 0.0;    ///< clamp displacements to ±clamp (0 = off)
};

/// A grid field whose inliers satisfy previous = truth(current) (Sim(2) truth covers SE(2)).
template <class S>
std::vector<MotionVector<S>> make_field(const Sim2<double>& prev_T_curr, const FieldSpec& spec, std::uint64_t seed,
                                        std::vector<std::uint8_t>* is_inlier = nullptr) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> unif(-1.0, 1.0);
  const int cols = (spec.width_px + spec.block_px - 1) / spec.block_px;
  const int rows = (spec.height_px + spec.block_px - 1) / spec.block_px;
  const std::size_t n = static_cast<std::size_t>(cols * rows);
  // Exactly round(ratio·n) outliers at random positions.
  std::vector<std::uint8_t> inl(n, 1);
  const std::size_t n_out = static_cast<std::size_t>(std::llround(spec.outlier_ratio * double(n)));
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  for (std::size_t i = 0; i < n_out; ++i) inl[order[i]] = 0;

  std::vector<MotionVector<S>> field(n);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const std::size_t i = static_cast<std::size_t>(r * cols + c);
      const double half = spec.block_px / 2.0 - 0.5;
      const Eigen::Vector2d centre(c * spec.block_px + half, r * spec.block_px + half);
      Eigen::Vector2d d;
      if (inl[i]) {
        d = prev_T_curr * centre - centre + spec.noise_px * Eigen::Vector2d(noise(rng), noise(rng));
      } else {
        d = spec.outlier_range_px * Eigen::Vector2d(unif(rng), unif(rng));
      }
      if (spec.quantum_px > 0) d = (d / spec.quantum_px).array().round().matrix() * spec.quantum_px;
      if (spec.clamp_px > 0) d = d.cwiseMax(-spec.clamp_px).cwiseMin(spec.clamp_px);
      field[i].centre_px = centre.cast<S>();
      field[i].displacement_px = d.cast<S>();
      field[i].width_px = field[i].height_px = static_cast<std::uint16_t>(spec.block_px);
    }
  }
  if (is_inlier) *is_inlier = inl;
  return field;
}

}  // namespace egoflow::testing
