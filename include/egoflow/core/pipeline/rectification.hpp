#pragma once
// Rectification (step 3 of pipeline/ego_motion.hpp): both ends of every usable vector undistorted
// to normalised rays, the previous ray rotated into the current camera (prev_R_curᵀ), and both
// rotated into a level virtual camera (the heading frame). Over flat ground the field is then
//     m_prev = (h₁/h₀)·R(ε)·m_cur + d_xy/h₀                       (m: normalised level coords)
// with d the camera displacement in the current heading frame and ε the yaw the gyro missed. This
// replaces the paper's Eq. 3–4 (the flow of a small rotation subtracted per vector) by the exact
// rotation of each ray, and its levelling by the attitude.
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "egoflow/core/field/usable_vectors.hpp"
#include "egoflow/core/geometry/camera.hpp"
#include "egoflow/core/robust/clustered_covariance.hpp"
#include "egoflow/core/solvers/procrustes.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow {

/// The rectified correspondences of one field, in focal-scaled level coordinates: src = s·m_cur
/// (s the range ratio the caller pre-scales with), dst = m_prev. Buffers sized once.
template <class S>
class RectifiedField {
 public:
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  using Vec3 = Eigen::Matrix<S, 3, 1>;

  RectifiedField() = default;
  RectifiedField(const CameraModel<S>& camera, std::size_t capacity, const TileGrid& tiles, bool with_jacobians)
      : src_x(capacity),
        src_y(capacity),
        dst_x(capacity),
        dst_y(capacity),
        weight(capacity),
        field_index(capacity),
        tile(capacity),
        jacobian(with_jacobians ? 4 * capacity : 0),
        cam_(camera),
        tiles_(tiles) {}
  std::size_t capacity() const noexcept { return src_x.size(); }
  std::size_t size() const noexcept { return n_; }
  /// level_R_cam: the current camera → its level frame; prev_R_cur: the gyro's rotation over the
  /// interval. with_jacobian (rounded vectors, needs the buffers): also d dst / d raw pixel.
  template <class Field>
  Status rectify(const Field& field, const Eigen::Matrix3d& level_R_cam, const Eigen::Matrix3d& prev_R_cur, S scale_pre,
                 bool with_jacobian) noexcept {
    n_ = 0;
    if (field.size() > capacity()) return Status::workspace_too_small;
    if (with_jacobian && jacobian.size() < 4 * field.size()) return Status::workspace_too_small;
    const Eigen::Matrix<S, 3, 3> Lc = level_R_cam.cast<S>();
    const Eigen::Matrix<S, 3, 3> Lp = (level_R_cam * prev_R_cur.transpose()).cast<S>();
    const S f = cam_.focal();
    const S inv_fx = S(1) / cam_.fx, inv_fy = S(1) / cam_.fy;
    const bool distorted = cam_.has_distortion();
    // Reciprocals instead of divisions: without distortion a vector costs one division (this walk
    // was a sixth of the replay's time with six).
    return for_each_usable_vector<S>(field, [&](std::size_t i, const Vec2& c, const Vec2& p, S w) {
      const Vec2 nc = distorted ? cam_.undistort(c) : Vec2((c.x() - cam_.cx) * inv_fx, (c.y() - cam_.cy) * inv_fy);
      const Vec2 np = distorted ? cam_.undistort(p) : Vec2((p.x() - cam_.cx) * inv_fx, (p.y() - cam_.cy) * inv_fy);
      const Vec3 lc = Lc * Vec3(nc.x(), nc.y(), S(1));
      const Vec3 lp = Lp * Vec3(np.x(), np.y(), S(1));
      if (!(lc.z() > S(0.05)) || !(lp.z() > S(0.05))) return;  // ray at the horizon: not ground
      const std::size_t k = n_;
      const S inv_zz = S(1) / (lc.z() * lp.z());
      const S kc = f * scale_pre * lp.z() * inv_zz, kp = f * lc.z() * inv_zz;  // f·s/l_c,z and f/l_p,z
      src_x[k] = lc.x() * kc;
      src_y[k] = lc.y() * kc;
      dst_x[k] = lp.x() * kp;
      dst_y[k] = lp.y() * kp;
      if (with_jacobian) {
        // d dst / d (raw pixel) at the rounded position: the projection of the rectifying rotation,
        // kp·[I | −l_xy/l_z]·Lp[:, 0:2], after the undistortion (the inverse of the distortion's
        // Jacobian, pixels → normalised). Written out: it runs for every vector.
        const S ux = lp.x() * lc.z() * inv_zz, uy = lp.y() * lc.z() * inv_zz;  // l_xy/l_z
        S a00 = kp * (Lp(0, 0) - ux * Lp(2, 0)), a01 = kp * (Lp(0, 1) - ux * Lp(2, 1));
        S a10 = kp * (Lp(1, 0) - uy * Lp(2, 0)), a11 = kp * (Lp(1, 1) - uy * Lp(2, 1));
        if (distorted) {
          const Eigen::Matrix<S, 2, 2> Jd = cam_.distort_jacobian(np).inverse();
          const S b00 = a00 * Jd(0, 0) + a01 * Jd(1, 0), b01 = a00 * Jd(0, 1) + a01 * Jd(1, 1);
          const S b10 = a10 * Jd(0, 0) + a11 * Jd(1, 0), b11 = a10 * Jd(0, 1) + a11 * Jd(1, 1);
          a00 = b00, a01 = b01, a10 = b10, a11 = b11;
        }
        S* j = &jacobian[4 * k];
        j[0] = a00 * inv_fx, j[1] = a01 * inv_fy, j[2] = a10 * inv_fx, j[3] = a11 * inv_fy;
      }
      weight[k] = w;
      field_index[k] = static_cast<std::uint32_t>(i);
      tile[k] = tiles_.tile_of(double(c.x()), double(c.y()));
      ++n_;
    });
  }
  Correspondences<S> correspondences() const noexcept {
    return {src_x.data(), src_y.data(), dst_x.data(), dst_y.data(), weight.data(), n_};
  }
  /// Datum k's raw-pixel → level Jacobian (rectify(…, with_jacobian = true)), row-major 2×2.
  const S* jacobian_of(std::size_t k) const noexcept { return &jacobian[4 * k]; }

  std::vector<S> src_x, src_y, dst_x, dst_y, weight;
  std::vector<std::uint32_t> field_index;  ///< datum → field entry
  std::vector<std::uint16_t> tile;         ///< datum → image tile of its block centre (TileGrid)
  std::vector<S> jacobian;                 ///< per datum: d dst / d raw px (row-major 2×2)

 private:
  CameraModel<S> cam_;
  TileGrid tiles_;
  std::size_t n_ = 0;
};

}  // namespace egoflow
