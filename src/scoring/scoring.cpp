#include "scoring.hpp"

#include <algorithm>
#include <cmath>

#include "egoflow/core/constants.hpp"

namespace egoflow::scoring {

std::vector<EstimateRow> read_estimates(const std::string& path) {
  const recorded::NamedCsv csv =
      recorded::read_csv_by_name(path, {"t_s", "vx_mps", "vy_mps", "yaw_rate_rps", "x_m", "y_m", "yaw_rad", "valid"});
  std::vector<EstimateRow> rows;
  rows.reserve(csv.rows.size());
  for (const auto& v : csv.rows) rows.push_back({v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7] != 0});
  return rows;
}

Score score(const std::vector<recorded::TruthRow>& truth, const std::vector<EstimateRow>& est) {
  Score s;
  if (truth.size() < 2 || est.empty()) return s;
  // Truth rows by frame: est row k is matched to the truth row with the same time (±1 ms).
  std::size_t j = 1;
  double sum = 0, sum2 = 0, yaw2 = 0;
  std::size_t nyaw = 0;
  for (std::size_t k = 1; k < truth.size(); ++k)
    s.path_length_m += std::hypot(truth[k].x_m - truth[k - 1].x_m, truth[k].y_m - truth[k - 1].y_m);
  const EstimateRow* last = nullptr;
  std::size_t last_truth = 0;
  for (const EstimateRow& e : est) {
    ++s.pairs;
    while (j < truth.size() && truth[j].t_s < e.t_s - 1e-3) ++j;
    if (j >= truth.size() || std::abs(truth[j].t_s - e.t_s) > 1e-3) continue;
    ++s.matched;
    const recorded::TruthRow &a = truth[j - 1], &b = truth[j];
    const double dt = b.t_s - a.t_s;
    const double dyaw = std::remainder(b.yaw_rad - a.yaw_rad, 2 * kPi);
    const double yaw_mid = a.yaw_rad + 0.5 * dyaw;  // the heading the estimate's velocity is in
    const double c = std::cos(yaw_mid), sn = std::sin(yaw_mid);
    const double dx = (b.x_m - a.x_m) / dt, dy = (b.y_m - a.y_m) / dt;
    const double vx = c * dx + sn * dy, vy = -sn * dx + c * dy;
    last = &e;
    last_truth = j;
    if (!e.valid) continue;
    ++s.valid;
    const double err = std::hypot(e.vx_mps - vx, e.vy_mps - vy);
    sum += err;
    sum2 += err * err;
    const double yr = dyaw / dt;
    yaw2 += (e.yaw_rate_rps - yr) * (e.yaw_rate_rps - yr);
    ++nyaw;
  }
  if (s.valid) {
    s.mean_velocity_error_mps = sum / double(s.valid);
    s.std_velocity_error_mps =
        std::sqrt(std::max(0.0, sum2 / double(s.valid) - s.mean_velocity_error_mps * s.mean_velocity_error_mps));
  }
  if (nyaw) s.yaw_rate_rms_dps = std::sqrt(yaw2 / double(nyaw)) * 180.0 / kPi;
  if (last) {
    // Start-aligned: the estimate starts at (0, 0, yaw 0) at the first frame.
    const recorded::TruthRow &t0 = truth[0], &tl = truth[last_truth];
    const double c = std::cos(t0.yaw_rad), sn = std::sin(t0.yaw_rad);
    const double dx = tl.x_m - t0.x_m, dy = tl.y_m - t0.y_m;
    const double tx = c * dx + sn * dy, ty = -sn * dx + c * dy;
    s.final_position_error_m = std::hypot(last->x_m - tx, last->y_m - ty);
  }
  return s;
}

}  // namespace egoflow::scoring
