#pragma once
// Does a flight's sub-pixel field support the ground-tilt model (solvers/tilted_ground.hpp)? One
// frame rarely says: the tilt is a residual attitude error or slope of ~0.1–1°, and its evidence
// per frame is a likelihood-ratio of a few units at most (on the reference flights' decoded H.264
// partitions: median 0.01–1.6, mean 0.1–4.4, for the one fitted component across the
// translation). But a real tilt stays while the noise does not: the frames' tilt estimates,
// each with its variance from the fit's residuals, are combined by their information over the
// last forget_s seconds (the attitude error wanders on that scale),
//     I = Σ λᵗ·nₜnₜᵀ/vₜ,  b = Σ λᵗ·nₜ·γₜ/vₜ,  ĝ = I⁻¹b,
// with nₜ the direction the frame fits (across its translation), γₜ its estimate, vₜ its variance
// and λ = exp(−Δt/forget_s) per frame. ĝ's covariance is I⁻¹JI⁻¹ with J = Σ λ²ᵗ·nₜnₜᵀ/vₜ (the
// weights enter squared), so its Wald statistic χ² = ĝᵀIJ⁻¹Iĝ = bᵀJ⁻¹b is χ²(2) without a tilt,
// whatever the window (bᵀI⁻¹b would be about half of it). The tilt model is kept while χ²
// exceeds its 95 % point; where it does not (a hover, a still or featureless field), the plain
// least-squares fit is used (PlainFitGuardOptions). A test per frame instead dropped the tilt on
// most frames of a flight that needs it (aero_flight's h264 final position 0.14 → 0.39 %).
#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace egoflow {

struct TiltEvidenceOptions {
  bool enabled = true;
  double forget_s = 3.0;    ///< time constant of the evidence
  double chi2_keep = 5.99;  ///< χ²(2) 95 %: above it the tilt model is kept
};

class TiltEvidence {
 public:
  TiltEvidence() = default;
  explicit TiltEvidence(const TiltEvidenceOptions& opt) noexcept : opt_(opt) {}

  /// One frame's tilt estimate: the fitted tilt g (rad, level frame), the unit direction the fit
  /// was restricted to (zero: both components) and the covariance of the fitted part (the
  /// direction's variance in (0, 0) if restricted). dt_s: time since the last observation.
  /// Returns whether the evidence so far, this frame included, supports the tilt model.
  bool observe(const Eigen::Vector2d& tilt_rad, const Eigen::Vector2d& direction, const Eigen::Matrix2d& cov,
               double dt_s) noexcept {
    if (!opt_.enabled) return true;
    const double lambda = dt_s > 0 ? std::exp(-dt_s / std::max(1e-3, opt_.forget_s)) : 1.0;
    info_ *= lambda;
    info2_ *= lambda * lambda;
    score_ *= lambda;
    Eigen::Matrix2d frame_info = Eigen::Matrix2d::Zero();  // this frame's information about g
    if (!direction.isZero()) {
      const double v = cov(0, 0);
      if (v > 0 && std::isfinite(v)) frame_info = direction * direction.transpose() / v;
    } else {
      bool invertible = false;
      cov.computeInverseWithCheck(frame_info, invertible);
      if (!invertible || !frame_info.allFinite()) frame_info.setZero();
    }
    info_ += frame_info;
    info2_ += frame_info;
    score_ += frame_info * tilt_rad;
    chi2_ = statistic();
    return chi2_ > opt_.chi2_keep;
  }
  /// The last χ² (0 before any observation).
  double chi2() const noexcept { return chi2_; }
  /// The tilt the evidence points to, ĝ = I⁻¹b (zero while I is singular).
  Eigen::Vector2d tilt_rad() const noexcept {
    Eigen::Matrix2d inv;
    bool ok = false;
    info_.computeInverseWithCheck(inv, ok);
    return ok ? Eigen::Vector2d(inv * score_) : Eigen::Vector2d::Zero();
  }

 private:
  // bᵀJ⁻¹b; a flight in one direction informs one component only: J is then made definite by
  // a ridge of 1e-9 of its trace (the unobserved component adds nothing to χ²).
  double statistic() const noexcept {
    const double tr = info2_.trace();
    if (!(tr > 0)) return 0;
    const Eigen::Matrix2d I = info2_ + Eigen::Matrix2d::Identity() * (1e-9 * tr);
    Eigen::Matrix2d inv;
    bool ok = false;
    I.computeInverseWithCheck(inv, ok);
    return ok ? double(score_.dot(inv * score_)) : 0.0;
  }

  TiltEvidenceOptions opt_;
  Eigen::Matrix2d info_ = Eigen::Matrix2d::Zero();   // I
  Eigen::Matrix2d info2_ = Eigen::Matrix2d::Zero();  // J
  Eigen::Vector2d score_ = Eigen::Vector2d::Zero();
  double chi2_ = 0;
};

}  // namespace egoflow
