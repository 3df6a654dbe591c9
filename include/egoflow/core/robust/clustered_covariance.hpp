#pragma once
// Covariance of a ground-motion fit's (t_x, t_y, θ) from its residuals, clustered by image tile:
// A⁻¹·B·A⁻¹ with A = Σ w·JᵀJ and B = Σ_tiles g·gᵀ, g = Σ_tile w·Jᵀr (the cluster-robust sandwich;
// Liang & Zeger 1986), times C/(C − 1) for C tiles. Encoder errors are correlated within a
// neighbourhood (the search of one block starts from its neighbours'), which a covariance from
// independent residuals does not see: on 2-px Pi vectors it said 2e-4 rad per frame where the yaw's
// scatter was 1e-3. Rounded values add what their residuals cannot show: a smooth field rounds
// alike, so all residuals can be zero while the motion is anywhere inside the step. That error,
// sd² = q²/12 + σ̂² per raw component, is counted as one shared error per tile and axis
// (B += v·vᵀ, v = Σ_tile w·Jᵀ·J_px·sd, J_px the block's raw-pixel → level Jacobian).
// The paper has no variance for its fit; the yaw-bias filter and the stationary test need one.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace egoflow {

/// The image's tiles (square, tile_px) over a width × height image; the last row and column may be
/// partial, points outside are clamped to the border tiles.
struct TileGrid {
  TileGrid() = default;
  TileGrid(double size_px, int width_px, int height_px) noexcept
      : tile_px(std::max(8.0, size_px)),
        inv_tile_px(1.0 / this->tile_px),
        tiles_x(std::max(1, int(std::ceil(std::max(1, width_px) / this->tile_px)))),
        tiles_y(std::max(1, int(std::ceil(std::max(1, height_px) / this->tile_px)))) {}
  std::size_t count() const noexcept { return std::size_t(tiles_x) * std::size_t(tiles_y); }
  std::uint16_t tile_of(double x_px, double y_px) const noexcept {
    return static_cast<std::uint16_t>(std::clamp(int(y_px * inv_tile_px), 0, tiles_y - 1) * tiles_x +
                                      std::clamp(int(x_px * inv_tile_px), 0, tiles_x - 1));
  }
  double tile_px = 64, inv_tile_px = 1.0 / 64;
  int tiles_x = 1, tiles_y = 1;
};

/// One inlier as the covariance sees it: its source point (level frame), weight, residual (value
/// as it came − prediction), tile, and for rounded values the raw-pixel → level Jacobian
/// (row-major; raw x error → (j[0], j[2]), raw y error → (j[1], j[3])).
struct ClusterDatum {
  double sx = 0, sy = 0, w = 0, rx = 0, ry = 0;
  std::size_t tile = 0;
  double j[4] = {0, 0, 0, 0};
};

/// Allocates its per-tile sums once.
class ClusteredCovariance {
 public:
  ClusteredCovariance() = default;
  explicit ClusteredCovariance(const TileGrid& grid) : grid_(grid), sums_(4 * grid.count()), round_(6 * grid.count()) {}
  const TileGrid& grid() const noexcept { return grid_; }

  /// The covariance of the motion (θ, ln s) from count inliers, datum(k) → ClusterDatum for
  /// k < count. rounded: the values are rounded with rounding_sd per raw component (see above).
  /// Zero when fewer than 4 tiles hold inliers or the fit is not determined.
  template <class Datum>
  Eigen::Matrix3d operator()(std::size_t count, double theta, double log_scale, bool rounded, double rounding_sd,
                             Datum&& datum) noexcept {
    const double s = std::exp(log_scale), c = std::cos(theta), sn = std::sin(theta);
    std::fill(sums_.begin(), sums_.end(), 0.0);
    std::fill(round_.begin(), round_.end(), 0.0);
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    for (std::size_t k = 0; k < count; ++k) {
      const ClusterDatum d = datum(k);
      const double sx = d.sx, sy = d.sy, w = d.w, rx = d.rx, ry = d.ry;
      const double jx = -s * (sn * sx + c * sy), jy = s * (c * sx - sn * sy);  // ∂(prediction)/∂θ
      A(0, 0) += w, A(1, 1) += w, A(0, 2) += w * jx, A(1, 2) += w * jy, A(2, 2) += w * (jx * jx + jy * jy);
      double* g = &sums_[4 * d.tile];
      g[0] += w * rx, g[1] += w * ry, g[2] += w * (jx * rx + jy * ry), g[3] += 1;
      if (rounded) {
        // The rounding error in raw pixels, through the block's Jacobian into the level frame.
        double* v = &round_[6 * d.tile];
        const double ex_x = d.j[0] * rounding_sd, ex_y = d.j[2] * rounding_sd;  // raw x error → level (x, y)
        const double ey_x = d.j[1] * rounding_sd, ey_y = d.j[3] * rounding_sd;  // raw y error
        v[0] += w * ex_x, v[1] += w * ex_y, v[2] += w * (jx * ex_x + jy * ex_y);
        v[3] += w * ey_x, v[4] += w * ey_y, v[5] += w * (jx * ey_x + jy * ey_y);
      }
    }
    A(2, 0) = A(0, 2), A(2, 1) = A(1, 2);
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
    std::size_t clusters = 0;
    for (std::size_t t = 0; t + 3 < sums_.size(); t += 4) {
      if (sums_[t + 3] == 0) continue;
      const Eigen::Vector3d g(sums_[t], sums_[t + 1], sums_[t + 2]);
      B += g * g.transpose();
      if (rounded) {
        const double* v = &round_[6 * (t / 4)];
        const Eigen::Vector3d vx(v[0], v[1], v[2]), vy(v[3], v[4], v[5]);
        B += vx * vx.transpose() + vy * vy.transpose();
      }
      ++clusters;
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(A);
    if (clusters < 4 || ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return Eigen::Matrix3d::Zero();
    const Eigen::Matrix3d Ai = ldlt.solve(Eigen::Matrix3d::Identity());
    return Ai * B * Ai * (double(clusters) / double(clusters - 1));
  }

 private:
  TileGrid grid_;
  std::vector<double> sums_;   // per tile: Σ w·Jᵀr (t_x, t_y, θ) and a count
  std::vector<double> round_;  // per tile: Σ w·Jᵀ·J_px·sd for a shared raw x and raw y rounding error
};

}  // namespace egoflow
