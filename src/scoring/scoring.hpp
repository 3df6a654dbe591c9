#pragma once
// Scoring estimates against a recording's truth.csv (`egoflow replay`'s table, the tests, the
// Python module's `score`), in a library the tool, Python and the tests share; not installed: a vehicle
// has no truth to score against.
#include <cstddef>
#include <string>
#include <vector>

#include "egoflow/recorded/recording.hpp"

namespace egoflow::scoring {

/// The columns of an estimate CSV that scoring needs.
struct EstimateRow {
  double t_s, vx_mps, vy_mps, yaw_rate_rps, x_m, y_m, yaw_rad;
  bool valid;
};
/// Reads them by name (other columns are ignored); throws recorded::FormatError naming file:line.
std::vector<EstimateRow> read_estimates(const std::string& path);

struct Score {
  std::size_t pairs = 0, valid = 0, matched = 0;
  double mean_velocity_error_mps = 0, std_velocity_error_mps = 0;  ///< |v_est − v_true| over valid pairs
  double yaw_rate_rms_dps = 0;
  double final_position_error_m = 0, path_length_m = 0;
  double final_position_error_pct() const { return path_length_m > 0 ? 100.0 * final_position_error_m / path_length_m : 0; }
  double invalid_share() const { return pairs ? 1.0 - double(valid) / double(pairs) : 0; }
};

/// Compares estimates with truth: the true velocity of pair (k−1, k) is Rz(ψ_mid)ᵀ·(p_k − p_{k−1})/Δt
/// with ψ_mid = yaw_{k−1} + wrap(yaw_k − yaw_{k−1})/2 (the heading at the interval's middle, as the
/// estimator expresses it), the true yaw rate wrap(yaw_k − yaw_{k−1})/Δt; the integrated pose is
/// compared start-aligned at the last matched frame.
Score score(const std::vector<recorded::TruthRow>& truth, const std::vector<EstimateRow>& est);

}  // namespace egoflow::scoring
