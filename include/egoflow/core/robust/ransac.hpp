#pragma once
// One RANSAC loop for every estimator policy: MSAC scoring (Torr & Zisserman 2000), adaptive
// termination (Hartley & Zisserman, 2nd ed., Eq. 4.18: N = log(1 − p) / log(1 − εᵐ)), local
// optimisation by iterated least squares on the inliers (Lebeda, Matas & Chum, BMVC 2012, "LO+"
// without the inner sampling), a final least-squares refit and a covariance from the inlier
// residuals. RansacOptions::paper() is the configuration of Écorchard et al. 2017 (plain RANSAC,
// 210 fixed iterations of 2-point samples) for comparison.
//
// The policy contract (checked below at compile time):
//   using Scalar, Model;  static constexpr std::size_t sample_size;  static constexpr int dof;
//   std::size_t num_data() const;            Scalar weight(std::size_t) const;
//   bool minimal_solve(const std::uint32_t* sample, Model&) const;   // false: degenerate sample
//   Scalar squared_error(const Model&, std::size_t) const;
// Optional hooks, detected at compile time and used when present (a policy with none still runs:
// see tests/test_ransac.cpp's minimal estimator):
//   bool least_squares(const std::uint32_t* idx, std::size_t n, Model&) const;
//       non-minimal fit on an index list: enables local optimisation and the final refit.
//   bool refit_inliers(const Model& m, Scalar tau2, Model& out, std::size_t& count, double& cost) const;
//       one fused pass: least squares on m's inliers into `out`, and m's inlier count and MSAC
//       cost; replaces flags + index list + least_squares + a scoring pass.
//   double cost(const Model&, Scalar tau2, double bail) const;     // MSAC cost, +inf once > bail
//   std::size_t count_inliers(const Model&, Scalar tau2) const;
//   std::size_t inlier_flags(const Model&, Scalar tau2, std::uint8_t* mask) const;
//       the batch scoring trio (vectorised), taken only all three together, instead of a loop
//       over squared_error().
//   void residual_jacobian(const Model&, std::size_t, Vec2& r, Eigen::Matrix<Scalar,2,dof>& J) const;
//       per-datum residual and its Jacobian in the model's tangent order: gives the covariance.
//   void inlier_information(const Model&, Scalar tau2, Eigen::Matrix<double,dof,dof>& H,
//                           double& weighted_sq_residuals, double& weight_sum, std::size_t& count) const;
//       H = Σ wᵢJᵢᵀJᵢ over the inliers in closed form (from moments), instead of residual_jacobian;
//       Σ wᵢ apart (it is an entry of H only where a parameter's Jacobian is the unit vector).
// With neither residual_jacobian nor inlier_information the covariance is unknown: the result's
// covariance is NaN (never a zero that would read as "exact").
//
// No allocation: everything lives in a RansacWorkspace sized once for the largest field.
#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include "egoflow/core/robust/random.hpp"
#include "egoflow/core/span.hpp"
#include "egoflow/core/status.hpp"

namespace egoflow {

enum class Scoring : std::uint8_t {
  msac,          ///< truncated quadratic cost Σ min(e², τ²)
  inlier_count,  ///< plain RANSAC: number of residuals below τ
};

struct RansacOptions {
  double max_error_px = 2.0;  ///< inlier threshold τ on the residual norm
  double confidence = 0.999;  ///< p in the termination formula
  std::size_t min_iterations = 10;
  std::size_t max_iterations = 2000;
  bool adaptive = true;  ///< stop once N(ε) samples were drawn
  Scoring scoring = Scoring::msac;
  /// Refits on the inliers when a new best model is found (0 disables LO); the final least squares
  /// then iterates (up to 3 more refits) unless the best is already converged.
  std::size_t local_optimization_steps = 4;
  /// Stop scoring a sample's model once its partial MSAC cost exceeds the best model's whole cost:
  /// it can no longer win. Exact — the same samples, models and result, less work on bad samples.
  /// (Plain RANSAC counts inliers and cannot bail this way.)
  bool early_bailout = true;
  /// LO runs on a new best only if its cost is below this fraction of the last LO'd model's
  /// (Chum et al. 2003 run LO on every new best; nearly all of those are raw samples a hair better).
  double lo_gain = 0.95;
  bool final_least_squares = true;
  std::size_t min_inliers = 6;
  double min_inlier_ratio = 0.02;
  std::uint64_t seed = 0x65676f666c6f77ull;  // "egoflow"

  /// The paper's estimator: plain RANSAC, exactly 210 two-point samples, least squares on the inliers.
  static RansacOptions paper() noexcept {
    RansacOptions o;
    o.adaptive = false;
    o.min_iterations = o.max_iterations = 210;
    o.scoring = Scoring::inlier_count;
    o.local_optimization_steps = 0;
    return o;
  }
};

/// Closed-form number of samples for confidence p at inlier ratio ε with m-point samples.
inline std::size_t ransac_required_iterations(double inlier_ratio, std::size_t sample_size, double confidence,
                                              std::size_t cap) noexcept {
  if (!(inlier_ratio > 0.0)) return cap;
  if (inlier_ratio >= 1.0) return 0;
  const double all_inliers = std::pow(inlier_ratio, static_cast<double>(sample_size));
  const double denom = std::log1p(-all_inliers);
  if (!(denom < 0.0)) return cap;
  const double n = std::ceil(std::log1p(-confidence) / denom);
  if (!(n < static_cast<double>(cap))) return cap;
  return static_cast<std::size_t>(n);
}

/// Caller-owned scratch memory; size it once with reserve(max_vectors).
class RansacWorkspace {
 public:
  RansacWorkspace() = default;
  explicit RansacWorkspace(std::size_t max_data) { reserve(max_data); }
  void reserve(std::size_t max_data) {
    if (max_data <= capacity_) return;
    mask_.assign(max_data, 0);
    index_.assign(max_data, 0);
    capacity_ = max_data;
  }
  std::size_t capacity() const noexcept { return capacity_; }

  // Internal buffers (used by ransac()).
  std::vector<std::uint8_t> mask_;    // inliers of the best model so far
  std::vector<std::uint32_t> index_;  // inlier index list for least squares

 private:
  std::size_t capacity_ = 0;
};

template <class Model>
struct RansacResult {
  using Scalar = typename Model::Scalar;
  static constexpr int dof = Model::dof;

  Status status = Status::no_consensus;
  Model model{};
  Span<const std::uint8_t> inlier_mask;  ///< one flag per datum; points into the workspace
  std::size_t num_data = 0;
  std::size_t num_inliers = 0;
  std::size_t iterations = 0;          ///< samples drawn
  std::size_t best_iteration = 0;      ///< sample that produced the kept model
  std::size_t degenerate_samples = 0;  ///< samples the minimal solver refused
  Scalar residual_rms = Scalar(0);     ///< weighted RMS of the inlier residual norms
  Scalar cost = Scalar(0);             ///< MSAC cost of the model
  /// Covariance of the model parameters in the estimator's order (SE(2): tx, ty, θ); NaN when the
  /// estimator has no Jacobian hook (unknown), see has_covariance().
  Eigen::Matrix<Scalar, dof, dof> covariance =
      Eigen::Matrix<Scalar, dof, dof>::Constant(std::numeric_limits<Scalar>::quiet_NaN());

  bool has_covariance() const noexcept { return covariance.allFinite(); }

  bool ok() const noexcept { return status == Status::ok; }
  Scalar inlier_ratio() const noexcept { return num_data ? Scalar(num_inliers) / Scalar(num_data) : Scalar(0); }
};

namespace detail {
template <class, class = void>
struct has_least_squares : std::false_type {};
template <class E>
struct has_least_squares<E, std::void_t<decltype(std::declval<const E&>().least_squares(
                                std::declval<const std::uint32_t*>(), std::size_t{}, std::declval<typename E::Model&>()))>>
    : std::true_type {};

template <class, class = void>
struct has_residual_jacobian : std::false_type {};
template <class E>
struct has_residual_jacobian<
    E, std::void_t<decltype(std::declval<const E&>().residual_jacobian(
           std::declval<const typename E::Model&>(), std::size_t{}, std::declval<Eigen::Matrix<typename E::Scalar, 2, 1>&>(),
           std::declval<Eigen::Matrix<typename E::Scalar, 2, E::dof>&>()))>> : std::true_type {};

template <class, class = void>
struct has_batch_score : std::false_type {};
template <class E>
struct has_batch_score<
    E,
    std::void_t<decltype(std::declval<const E&>().cost(std::declval<const typename E::Model&>(), typename E::Scalar{}, double{})),
                decltype(std::declval<const E&>().count_inliers(std::declval<const typename E::Model&>(), typename E::Scalar{})),
                decltype(std::declval<const E&>().inlier_flags(std::declval<const typename E::Model&>(), typename E::Scalar{},
                                                               std::declval<std::uint8_t*>()))>> : std::true_type {};

template <class, class = void>
struct has_refit_inliers : std::false_type {};
template <class E>
struct has_refit_inliers<E, std::void_t<decltype(std::declval<const E&>().refit_inliers(
                                std::declval<const typename E::Model&>(), typename E::Scalar{},
                                std::declval<typename E::Model&>(), std::declval<std::size_t&>(), std::declval<double&>()))>>
    : std::true_type {};

template <class, class = void>
struct has_inlier_information : std::false_type {};
template <class E>
struct has_inlier_information<
    E, std::void_t<decltype(std::declval<const E&>().inlier_information(
           std::declval<const typename E::Model&>(), typename E::Scalar{}, std::declval<Eigen::Matrix<double, E::dof, E::dof>&>(),
           std::declval<double&>(), std::declval<double&>(), std::declval<std::size_t&>()))>> : std::true_type {};

template <class, class = void>
struct is_estimator : std::false_type {};
template <class E>
struct is_estimator<
    E, std::void_t<typename E::Scalar, typename E::Model, decltype(E::sample_size), decltype(E::dof),
                   decltype(std::declval<const E&>().num_data()), decltype(std::declval<const E&>().weight(std::size_t{})),
                   decltype(std::declval<const E&>().minimal_solve(std::declval<const std::uint32_t*>(),
                                                                   std::declval<typename E::Model&>())),
                   decltype(std::declval<const E&>().squared_error(std::declval<const typename E::Model&>(), std::size_t{}))>>
    : std::true_type {};

struct Score {
  double cost = std::numeric_limits<double>::infinity();
  std::size_t inliers = 0;
};

// MSAC cost or, when `want_count`, the inlier count (the generic path gives both). Stops early (cost +inf) once the cost exceeds
// `bail_cost`, which saves most of the work on bad samples. Uses the estimator's vectorised
// cost()/count_inliers() when it has them.
template <class E>
Score score_model(const E& est, const typename E::Model& m, double tau2, double bail_cost, bool want_count) noexcept {
  using S = typename E::Scalar;
  Score s;
  if constexpr (has_batch_score<E>::value) {
    // One pass each: a count-only request skips the cost (cost is then left at 0).
    if (want_count)
      s.inliers = est.count_inliers(m, static_cast<S>(tau2));
    else
      s.cost = est.cost(m, static_cast<S>(tau2), bail_cost);
  } else {
    (void)want_count;
    s.cost = 0.0;
    const S t2 = static_cast<S>(tau2);
    for (std::size_t i = 0; i < est.num_data(); ++i) {
      const S e2 = est.squared_error(m, i);
      const bool in = e2 < t2;  // NaN counts as an outlier
      s.inliers += in;
      s.cost += static_cast<double>(est.weight(i) * (in ? e2 : t2));
      if (s.cost > bail_cost) {
        s.cost = std::numeric_limits<double>::infinity();
        return s;
      }
    }
  }
  return s;
}

template <class E>
std::size_t inlier_flags(const E& est, const typename E::Model& m, double tau2, std::uint8_t* mask) noexcept {
  using S = typename E::Scalar;
  if constexpr (has_batch_score<E>::value) {
    return est.inlier_flags(m, static_cast<S>(tau2), mask);
  } else {
    std::size_t k = 0;
    for (std::size_t i = 0; i < est.num_data(); ++i) k += (mask[i] = est.squared_error(m, i) < static_cast<S>(tau2));
    return k;
  }
}

inline bool better(const Score& a, const Score& b, Scoring scoring) noexcept {
  if (scoring == Scoring::inlier_count) return a.inliers > b.inliers || (a.inliers == b.inliers && a.cost < b.cost);
  return a.cost < b.cost;
}

template <class E>
std::size_t collect_inliers(const E& est, const std::uint8_t* mask, std::uint32_t* idx) noexcept {
  std::size_t k = 0;
  for (std::size_t i = 0; i < est.num_data(); ++i)
    if (mask[i]) idx[k++] = static_cast<std::uint32_t>(i);
  return k;
}
}  // namespace detail

namespace detail {

// One RANSAC run as its four parts — sampling, scoring, local optimisation, covariance — over
// state they share (the best model so far and its score). ransac() below is the loop that calls
// them; each part is one member here so that the loop reads in one screen (PoseLib's ransac_impl.h
// is the model).
template <class Estimator>
class RansacRun {
 public:
  using Model = typename Estimator::Model;
  using S = typename Estimator::Scalar;
  static constexpr std::size_t m = Estimator::sample_size;
  static constexpr int dof = Estimator::dof;

  RansacRun(const Estimator& est, const RansacOptions& opt, RansacWorkspace& ws) noexcept
      : est_(est),
        opt_(opt),
        ws_(ws),
        n_(est.num_data()),
        tau2_(opt.max_error_px * opt.max_error_px),
        rng_(opt.seed),
        mask_(ws.mask_.data()),
        idx_(ws.index_.data()) {}

  /// The status that stops a run before sampling (too few data, a workspace too small), or ok.
  Status check_input() const noexcept {
    if (n_ < m || n_ < 2) return Status::too_few_vectors;
    if (ws_.capacity() < n_ || n_ > std::numeric_limits<std::uint32_t>::max()) return Status::workspace_too_small;
    return Status::ok;
  }

  /// Sampling: m distinct indices, uniformly.
  void draw_sample(std::uint32_t* sample) noexcept {
    for (std::size_t j = 0; j < m; ++j) {
      bool dup;
      do {
        sample[j] = rng_.below(static_cast<std::uint32_t>(n_));
        dup = false;
        for (std::size_t q = 0; q < j; ++q) dup = dup || sample[q] == sample[j];
      } while (dup);
    }
  }

  /// Scoring: `cand`'s score into `s`; false when it cannot beat the best model so far.
  bool score_candidate(const Model& cand, Score& s) const noexcept {
    if (opt_.scoring == Scoring::msac) {
      s = score_model(est_, cand, tau2_, have_best_ && opt_.early_bailout ? best_score_.cost : HUGE_VAL, false);
      return !(have_best_ && !(s.cost < best_score_.cost));
    }
    // Plain RANSAC: the count decides; the cost is only needed to break ties.
    s.inliers = score_model(est_, cand, tau2_, HUGE_VAL, true).inliers;
    if (have_best_ && s.inliers < best_score_.inliers) return false;
    s.cost = score_model(est_, cand, tau2_, HUGE_VAL, false).cost;
    return !(have_best_ && !better(s, best_score_, opt_.scoring));
  }

  /// A new best: kept, locally optimised when it gains enough on the last LO'd model. Returns the
  /// number of samples the best's inlier ratio requires (Eq. 4.18 of Hartley & Zisserman).
  std::size_t accept(const Model& cand, const Score& s) noexcept {
    const std::size_t prev_inliers = best_score_.inliers;
    best_ = cand;
    best_score_ = s;
    have_best_ = true;
    best_converged_ = false;
    if (opt_.local_optimization_steps > 0 && s.cost < opt_.lo_gain * lo_cost_) {
      local_optimize(opt_.local_optimization_steps);
      lo_cost_ = best_score_.cost;
    } else if (opt_.scoring == Scoring::msac) {
      // A raw sample barely better than the last locally optimised model: no LO (the final
      // least squares polishes it); for termination keep the LO'd model's count, a lower bound.
      best_score_.inliers =
          opt_.local_optimization_steps > 0 ? prev_inliers : score_model(est_, best_, tau2_, HUGE_VAL, true).inliers;
    }
    return ransac_required_iterations(double(best_score_.inliers) / double(n_), m, opt_.confidence, opt_.max_iterations);
  }

  /// Local optimisation: refit on the inliers while that lowers the MSAC cost. Each step evaluates
  /// the previous step's refit in the same pass that computes the next one. Leaves
  /// best_score_.inliers equal to the inlier count of best_.
  void local_optimize(std::size_t steps) noexcept {
    if (best_converged_) return;
    Model current = best_;
    for (std::size_t step = 0; step <= steps; ++step) {
      Model refined;
      std::size_t count = 0;
      double cost = 0;
      const bool solved = refit(current, refined, count, cost);
      if (step == 0) {
        best_score_.inliers = count;  // current == best_
        if (!(cost < best_score_.cost)) best_score_.cost = cost;
      } else if (cost < best_score_.cost) {
        const bool converged = cost > (1.0 - 1e-3) * best_score_.cost;  // < 0.1 %: the inlier set settled
        best_ = current;
        best_score_.cost = cost;
        best_score_.inliers = count;
        if (converged) {
          best_converged_ = true;
          break;
        }
      } else {
        best_converged_ = true;  // the refit of best_ did not lower the cost
        break;
      }
      if (!solved) {
        best_converged_ = true;
        break;
      }
      if (step == steps) break;
      current = refined;
    }
  }

  bool have_best() const noexcept { return have_best_; }

  /// The kept model, its inlier flags in the workspace, and the minimum-support check.
  Status finish(RansacResult<Model>& res) noexcept {
    best_score_.inliers = inlier_flags(est_, best_, tau2_, mask_);
    res.model = best_;
    res.num_inliers = best_score_.inliers;
    res.cost = static_cast<S>(best_score_.cost);
    res.inlier_mask = Span<const std::uint8_t>(ws_.mask_.data(), n_);
    const std::size_t min_inl =
        std::max<std::size_t>({m + 1, opt_.min_inliers, static_cast<std::size_t>(std::ceil(opt_.min_inlier_ratio * double(n_)))});
    return res.num_inliers < min_inl ? Status::no_consensus : Status::ok;
  }

  /// Residual RMS and covariance σ²·H⁻¹, H = Σ wᵢ JᵢᵀJᵢ, σ² = Σ wᵢ|rᵢ|² / (2k − dof): closed form
  /// from the moments where the estimator offers it, else a loop over the inliers.
  Status covariance(RansacResult<Model>& res) const noexcept {
    Eigen::Matrix<double, dof, dof> H = Eigen::Matrix<double, dof, dof>::Zero();
    double wss = 0.0, wsum = 0.0;
    bool have_h = false;
    if constexpr (has_inlier_information<Estimator>::value) {
      std::size_t count = 0;
      est_.inlier_information(best_, static_cast<S>(tau2_), H, wss, wsum, count);
      have_h = true;
    } else {
      for (std::size_t i = 0; i < n_; ++i) {
        if (!mask_[i]) continue;
        const double w = static_cast<double>(est_.weight(i));
        wsum += w;
        if constexpr (has_residual_jacobian<Estimator>::value) {
          Eigen::Matrix<S, 2, 1> r;
          Eigen::Matrix<S, 2, dof> J;
          est_.residual_jacobian(best_, i, r, J);
          wss += w * static_cast<double>(r.squaredNorm());
          H.noalias() += w * J.template cast<double>().transpose() * J.template cast<double>();
          have_h = true;
        } else {
          wss += w * static_cast<double>(est_.squared_error(best_, i));
        }
      }
    }
    const double k = static_cast<double>(res.num_inliers);
    res.residual_rms = static_cast<S>(wsum > 0 ? std::sqrt(wss / wsum) : 0.0);
    if (!have_h) return Status::ok;
    const double sigma2 = wss / std::max(1.0, 2.0 * k - dof);
    Eigen::FullPivLU<Eigen::Matrix<double, dof, dof>> lu(H);
    if (!lu.isInvertible()) return Status::degenerate;
    res.covariance = (sigma2 * lu.inverse()).template cast<S>();
    return Status::ok;
  }

 private:
  // Least squares on the inliers of `model`. With the estimator's refit_inliers hook this is one
  // fused pass that also yields `model`'s inlier count and MSAC cost; otherwise flags + index
  // list + least_squares + a scoring pass.
  bool refit(const Model& model, Model& out, std::size_t& count, double& cost) noexcept {
    if constexpr (has_refit_inliers<Estimator>::value) {
      return est_.refit_inliers(model, static_cast<S>(tau2_), out, count, cost);
    } else if constexpr (has_least_squares<Estimator>::value) {
      cost = score_model(est_, model, tau2_, HUGE_VAL, false).cost;
      count = inlier_flags(est_, model, tau2_, mask_);
      const std::size_t k = collect_inliers(est_, mask_, idx_);
      return k >= m && est_.least_squares(idx_, k, out);
    } else {
      (void)model, (void)out, (void)count, (void)cost;
      return false;
    }
  }

  const Estimator& est_;
  const RansacOptions& opt_;
  RansacWorkspace& ws_;
  const std::size_t n_;
  const double tau2_;
  SplitMix64 rng_;
  std::uint8_t* mask_;
  std::uint32_t* idx_;
  Model best_{};
  Score best_score_;
  bool have_best_ = false;
  bool best_converged_ = false;  // best_ is a fixed point of refit: another LO would not change it
  double lo_cost_ = HUGE_VAL;    // MSAC cost of the last locally optimised model
};

}  // namespace detail

template <class Estimator>
RansacResult<typename Estimator::Model> ransac(const Estimator& est, const RansacOptions& opt, RansacWorkspace& ws) noexcept {
  static_assert(detail::is_estimator<Estimator>::value,
                "egoflow::ransac: the estimator must provide Scalar, Model, sample_size, dof, num_data(), "
                "weight(i), minimal_solve(sample, model) and squared_error(model, i)");
  static_assert(Estimator::sample_size >= 1 && Estimator::sample_size <= 8,
                "egoflow::ransac: sample_size must be between 1 and 8");
  detail::RansacRun<Estimator> run(est, opt, ws);
  RansacResult<typename Estimator::Model> res;
  res.num_data = est.num_data();
  if ((res.status = run.check_input()) != Status::ok) return res;

  std::size_t required = opt.max_iterations;
  std::uint32_t sample[Estimator::sample_size];
  std::size_t it = 0;
  for (; it < opt.max_iterations; ++it) {
    if (opt.adaptive && it >= std::max(opt.min_iterations, required)) break;
    run.draw_sample(sample);
    typename Estimator::Model cand;
    if (!est.minimal_solve(sample, cand)) {
      ++res.degenerate_samples;
      continue;
    }
    detail::Score s;
    if (!run.score_candidate(cand, s)) continue;
    res.best_iteration = it;
    required = run.accept(cand, s);
  }
  res.iterations = it;
  if (!run.have_best()) {
    res.status = res.degenerate_samples == it ? Status::degenerate : Status::no_consensus;
    return res;
  }
  if (opt.final_least_squares) run.local_optimize(3);
  if ((res.status = run.finish(res)) != Status::ok) return res;
  res.status = run.covariance(res);
  return res;
}

}  // namespace egoflow
