#pragma once
// Test helper: replays a recording through the pipeline and scores it against its truth.csv.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "egoflow/runtime/estimate_csv.hpp"
#include "egoflow/runtime/recording_sources.hpp"
#include "scoring.hpp"
#include "support/recording_writer.hpp"

namespace egoflow::testing {

struct ReplayScore {
  runtime::RunSummary summary;
  scoring::Score score;
};

inline ReplayScore replay_and_score(const std::string& dir, const runtime::ReplayOptions& opt) {
  std::vector<scoring::EstimateRow> rows;
  ReplayScore r;
  r.summary = runtime::replay(dir, opt, [&](const EgoMotionEstimate& e) {
    rows.push_back({e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.valid});
  });
  r.score = scoring::score(recorded::read_truth(dir + "/truth.csv"), rows);
  return r;
}

/// The bundled sample (600 frames of aero_flight) through a sub-pixel source (h264, frames):
/// measured 0.0048 / 0.0044 m/s, 0.052 / 0.054 deg/s, 0.14 / 0.20 % — bounds ~1.4× those (the
/// position's at 0.38 %), well inside the targets (0.012 m/s, 0.15 deg/s, 1 %).
inline void check_agile_targets(const ReplayScore& r) {
  const scoring::Score& s = r.score;
  INFO("mean " << s.mean_velocity_error_mps << " yaw " << s.yaw_rate_rms_dps << " pos " << s.final_position_error_pct());
  CHECK(r.summary.pairs == 599);
  CHECK(s.invalid_share() == 0);
  CHECK(s.mean_velocity_error_mps <= 0.0065);
  CHECK(s.yaw_rate_rms_dps <= 0.075);
  CHECK(s.final_position_error_pct() <= 0.38);
}

/// A replay of the bundled sample against the committed x86-64 reference (data/reference/, made by
/// `egoflow replay data/sample [--source h264] [--float] -o` and cut to the scored columns): the same
/// code on another architecture — AArch64 under scripts/cross.sh, where GCC fuses multiply-adds and
/// NEON reduces in another order — may move the printed digits, never the estimate. Tolerances: 2e-5 m/s,
/// 1e-4 rad/s, 2e-4 m (measured on arm64: 3e-6, 4.2e-5, 3e-5), i.e. ≤ 0.5 % of the sample's own errors
/// (0.0048–0.0087 m/s, ~1e-3 rad/s RMS); every row's validity equal. On the reference's own machine the
/// rows are equal to the digit (the CSV replay tests check that byte for byte).
/// After an intended change of the estimates, remake the references with the commands above.
inline void check_against_reference(const std::string& dir, const runtime::ReplayOptions& opt, const std::string& ref_csv,
                                    const std::string& tmp_csv) {
  std::FILE* f = std::fopen(tmp_csv.c_str(), "wb");
  REQUIRE(f);
  runtime::write_estimate_header(f);
  runtime::replay(dir, opt, [&](const EgoMotionEstimate& e) { runtime::write_estimate_row(f, e); });
  std::fclose(f);
  const auto got = scoring::read_estimates(tmp_csv), want = scoring::read_estimates(ref_csv);
  REQUIRE(got.size() == want.size());
  double dv = 0, dyaw = 0, dpos = 0;
  std::size_t validity = 0;
  for (std::size_t k = 0; k < got.size(); ++k) {
    const auto &a = got[k], &b = want[k];
    REQUIRE(a.t_s == Approx(b.t_s).margin(1e-6));
    validity += a.valid != b.valid;
    dv = std::max({dv, std::abs(a.vx_mps - b.vx_mps), std::abs(a.vy_mps - b.vy_mps)});
    dyaw = std::max({dyaw, std::abs(a.yaw_rate_rps - b.yaw_rate_rps), std::abs(a.yaw_rad - b.yaw_rad)});
    dpos = std::max({dpos, std::abs(a.x_m - b.x_m), std::abs(a.y_m - b.y_m)});
  }
  INFO(ref_csv << ": worst velocity " << dv << " m/s, yaw " << dyaw << " rad(/s), position " << dpos << " m");
  CHECK(validity == 0);
  CHECK(dv <= 2e-5);
  CHECK(dyaw <= 1e-4);
  CHECK(dpos <= 2e-4);
}

/// The bundled sample through `opt` (source `name`: vectors or h264) against data/reference/.
inline void check_sample_against_reference(runtime::ReplayOptions opt, const std::string& name, bool single_precision) {
  opt.single_precision = single_precision;
  const std::string data = EGOFLOW_TEST_DATA_DIR;
  check_against_reference(data + "/sample", opt,
                          data + "/reference/sample_" + name + (single_precision ? "_float.csv" : "_double.csv"),
                          make_temp_dir("reference_" + name) + "/est.csv");
}

}  // namespace egoflow::testing
