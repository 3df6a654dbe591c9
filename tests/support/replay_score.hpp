#pragma once
// Test helper: replays a recording through the pipeline and scores it against its truth.csv.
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

}  // namespace egoflow::testing
