#include "egoflow/recorded/replay.hpp"

#include <cmath>
#include <memory>
#include <sstream>
#include <type_traits>

namespace egoflow::recorded {

namespace {

class CsvStream final : public SampleStream {
 public:
  CsvStream(const std::string& path, const std::vector<std::string>& header) : r_(path, header) {}
  Pull next(std::vector<double>& row) override { return r_.next(row) ? Pull::sample : Pull::end; }

 private:
  CsvReader r_;
};

// Merges the sensor streams into the estimator in time order, up to a given time.
class SensorFeed {
 public:
  explicit SensorFeed(PipelineSources& src) : gyro_(src.gyro.get()), range_(src.range.get()), attitude_(src.attitude.get()) {}

  template <class Est>
  void feed_until(Est& est, double t_gyro, double t_other) {
    if (gyro_)
      pump(*gyro_, gyro_row_, gyro_has_, t_gyro, [&](const std::vector<double>& v) {
        est.add_gyro(GyroSample{v[0], Eigen::Vector3d(v[1], v[2], v[3])});
      });
    if (attitude_)
      pump(*attitude_, att_row_, att_has_, t_other, [&](const std::vector<double>& v) {
        est.add_attitude(AttitudeSample{v[0], v[1], v[2]});
      });
    if (range_)
      pump(*range_, range_row_, range_has_, t_other, [&](const std::vector<double>& v) {
        est.add_range(RangeSample{v[0], v[1], RangeStatus::good});
      });
  }

 private:
  // has: 1 a row is waiting, 0 none read yet, −1 the stream ended.
  template <class F>
  static void pump(SampleStream& r, std::vector<double>& row, int& has, double t, F&& push) {
    while (true) {
      if (has == 0) {
        const Pull p = r.next(row);
        if (p == Pull::later) return;
        has = p == Pull::sample ? 1 : -1;
      }
      if (has < 0 || row[0] > t) return;
      push(row);
      has = 0;
    }
  }
  SampleStream *gyro_, *range_, *attitude_;
  std::vector<double> gyro_row_, range_row_, att_row_;
  int gyro_has_ = 0, range_has_ = 0, att_has_ = 0;
};

// vectors.bin as a motion source.
class InlineVectorSource final : public MotionSource {
 public:
  InlineVectorSource(const std::string& dir, const CameraModel<double>& cam, const std::vector<double>& times)
      : times_(times), reader_(dir + "/vectors.bin", InlineVectorLayout{cam.width_px, cam.height_px, 16}) {
    if (reader_.frames() + 1 != times.size())
      throw FormatError(dir + "/vectors.bin: holds " + std::to_string(reader_.frames()) +
                        " frames of vectors but frames.pts lists " + std::to_string(times.size()) +
                        " frames: expected one block fewer than frames (" + std::to_string(times.size() - 1) + ")");
  }
  bool next(MotionFrame& out) override {
    if (k_ >= times_.size()) return false;
    out = MotionFrame{};
    out.t_s = times_[k_];
    if (k_ == 0)
      out.no_field_reason = Status::first_frame;
    else
      out.inline_records = reader_.next();
    ++k_;
    return true;
  }

 private:
  std::vector<double> times_;
  InlineVectorReader reader_;
  std::size_t k_ = 0;
};

template <class S>
ReplaySummary run(const CameraModel<double>& cam, PipelineSources& src, const ReplayOptions& opt, const EstimateSink& sink,
                  const ProgressSink& progress, const std::atomic<bool>* stop) {
  ReplaySummary summary;
  const InlineVectorLayout layout{cam.width_px, cam.height_px, 16};
  EgoMotionOptions eo = opt.estimator;
  eo.camera = cam;
  if (opt.fixed_height_m > 0) eo.fixed_height_m = opt.fixed_height_m;
  eo.max_vectors = std::max(eo.max_vectors, 4 * layout.blocks());  // partitions: up to four 8×8 per block
  SensorFeed feed(src);
  EgoMotionEstimator<S> est(eo);
  std::vector<MotionVector<S>> converted(opt.single_precision ? 0 : eo.max_vectors);
  // The gyro is read slightly past the frame (its samples must cover the interval, as a live
  // program waits a few ms for them); range and attitude strictly up to the frame time (causal).
  const double gyro_lead_s = 0.02;
  MotionFrame frame;
  std::size_t k = 0;
  bool first = true;
  std::vector<MotionVector<float>> seen;  // the field, for opt.inspect
  std::vector<std::uint8_t> seen_inliers;
  auto inspect = [&](const EgoMotionEstimate& e, bool has_field) {
    seen.clear();
    if (has_field && frame.inline_records) {
      const InlineVectorFieldView<float> view(frame.inline_records, layout, frame.t_s);
      for (std::size_t i = 0; i < view.size(); ++i) seen.push_back(view[i]);
    } else if (has_field) {
      seen.assign(frame.vectors, frame.vectors + frame.count);
    }
    const auto& in = est.last_inliers();
    seen_inliers.assign(in.begin(), in.begin() + std::ptrdiff_t(std::min(seen.size(), in.size())));
    seen_inliers.resize(seen.size(), 0);
    opt.inspect(FieldInspection{k, &e, &seen, &seen_inliers});
  };
  while (!(stop && *stop) && src.motion->next(frame)) {
    ++summary.frames;
    feed.feed_until(est, frame.t_s + gyro_lead_s - eo.gyro_time_offset_s, frame.t_s);
    EgoMotionEstimate e;
    if (first) {
      est.update_without_field(frame.t_s, Status::first_frame);
      first = false;
    } else {
      if (frame.no_field_reason != Status::ok) {
        e = est.update_without_field(frame.t_s, frame.no_field_reason);
      } else if (frame.inline_records) {
        e = est.update(InlineVectorFieldView<S>(frame.inline_records, layout, frame.t_s));
      } else if constexpr (std::is_same<S, float>::value) {
        e = est.update(MotionFieldView<float>(frame.vectors, frame.count, frame.t_s));
      } else {
        const std::size_t n = std::min(frame.count, converted.size());
        for (std::size_t i = 0; i < n; ++i) converted[i] = frame.vectors[i].template cast<S>();
        e = est.update(MotionFieldView<S>(converted.data(), n, frame.t_s));
      }
      ++summary.pairs;
      summary.valid += e.valid;
      sink(e);
      if (opt.inspect) inspect(e, frame.no_field_reason == Status::ok);
    }
    ++k;
    if (progress && src.expected_frames && (k % 16 == 0 || k == src.expected_frames)) progress(k, src.expected_frames);
  }
  for (const auto& w : src.motion->warnings()) summary.warnings.push_back(w);
  return summary;
}

}  // namespace

std::unique_ptr<SampleStream> csv_stream(const std::string& path, const std::vector<std::string>& header) {
  return std::make_unique<CsvStream>(path, header);
}

std::unique_ptr<MotionSource> vectors_source(const std::string& dir, const CameraModel<double>& cam,
                                             const std::vector<double>& frame_times_s) {
  return std::make_unique<InlineVectorSource>(dir, cam, frame_times_s);
}

ReplaySummary run_pipeline(const CameraModel<double>& cam, PipelineSources sources, const ReplayOptions& opt,
                           const EstimateSink& sink, const ProgressSink& progress, const std::atomic<bool>* stop) {
  if (!sources.motion) throw FormatError("no motion source");
  if (opt.fixed_height_m <= 0 && !sources.range) throw FormatError("no range source (give a fixed height to run without one)");
  return opt.single_precision ? run<float>(cam, sources, opt, sink, progress, stop)
                              : run<double>(cam, sources, opt, sink, progress, stop);
}

ReplaySummary replay(const std::string& dir, const ReplayOptions& opt, const EstimateSink& sink, const ProgressSink& progress) {
  const CameraModel<double> cam = read_camera_yaml(dir + "/camera.yaml");
  const std::vector<double> times = read_frames_pts(dir + "/frames.pts");
  PipelineSources src;
  src.expected_frames = times.size();
  if (opt.source == "vectors")
    src.motion = vectors_source(dir, cam, times);
  else if (opt.source_factory)
    src.motion = opt.source_factory(dir, cam, times);
  else
    throw FormatError("unknown motion source '" + opt.source + "' (this build has: vectors)");
  std::vector<std::string> warnings;
  const std::string g = dir + "/gyro.csv", r = dir + "/range.csv", a = dir + "/attitude.csv";
  if (opt.use_gyro && file_exists(g))
    src.gyro = csv_stream(g, gyro_header());
  else
    warnings.push_back(opt.use_gyro ? "no gyro.csv: rotation is not compensated (flag gyro_uncompensated)"
                                    : "gyro disabled: rotation is not compensated");
  if (opt.fixed_height_m <= 0) {
    if (!file_exists(r)) throw FormatError(r + ": missing (give --height to run with a fixed height)");
    src.range = csv_stream(r, range_header());
  }
  if (opt.use_attitude && file_exists(a))
    src.attitude = csv_stream(a, attitude_header());
  else
    warnings.push_back("no attitude source: tilt from the gyro relative to a level start (flag attitude_from_gyro)");
  ReplaySummary s = run_pipeline(cam, std::move(src), opt, sink, progress);
  s.warnings.insert(s.warnings.begin(), warnings.begin(), warnings.end());
  return s;
}

void write_estimate_header(std::FILE* f) {
  std::fputs(
      "t_s,vx_mps,vy_mps,vz_mps,yaw_rate_rps,x_m,y_m,yaw_rad,height_m,quality,inliers,status,valid,"
      "vectors,flags,sigma_vx_mps,sigma_vy_mps,vision_yaw_rate_rps,gyro_yaw_rate_rps,roll_rad,pitch_rad,"
      "residual_rms_px,gyro_bias_x_rps,gyro_bias_y_rps,gyro_bias_z_rps,ground_tilt_x_rad,ground_tilt_y_rad,"
      "encoder_sigma_px,outlier_share\n",
      f);
}

std::size_t format_estimate_row(char* buf, std::size_t size, const EgoMotionEstimate& e) {
  const int n = std::snprintf(
      buf, size,
      "%.6f,%.6f,%.6f,%.6f,%.7f,%.5f,%.5f,%.6f,%.4f,%u,%zu,%s,%d,%zu,%u,%.6f,%.6f,%.7f,%.7f,%.6f,%.6f,%.3f,%.6f,%.6f,%.6f,%.6f,%."
      "6f,%.4f,%.4f\n",
      e.t_s, e.velocity_mps.x(), e.velocity_mps.y(), e.vz_mps, e.yaw_rate_rps, e.x_m, e.y_m, e.yaw_rad, e.height_m,
      unsigned(e.quality), e.inliers, to_string(e.status), e.valid ? 1 : 0, e.vectors, unsigned(e.flags),
      std::sqrt(std::max(0.0, e.velocity_cov(0, 0))), std::sqrt(std::max(0.0, e.velocity_cov(1, 1))), e.vision_yaw_rate_rps,
      e.gyro_yaw_rate_rps, e.roll_rad, e.pitch_rad, e.residual_rms_px, e.gyro_bias_rps.x(), e.gyro_bias_rps.y(),
      e.gyro_bias_rps.z(), e.ground_tilt_rad.x(), e.ground_tilt_rad.y(), e.encoder_sigma_px, e.outlier_share);
  return n < 0 ? 0 : std::min(std::size_t(n), size ? size - 1 : 0);
}

void write_estimate_row(std::FILE* f, const EgoMotionEstimate& e) {
  char buf[512];
  const std::size_t n = format_estimate_row(buf, sizeof buf, e);
  std::fwrite(buf, 1, n, f);
}

std::vector<EstimateRow> read_estimates(const std::string& path) {
  const NamedCsv csv = read_csv_by_name(path, {"t_s", "vx_mps", "vy_mps", "yaw_rate_rps", "x_m", "y_m", "yaw_rad", "valid"});
  std::vector<EstimateRow> rows;
  rows.reserve(csv.rows.size());
  for (const auto& v : csv.rows) rows.push_back({v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7] != 0});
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
    const double dyaw = std::remainder(b.yaw_rad - a.yaw_rad, 2 * M_PI);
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
