#pragma once
// The one walk over a field's usable vectors, shared by every field → correspondence conversion
// (robust/fit_field.hpp in pixels, pipeline/rectification.hpp in the level frame): invalid entries
// and zero weights are skipped, a non-finite or negative entry refuses the whole field.
#include <Eigen/Core>
#include <cmath>
#include <cstddef>

#include "egoflow/core/status.hpp"

namespace egoflow {

/// Calls use(i, centre_px, previous_px, weight) for every usable entry i of field, in order,
/// with the values in the scalar S. Returns non_finite_input at the first bad entry (entries
/// before it have been used).
template <class S, class Field, class Use>
Status for_each_usable_vector(const Field& field, Use&& use) noexcept {
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  Status status = Status::ok;
  auto one = [&](std::size_t i, const auto& mv) {
    if (!mv.valid) return true;
    const S cx = static_cast<S>(mv.centre_px.x()), cy = static_cast<S>(mv.centre_px.y());
    const S dx = static_cast<S>(mv.displacement_px.x()), dy = static_cast<S>(mv.displacement_px.y());
    const S w = static_cast<S>(mv.weight);
    // One test for all five: a sum is finite only if every term is (and 0·NaN is NaN).
    if (!std::isfinite(cx + cy + dx + dy + w) || w < S(0)) {
      status = Status::non_finite_input;
      return false;
    }
    if (w != S(0)) use(i, Vec2(cx, cy), Vec2(cx + dx, cy + dy), w);
    return true;
  };
  const std::size_t n = field.size();
  for (std::size_t i = 0; i < n; ++i)
    if (!one(i, field[i])) break;
  return status;
}

}  // namespace egoflow
