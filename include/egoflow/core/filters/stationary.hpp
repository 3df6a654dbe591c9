#pragma once
// Stationary detection: the field, the gyro and the range all agree the vehicle does not move.
// Then the velocity is held at zero (with the fit's covariance), the vision yaw is not fused, and
// the gyro's z bias is learnt from the gyro alone (filters/yaw_bias_filter.hpp). Not in the paper:
// on a real Pi encoder a still scene's one-step vector errors would otherwise read as motion.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>

#include "egoflow/core/sensors/buffers.hpp"

namespace egoflow {

/// Still: the field's translation and rotation are zero within chi2 of their (clustered) covariance
/// for min_frames frames in a row, the gyro's rates are flat and its mean is the bias within its
/// noise, and the height does not change.
struct StationaryOptions {
  bool enabled = true;
  double chi2 = 16.27;  ///< on (t_x, t_y, θ): χ²(3) at 99.9 %
  double max_vz_mps = 0.03;
  int min_frames = 3;  ///< consecutive still frames before it counts
};

class StationaryDetector {
 public:
  explicit StationaryDetector(const StationaryOptions& opt = {}) noexcept : opt_(opt) {}
  bool enabled() const noexcept { return opt_.enabled; }

  /// The gyro part over (t0, t1]: every axis flat (no sample further from the mean than the white
  /// noise gyro_var explains) and its mean the bias within the mean's noise and the bias's σ
  /// (bias_var per axis). Gives the mean rate and the sample count.
  static bool gyro_still(const GyroBuffer& gyro, double t0, double t1, const Eigen::Vector3d& bias,
                         const Eigen::Vector3d& bias_var, double gyro_var, Eigen::Vector3d& mean, std::size_t& n) noexcept {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    n = 0;
    for (std::size_t i = 0; i < gyro.size(); ++i)
      if (gyro[i].t_s > t0 && gyro[i].t_s <= t1) sum += gyro[i].rate_rps, ++n;
    if (n < 2) return false;
    mean = sum / double(n);
    const double sd = std::sqrt(std::max(gyro_var, 1e-10));
    for (int a = 0; a < 3; ++a)
      if (std::abs(mean[a] - bias[a]) > 3 * std::sqrt(gyro_var / double(n) + std::max(0.0, bias_var[a])) + 0.002) return false;
    for (std::size_t i = 0; i < gyro.size(); ++i)
      if (gyro[i].t_s > t0 && gyro[i].t_s <= t1 && ((gyro[i].rate_rps - mean).cwiseAbs().maxCoeff() > 5 * sd + 0.002))
        return false;
    return true;
  }

  /// The range part: the height does not change (or is fixed).
  bool height_still(double vz_mps, bool fixed_height) const noexcept {
    return fixed_height || std::abs(vz_mps) < opt_.max_vz_mps;
  }

  /// A frame whose gyro or range moved: the run of still frames starts again.
  void interrupt() noexcept { still_frames_ = 0; }

  /// The field part: x = (t_x, t_y, raw rotation) zero within its covariance (the fit's plus the
  /// gyro's increment variance on the rotation) for min_frames frames in a row.
  bool field_still(const Eigen::Vector3d& x, const Eigen::Matrix3d& cov, double gyro_increment_var) noexcept {
    if (!opt_.enabled) return false;
    Eigen::Matrix3d C = cov;
    C(2, 2) += gyro_increment_var;
    still_frames_ = mahalanobis2(x, C) < opt_.chi2 ? still_frames_ + 1 : 0;
    return still_frames_ >= std::max(1, opt_.min_frames);
  }

  int still_frames() const noexcept { return still_frames_; }

  static double mahalanobis2(const Eigen::Vector3d& d, const Eigen::Matrix3d& C) noexcept {
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(C);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return HUGE_VAL;
    return d.dot(ldlt.solve(d));
  }

 private:
  StationaryOptions opt_;
  int still_frames_ = 0;
};

}  // namespace egoflow
