#pragma once
// Robust fit of a whole motion-vector field in pixel coordinates: prev_T_curr maps a block centre
// in the current frame to where its content was in the previous frame (centre + displacement).
// This is the estimator a user calls on raw encoder or decoder output; the metric pipeline
// (pipeline/ego_motion.hpp) rectifies the same usable vectors (field/usable_vectors.hpp) into the
// level frame first (pipeline/rectification.hpp) and calls ransac() on them.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "egoflow/core/field/usable_vectors.hpp"
#include "egoflow/core/robust/estimators.hpp"
#include "egoflow/core/robust/ransac.hpp"

namespace egoflow {

/// Scratch memory for fit_field, sized once for the largest field.
template <class S>
class FieldFitWorkspace {
 public:
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  FieldFitWorkspace() = default;
  explicit FieldFitWorkspace(std::size_t max_vectors) { reserve(max_vectors); }
  void reserve(std::size_t n) {
    if (n <= src_x.size()) return;
    src_x.resize(n);
    src_y.resize(n);
    dst_x.resize(n);
    dst_y.resize(n);
    weight.resize(n);
    field_index.resize(n);
    field_mask.resize(n);
    ransac.reserve(n);
  }
  std::size_t capacity() const noexcept { return src_x.size(); }

  std::vector<S> src_x, src_y, dst_x, dst_y;
  std::vector<S> weight;
  std::vector<std::uint32_t> field_index;  ///< usable datum → field entry
  std::vector<std::uint8_t> field_mask;    ///< inlier flag per field entry
  bool all_used = false;                   ///< every field entry became a datum (index = entry)
  RansacWorkspace ransac;
};

/// Copies the valid entries of `field` into correspondences; non-finite valid entries are refused.
/// When every weight is 1 the weights are dropped, which lets the estimators use their unweighted
/// loops.
template <class S, class Field>
Status field_to_correspondences(const Field& field, FieldFitWorkspace<S>& ws, Correspondences<S>& out) noexcept {
  const std::size_t n = field.size();
  if (ws.capacity() < n) return Status::workspace_too_small;
  std::size_t k = 0;
  bool unit_weights = true;
  const Status st = for_each_usable_vector<S>(field, [&](std::size_t i, const auto& c, const auto& p, S w) {
    unit_weights = unit_weights && w == S(1);
    ws.src_x[k] = c.x();
    ws.src_y[k] = c.y();
    ws.dst_x[k] = p.x();
    ws.dst_y[k] = p.y();
    ws.weight[k] = w;
    ws.field_index[k] = static_cast<std::uint32_t>(i);
    ++k;
  });
  if (st != Status::ok) return st;
  ws.all_used = k == n;
  out = Correspondences<S>{
      ws.src_x.data(), ws.src_y.data(), ws.dst_x.data(), ws.dst_y.data(), unit_weights ? nullptr : ws.weight.data(), k};
  return Status::ok;
}

/// Robust SE(2) (Estimator = SE2Estimator<S>) or Sim(2) (Sim2Estimator<S>) fit of a field.
/// On return ws.field_mask[i] flags the inliers by field index.
template <template <class> class Estimator, class S, class Field>
RansacResult<typename Estimator<S>::Model> fit_field(const Field& field, const RansacOptions& opt,
                                                     FieldFitWorkspace<S>& ws) noexcept {
  RansacResult<typename Estimator<S>::Model> res;
  Correspondences<S> corr;
  res.status = field_to_correspondences(field, ws, corr);
  if (res.status != Status::ok) return res;
  res = ransac(Estimator<S>(corr), opt, ws.ransac);
  const std::size_t n = field.size();
  if (ws.all_used && res.inlier_mask.size() == n) {
    std::copy(res.inlier_mask.begin(), res.inlier_mask.end(), ws.field_mask.begin());
  } else {
    std::fill(ws.field_mask.begin(), ws.field_mask.begin() + static_cast<std::ptrdiff_t>(n), std::uint8_t{0});
    for (std::size_t k = 0; k < res.inlier_mask.size(); ++k)
      if (res.inlier_mask[k]) ws.field_mask[ws.field_index[k]] = 1;
  }
  return res;
}

template <class S, class Field>
RansacResult<SE2<S>> fit_field_se2(const Field& field, const RansacOptions& opt, FieldFitWorkspace<S>& ws) noexcept {
  return fit_field<SE2Estimator>(field, opt, ws);
}
template <class S, class Field>
RansacResult<Sim2<S>> fit_field_sim2(const Field& field, const RansacOptions& opt, FieldFitWorkspace<S>& ws) noexcept {
  return fit_field<Sim2Estimator>(field, opt, ws);
}

}  // namespace egoflow
