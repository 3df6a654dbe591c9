#include "egoflow/runtime/pipeline.hpp"

#include <algorithm>
#include <type_traits>

namespace egoflow::runtime {

namespace {

// Merges the sensor streams into the estimator in time order, up to a given time.
class SensorFeed {
 public:
  explicit SensorFeed(PipelineSources& src) : gyro_(src.gyro.get()), range_(src.range.get()), attitude_(src.attitude.get()) {}

  template <class Est>
  void feed_until(Est& est, double t_gyro, double t_other) {
    if (gyro_) gyro_.pump(t_gyro, [&](const GyroSample& s) { est.add_gyro(s); });
    if (attitude_) attitude_.pump(t_other, [&](const AttitudeSample& s) { est.add_attitude(s); });
    if (range_) range_.pump(t_other, [&](const RangeSample& s) { est.add_range(s); });
  }

 private:
  // One stream and the sample read ahead of the time it is fed up to.
  template <class Sample>
  struct Lookahead {
    explicit Lookahead(SampleStream<Sample>* s) : stream(s) {}
    explicit operator bool() const { return stream != nullptr; }
    template <class F>
    void pump(double t, F&& push) {
      while (true) {
        if (state == waiting_none) {
          const Pull p = stream->next(sample);
          if (p == Pull::later) return;
          state = p == Pull::sample ? holding : ended;
        }
        if (state == ended || sample.t_s > t) return;
        push(sample);
        state = waiting_none;
      }
    }
    SampleStream<Sample>* stream;
    Sample sample{};
    enum { waiting_none, holding, ended } state = waiting_none;
  };
  Lookahead<GyroSample> gyro_;
  Lookahead<RangeSample> range_;
  Lookahead<AttitudeSample> attitude_;
};

template <class S>
RunSummary run(const CameraModel<double>& cam, PipelineSources& src, const PipelineOptions& opt,
               const EstimateCallback& on_estimate, const ProgressCallback& progress, const std::atomic<bool>* stop) {
  RunSummary summary;
  const InlineVectorLayout layout = InlineVectorLayout::h264(cam.width_px, cam.height_px);
  EgoMotionOptions eo = opt.estimator;
  eo.camera = cam;
  eo.max_vectors = std::max(eo.max_vectors, layout.max_partition_vectors());
  SensorFeed feed(src);
  EgoMotionEstimator<S> est(eo);
  std::vector<MotionVector<S>> converted(opt.single_precision ? 0 : eo.max_vectors);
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
    feed.feed_until(est, frame.t_s + kGyroLead_s - eo.gyro_time_offset_s, frame.t_s);  // the gyro a little past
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
      if (on_estimate) on_estimate(e);
      if (opt.inspect) inspect(e, frame.no_field_reason == Status::ok);
    }
    ++k;
    if (progress && src.expected_frames && (k % 16 == 0 || k == src.expected_frames)) progress(k, src.expected_frames);
  }
  for (const auto& w : src.motion->warnings()) summary.warnings.push_back(w);
  return summary;
}

}  // namespace

RunSummary run_pipeline(const CameraModel<double>& cam, PipelineSources sources, const PipelineOptions& opt,
                        const EstimateCallback& on_estimate, const ProgressCallback& progress, const std::atomic<bool>* stop) {
  if (!sources.motion) throw SourceError("no motion source");
  if (opt.estimator.fixed_height_m <= 0 && !sources.range)
    throw SourceError("no range source (give a fixed height to run without one)");
  return opt.single_precision ? run<float>(cam, sources, opt, on_estimate, progress, stop)
                              : run<double>(cam, sources, opt, on_estimate, progress, stop);
}

}  // namespace egoflow::runtime
