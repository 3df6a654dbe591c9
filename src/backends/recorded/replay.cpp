#include "egoflow/recorded/replay.hpp"

#include <cmath>
#include <memory>
#include <sstream>

namespace egoflow::recorded {

namespace {

// Merges the sensor CSVs into the estimator in time order, up to a given time.
class SensorFeed {
 public:
  SensorFeed(const std::string& dir, const ReplayOptions& opt, ReplaySummary& summary) {
    const std::string g = dir + "/gyro.csv", r = dir + "/range.csv", a = dir + "/attitude.csv";
    if (opt.use_gyro && file_exists(g)) gyro_ = std::make_unique<CsvReader>(g, gyro_header());
    else summary.warnings.push_back(opt.use_gyro ? "no gyro.csv: rotation is not compensated (flag gyro_uncompensated)"
                                                 : "gyro disabled: rotation is not compensated");
    if (opt.fixed_height_m <= 0) {
      if (!file_exists(r))
        throw FormatError(r + ": missing (give --height to run with a fixed height)");
      range_ = std::make_unique<CsvReader>(r, range_header());
    }
    if (opt.use_attitude && file_exists(a)) attitude_ = std::make_unique<CsvReader>(a, attitude_header());
    else summary.warnings.push_back("no attitude source: tilt from the gyro relative to a level start (flag attitude_from_gyro)");
  }

  template <class Est>
  void feed_until(Est& est, double t_gyro, double t_other) {
    if (gyro_) pump(*gyro_, gyro_row_, gyro_has_, t_gyro, [&](const std::vector<double>& v) {
        est.add_gyro(GyroSample{v[0], Eigen::Vector3d(v[1], v[2], v[3])});
      });
    if (attitude_) pump(*attitude_, att_row_, att_has_, t_other, [&](const std::vector<double>& v) {
        est.add_attitude(AttitudeSample{v[0], v[1], v[2]});
      });
    if (range_) pump(*range_, range_row_, range_has_, t_other, [&](const std::vector<double>& v) {
        est.add_range(RangeSample{v[0], v[1], RangeStatus::good});
      });
  }

 private:
  template <class F>
  static void pump(CsvReader& r, std::vector<double>& row, int& has, double t, F&& push) {
    while (true) {
      if (has == 0) has = r.next(row) ? 1 : -1;
      if (has < 0 || row[0] > t) return;
      push(row);
      has = 0;
    }
  }
  std::unique_ptr<CsvReader> gyro_, range_, attitude_;
  std::vector<double> gyro_row_, range_row_, att_row_;
  int gyro_has_ = 0, range_has_ = 0, att_has_ = 0;
};

template <class S>
ReplaySummary run(const std::string& dir, const ReplayOptions& opt, const EstimateSink& sink,
                  const ProgressSink& progress) {
  ReplaySummary summary;
  const CameraModel<double> cam = read_camera_yaml(dir + "/camera.yaml");
  const std::vector<double> times = read_frames_pts(dir + "/frames.pts");
  summary.frames = times.size();
  if (opt.source != "vectors")
    throw FormatError("unknown source '" + opt.source + "' (this build has: vectors)");
  InlineVectorLayout layout{cam.width_px, cam.height_px, 16};
  InlineVectorReader vectors(dir + "/vectors.bin", layout);
  if (vectors.frames() + 1 != times.size())
    throw FormatError(dir + "/vectors.bin: holds " + std::to_string(vectors.frames()) +
                      " frames of vectors but frames.pts lists " + std::to_string(times.size()) +
                      " frames: expected one block fewer than frames (" + std::to_string(times.size() - 1) + ")");
  EgoMotionOptions eo = opt.estimator;
  eo.camera = cam;
  if (opt.fixed_height_m > 0) eo.fixed_height_m = opt.fixed_height_m;
  eo.max_vectors = std::max(eo.max_vectors, layout.blocks());
  SensorFeed feed(dir, opt, summary);
  EgoMotionEstimator<S> est(eo);
  // The gyro is read slightly past the frame (its samples must cover the interval, as a live
  // program waits a few ms for them); range and attitude strictly up to the frame time (causal).
  const double gyro_lead_s = 0.02;
  for (std::size_t k = 0; k < times.size(); ++k) {
    feed.feed_until(est, times[k] + gyro_lead_s - eo.gyro_time_offset_s, times[k]);
    if (k == 0) {
      est.update_without_field(times[0], Status::first_frame);
      continue;
    }
    const std::uint8_t* bytes = vectors.next();
    const EgoMotionEstimate e = est.update(InlineVectorFieldView<S>(bytes, layout, times[k]));
    ++summary.pairs;
    summary.valid += e.valid;
    sink(e);
    if (progress && (k % 16 == 0 || k + 1 == times.size())) progress(k + 1, times.size());
  }
  return summary;
}

}  // namespace

ReplaySummary replay(const std::string& dir, const ReplayOptions& opt, const EstimateSink& sink,
                     const ProgressSink& progress) {
  return opt.single_precision ? run<float>(dir, opt, sink, progress) : run<double>(dir, opt, sink, progress);
}

void write_estimate_header(std::FILE* f) {
  std::fputs(
      "t_s,vx_mps,vy_mps,vz_mps,yaw_rate_rps,x_m,y_m,yaw_rad,height_m,quality,inliers,status,valid,"
      "vectors,flags,sigma_vx_mps,sigma_vy_mps,vision_yaw_rate_rps,gyro_yaw_rate_rps,roll_rad,pitch_rad,"
      "residual_rms_px,gyro_bias_x_rps,gyro_bias_y_rps,gyro_bias_z_rps\n",
      f);
}

void write_estimate_row(std::FILE* f, const EgoMotionEstimate& e) {
  std::fprintf(f, "%.6f,%.6f,%.6f,%.6f,%.7f,%.5f,%.5f,%.6f,%.4f,%u,%zu,%s,%d,%zu,%u,%.6f,%.6f,%.7f,%.7f,%.6f,%.6f,%.3f,%.6f,%.6f,%.6f\n",
               e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.vz_mps, e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad,
               e.height_m, unsigned(e.quality), e.inliers, to_string(e.status), e.valid ? 1 : 0, e.vectors,
               unsigned(e.flags), std::sqrt(std::max(0.0, e.velocity_cov(0, 0))),
               std::sqrt(std::max(0.0, e.velocity_cov(1, 1))), e.vision_yaw_rate_rps, e.gyro_yaw_rate_rps,
               e.roll_rad, e.pitch_rad, e.residual_rms_px, e.gyro_bias_rps.x(), e.gyro_bias_rps.y(),
               e.gyro_bias_rps.z());
}

std::vector<EstimateRow> read_estimates(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw FormatError(path + ": cannot open");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> guard(f, &std::fclose);
  auto getline = [&](std::string& s) {
    s.clear();
    int c;
    bool any = false;
    while ((c = std::fgetc(f)) != EOF) {
      any = true;
      if (c == '\n') break;
      s.push_back(char(c));
    }
    if (!s.empty() && s.back() == '\r') s.pop_back();
    return any;
  };
  std::string line;
  if (!getline(line)) throw FormatError(path + ": empty file, expected an estimate CSV header");
  std::vector<std::string> cols;
  {
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cols.push_back(c);
  }
  const char* need[] = {"t_s", "vx_mps", "vy_mps", "yaw_rate_rps", "x_m", "y_m", "yaw_rad", "valid"};
  int idx[8];
  for (int i = 0; i < 8; ++i) {
    idx[i] = -1;
    for (std::size_t j = 0; j < cols.size(); ++j)
      if (cols[j] == need[i]) idx[i] = int(j);
    if (idx[i] < 0) throw FormatError(path + ":1: missing column '" + need[i] + "' in the header");
  }
  std::vector<EstimateRow> rows;
  std::size_t n = 1;
  std::vector<std::string> fields;
  while (getline(line)) {
    ++n;
    if (line.empty()) continue;
    fields.clear();
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) fields.push_back(c);
    if (fields.size() != cols.size())
      throw FormatError(path + ":" + std::to_string(n) + ": expected " + std::to_string(cols.size()) +
                        " fields, found " + std::to_string(fields.size()));
    double v[8];
    for (int i = 0; i < 8; ++i) {
      const std::string& s = fields[std::size_t(idx[i])];
      char* end = nullptr;
      v[i] = std::strtod(s.c_str(), &end);
      if (s.empty() || *end != '\0' || !std::isfinite(v[i]))
        throw FormatError(path + ":" + std::to_string(n) + ": column '" + need[i] + "': expected a finite number, found '" + s + "'");
    }
    rows.push_back({v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7] != 0});
  }
  return rows;
}

Score score(const std::vector<TruthRow>& truth, const std::vector<EstimateRow>& est) {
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
    const TruthRow &a = truth[j - 1], &b = truth[j];
    const double dt = b.t_s - a.t_s;
    const double c = std::cos(b.yaw_rad), sn = std::sin(b.yaw_rad);
    const double dx = (b.x_m - a.x_m) / dt, dy = (b.y_m - a.y_m) / dt;
    const double vx = c * dx + sn * dy, vy = -sn * dx + c * dy;
    last = &e;
    last_truth = j;
    if (!e.valid) continue;
    ++s.valid;
    const double err = std::hypot(e.vx_mps - vx, e.vy_mps - vy);
    sum += err;
    sum2 += err * err;
    const double yr = std::remainder(b.yaw_rad - a.yaw_rad, 2 * M_PI) / dt;
    yaw2 += (e.yaw_rate_rps - yr) * (e.yaw_rate_rps - yr);
    ++nyaw;
  }
  if (s.valid) {
    s.mean_velocity_error_mps = sum / double(s.valid);
    s.std_velocity_error_mps = std::sqrt(std::max(0.0, sum2 / double(s.valid) - s.mean_velocity_error_mps * s.mean_velocity_error_mps));
  }
  if (nyaw) s.yaw_rate_rms_dps = std::sqrt(yaw2 / double(nyaw)) * 180.0 / M_PI;
  if (last) {
    // Start-aligned: the estimate starts at (0, 0, yaw 0) at the first frame.
    const TruthRow &t0 = truth[0], &tl = truth[last_truth];
    const double c = std::cos(t0.yaw_rad), sn = std::sin(t0.yaw_rad);
    const double dx = tl.x_m - t0.x_m, dy = tl.y_m - t0.y_m;
    const double tx = c * dx + sn * dy, ty = -sn * dx + c * dy;
    s.final_position_error_m = std::hypot(last->x_m - tx, last->y_m - ty);
  }
  return s;
}

}  // namespace egoflow::recorded
