#pragma once
// Test helper: replays a recording through the pipeline and scores it against its truth.csv.
#include <algorithm>
#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "egoflow/runtime/recording_sources.hpp"
#include "scoring.hpp"

namespace egoflow::testing {

struct ReplayScore {
  runtime::RunSummary summary;
  tool::Score score;
};

inline ReplayScore replay_and_score(const std::string& dir, const runtime::ReplayOptions& opt) {
  std::vector<tool::EstimateRow> rows;
  ReplayScore r;
  r.summary = runtime::replay(dir, opt, [&](const EgoMotionEstimate& e) {
    rows.push_back({e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.valid});
  });
  r.score = tool::score(recorded::read_truth(dir + "/truth.csv"), rows);
  return r;
}

/// The bundled sample (600 frames of aero_flight) through a sub-pixel source (h264, frames):
/// measured 0.0048 / 0.0044 m/s, 0.052 / 0.054 deg/s, 0.14 / 0.20 % — bounds ~1.4× those (the
/// position's at 0.38 %), well inside the targets (0.012 m/s, 0.15 deg/s, 1 %).
inline void check_agile_targets(const ReplayScore& r) {
  const tool::Score& s = r.score;
  INFO("mean " << s.mean_velocity_error_mps << " yaw " << s.yaw_rate_rms_dps << " pos " << s.final_position_error_pct());
  CHECK(r.summary.pairs == 599);
  CHECK(s.invalid_share() == 0);
  CHECK(s.mean_velocity_error_mps <= 0.0065);
  CHECK(s.yaw_rate_rms_dps <= 0.075);
  CHECK(s.final_position_error_pct() <= 0.38);
}

}  // namespace egoflow::testing
