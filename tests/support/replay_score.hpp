#pragma once
// Test helper: replays a recording through the pipeline and scores it against its truth.csv.
#include <catch2/catch.hpp>

#include <algorithm>
#include <string>
#include <vector>

#include "egoflow/recorded/replay.hpp"

namespace egoflow::testing {

struct ReplayScore {
  recorded::ReplaySummary summary;
  recorded::Score score;
};

inline ReplayScore replay_and_score(const std::string& dir, const recorded::ReplayOptions& opt) {
  std::vector<recorded::EstimateRow> rows;
  ReplayScore r;
  r.summary = recorded::replay(dir, opt, [&](const EgoMotionEstimate& e) {
    rows.push_back({e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.valid});
  });
  r.score = recorded::score(recorded::read_truth(dir + "/truth.csv"), rows);
  return r;
}

/// The agile-flight targets every source is held to on the bundled sample (600 frames).
inline void check_agile_targets(const ReplayScore& r) {
  const recorded::Score& s = r.score;
  INFO("mean " << s.mean_velocity_error_mps << " yaw " << s.yaw_rate_rms_dps << " pos " << s.final_position_error_pct());
  CHECK(r.summary.pairs == 599);
  CHECK(s.invalid_share() <= 0.02);
  CHECK(s.mean_velocity_error_mps <= 0.012);
  CHECK(s.yaw_rate_rms_dps <= 0.15);
  CHECK(s.final_position_error_m <= std::max(0.01 * s.path_length_m, 0.03));
}

}  // namespace egoflow::testing
