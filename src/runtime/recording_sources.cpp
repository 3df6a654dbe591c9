#include "egoflow/runtime/recording_sources.hpp"

#include <chrono>
#include <thread>

#include "egoflow/clock.hpp"
#include "egoflow/runtime/channel.hpp"

namespace egoflow::runtime {

namespace {

using recorded::FormatError;

GyroSample gyro_of(const std::vector<double>& v) { return GyroSample{v[0], Eigen::Vector3d(v[1], v[2], v[3])}; }
RangeSample range_of(const std::vector<double>& v) { return RangeSample{v[0], v[1], RangeStatus::good}; }
AttitudeSample attitude_of(const std::vector<double>& v) { return AttitudeSample{v[0], v[1], v[2]}; }

// A recording's CSV, read on demand.
template <class Sample, Sample (*Of)(const std::vector<double>&)>
class CsvStream final : public SampleStream<Sample> {
 public:
  CsvStream(const std::string& path, const std::vector<std::string>& header, recorded::Cut* cut) : r_(path, header, cut) {}
  Pull next(Sample& out) override {
    if (!r_.next(row_)) return Pull::end;
    out = Of(row_);
    ++health_.samples;
    return Pull::sample;
  }
  StreamHealth health() const override { return health_; }

 private:
  recorded::CsvReader r_;
  std::vector<double> row_;
  StreamHealth health_;
};

// vectors.bin as a motion source: one frame per time (a cut recording's index has decided how many).
class InlineVectorSource final : public MotionSource {
 public:
  // `indexed`: the times are a recorded::RecordingIndex's, which has checked the cut, so vectors.bin
  // may hold more (and a partial last frame); otherwise the two must agree exactly.
  InlineVectorSource(const std::string& path, const CameraModel<double>& cam, const std::vector<double>& times, bool indexed,
                     std::string warning = {})
      : times_(times),
        warning_(std::move(warning)),
        reader_(path, InlineVectorLayout::h264(cam.width_px, cam.height_px), indexed ? &cut_ : nullptr) {
    if (reader_.frames() + 1 < times.size() || (!indexed && reader_.frames() + 1 != std::max<std::size_t>(1, times.size())))
      throw FormatError(path + ": holds " + std::to_string(reader_.frames()) + " frames of vectors but frames.pts lists " +
                        std::to_string(times.size()) + " frames: expected one block fewer than frames (" +
                        std::to_string(times.empty() ? 0 : times.size() - 1) + ")");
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
  std::vector<std::string> warnings() const override {
    return warning_.empty() ? std::vector<std::string>{} : std::vector<std::string>{warning_};
  }

 private:
  std::vector<double> times_;
  std::string warning_;
  recorded::Cut cut_;  // a partial last frame: the index reports it
  recorded::InlineVectorReader reader_;
  std::size_t k_ = 0;
};

// Another source over a recording's video (h264, frames): the frames frames.pts lists, no more.
// A video that goes on past them or ends before them is said once, not per frame.
class ListedFrames final : public MotionSource {
 public:
  ListedFrames(std::unique_ptr<MotionSource> inner, std::string video, std::size_t frames)
      : inner_(std::move(inner)), video_(std::move(video)), frames_(frames) {}
  bool next(MotionFrame& out) override {
    if (k_ < frames_) {
      if (inner_->next(out)) {
        ++k_;
        return true;
      }
      if (!said_)
        notes_.push_back(video_ + ": ends after " + std::to_string(k_) + " of the " + std::to_string(frames_) +
                         " frames frames.pts lists (recording cut?)");
      said_ = true;
      return false;
    }
    if (!said_) {
      said_ = true;
      bool more = false;
      try {
        MotionFrame extra;
        more = inner_->next(extra);
      } catch (const std::exception&) {
        more = true;  // a frame the source could not time: there was one
      }
      if (more)
        notes_.push_back(video_ + ": holds more frames than the " + std::to_string(frames_) +
                         " frames.pts lists: those are not replayed (recording cut?)");
    }
    return false;
  }
  std::vector<std::string> warnings() const override {
    std::vector<std::string> w = inner_->warnings();
    w.insert(w.end(), notes_.begin(), notes_.end());
    return w;
  }

 private:
  std::unique_ptr<MotionSource> inner_;
  std::string video_;
  std::size_t frames_, k_ = 0;
  bool said_ = false;
  std::vector<std::string> notes_;
};

void sleep_until(double t_mono, const std::atomic<bool>& stop) {
  while (!stop) {
    const double d = t_mono - monotonic_s();
    if (d <= 0) return;
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(d, 0.05)));
  }
}

// A motion source delivered at its own frame times (a paced stand-in camera).
class PacedMotion final : public MotionSource {
 public:
  PacedMotion(std::unique_ptr<MotionSource> inner, std::function<double(double)> wall_of)
      : inner_(std::move(inner)), wall_of_(std::move(wall_of)) {}
  bool next(MotionFrame& out) override {
    if (!inner_->next(out)) return false;
    sleep_until(wall_of_(out.t_s), never_);
    return true;
  }
  std::vector<std::string> warnings() const override { return inner_->warnings(); }

 private:
  std::unique_ptr<MotionSource> inner_;
  std::function<double(double)> wall_of_;
  std::atomic<bool> never_{false};  // a paced wait is at most one frame interval
};

// A sensor file as a device-like stream: its own thread, on demand or paced.
template <class Sample>
std::unique_ptr<SampleStream<Sample>> file_stand_in(std::unique_ptr<SampleStream<Sample>> file, const recorded::Cut& cut,
                                                    double wait_s, const OpenContext& ctx,
                                                    const std::function<void(const Sample&)>& hook) {
  const bool realtime = ctx.realtime;
  auto wall_of = ctx.wall_of;
  // Shared so the producer lambda (copied into a std::function) can own the reader.
  std::shared_ptr<SampleStream<Sample>> reader(std::move(file));
  return std::make_unique<ThreadedStream<Sample>>(
      realtime, wait_s, hook, [reader, realtime, wall_of, cut](SampleChannel<Sample>& ch, const std::atomic<bool>& stop) {
        ch.set_status("ok");
        Sample s;
        while (!stop && reader->next(s) == Pull::sample) {
          if (realtime) sleep_until(wall_of(s.t_s), stop);
          ch.push(s);
        }
        ch.set_status(stop ? "stopped" : cut.empty() ? "end of file" : "end of file, cut: " + cut.front());
      });
}

}  // namespace

std::unique_ptr<MotionSource> vectors_source(const std::string& dir, const CameraModel<double>& cam,
                                             const std::vector<double>& frame_times_s) {
  return std::make_unique<InlineVectorSource>(dir + "/vectors.bin", cam, frame_times_s, false);
}

std::unique_ptr<GyroStream> gyro_file(const std::string& path, recorded::Cut* cut) {
  return std::make_unique<CsvStream<GyroSample, gyro_of>>(path, recorded::gyro_header(), cut);
}
std::unique_ptr<RangeStream> range_file(const std::string& path, recorded::Cut* cut) {
  return std::make_unique<CsvStream<RangeSample, range_of>>(path, recorded::range_header(), cut);
}
std::unique_ptr<AttitudeStream> attitude_file(const std::string& path, recorded::Cut* cut) {
  return std::make_unique<CsvStream<AttitudeSample, attitude_of>>(path, recorded::attitude_header(), cut);
}

void add_recording_stand_ins(SourceRegistry& reg) {
  // A replay's vectors.bin, or another of the recording's size and frames (checked against frames.pts).
  reg.motion.add("vectors", "vectors[:FILE]", [](const std::string& file, const OpenContext& ctx, const auto&) {
    // (A recording cut before its first frame has no frame times: it replays as no frames.)
    if (!ctx.camera || (ctx.frame_times_s.empty() && ctx.recording_dir.empty()))
      throw SourceError("motion source 'vectors" + (file.empty() ? "" : ":" + file) +
                        "': needs a recording's camera.yaml and frames.pts (egoflow replay; live: recording:DIR)");
    const bool own = file.empty();
    return std::make_unique<InlineVectorSource>(own ? recording_file(ctx, "vectors", "vectors.bin") : file, *ctx.camera,
                                                ctx.frame_times_s, own);
  });
  reg.motion.add_missing("h264", "h264[:FILE]",
                         "this program has not added the ffmpeg component's sources (ffmpeg::add_sources)");
  reg.motion.add_missing("rpicam", "rpicam:VIDEO:PTS",
                         "this program has not added the ffmpeg component's sources (ffmpeg::add_sources)");
  for (const char* scheme : {"frames", "i420", "rpicam-yuv"})
    reg.motion.add_missing(scheme, std::string(scheme) + (scheme == std::string("rpicam-yuv") ? ":FRAMES:PTS" : "[:FILE]"),
                           "this program has not added the opencv component's sources (opencv::add_sources)");
  reg.motion.add("recording", "recording:DIR", [](const std::string& dir, const OpenContext& ctx, const auto&) {
    if (!ctx.camera) throw SourceError("motion source 'recording:" + dir + "': no camera model");
    // A cut recording plays its consistent prefix; the summary's warnings say what was cut.
    const recorded::RecordingIndex ix = recorded::index_recording(dir, true);
    std::unique_ptr<MotionSource> m =
        std::make_unique<InlineVectorSource>(dir + "/vectors.bin", *ctx.camera, ix.frame_times_s, true, ix.warning());
    if (ctx.realtime) m = std::make_unique<PacedMotion>(std::move(m), ctx.wall_of);
    return m;
  });
  // The pipeline waits up to 50 ms for a paced gyro (it must cover the interval), not for the others.
  reg.gyro.add("file", "file:PATH", [](const std::string& path, const OpenContext& ctx, const auto& hook) {
    recorded::Cut cut;
    auto file = gyro_file(path, &cut);
    return file_stand_in<GyroSample>(std::move(file), cut, 0.05, ctx, hook);
  });
  reg.range.add("file", "file:PATH", [](const std::string& path, const OpenContext& ctx, const auto& hook) {
    recorded::Cut cut;
    auto file = range_file(path, &cut);
    return file_stand_in<RangeSample>(std::move(file), cut, 0.0, ctx, hook);
  });
  reg.attitude.add("file", "file:PATH", [](const std::string& path, const OpenContext& ctx, const auto& hook) {
    recorded::Cut cut;
    auto file = attitude_file(path, &cut);
    return file_stand_in<AttitudeSample>(std::move(file), cut, 0.0, ctx, hook);
  });
}

std::shared_ptr<SourceRegistry> registry_with(std::initializer_list<void (*)(SourceRegistry&)> add) {
  auto reg = std::make_shared<SourceRegistry>();
  add_recording_stand_ins(*reg);
  for (auto* a : add) a(*reg);
  return reg;
}

RunSummary replay(const std::string& dir, const ReplayOptions& opt, const EstimateCallback& on_estimate,
                  const ProgressCallback& progress) {
  using recorded::file_exists;
  // A recording cut at its end (a power loss while recording) replays as far as its files agree,
  // with one warning; damage elsewhere throws.
  const auto [scheme, file] = split_uri(opt.source);
  const bool own_vectors = scheme == "vectors" && file.empty();
  recorded::RecordingIndex ix = recorded::index_recording(dir, own_vectors);
  const CameraModel<double>& cam = ix.camera;
  const std::vector<double>& times = ix.frame_times_s;
  OpenContext ctx;
  ctx.camera = &cam;
  ctx.recording_dir = dir;
  ctx.frame_times_s = times;
  static const std::shared_ptr<const SourceRegistry> stand_ins = registry_with();
  const SourceRegistry& reg = opt.sources ? *opt.sources : *stand_ins;
  PipelineSources src;
  src.expected_frames = times.size();
  src.motion = reg.motion.open(opt.source, ctx);
  if (!src.motion) throw SourceError("motion source 'none': a replay needs one (expected " + reg.motion.expected() + ")");
  // A video plays the frames frames.pts lists, no more (vectors.bin is checked against them).
  if (scheme != "vectors")
    src.motion = std::make_unique<ListedFrames>(
        std::move(src.motion), file.empty() ? dir + (scheme == "i420" ? "/frames.i420" : "/video.h264") : file, times.size());
  std::vector<std::string> warnings;
  const std::string g = dir + "/gyro.csv", r = dir + "/range.csv", a = dir + "/attitude.csv";
  if (opt.use_gyro && file_exists(g))
    src.gyro = gyro_file(g, &ix.cut);
  else
    warnings.push_back(opt.use_gyro ? "no gyro.csv: rotation is not compensated (flag gyro_uncompensated)"
                                    : "gyro disabled: rotation is not compensated");
  if (opt.estimator.fixed_height_m <= 0) {
    if (!file_exists(r)) throw FormatError(r + ": missing (give --height to run with a fixed height)");
    src.range = range_file(r, &ix.cut);
  }
  if (opt.use_attitude && file_exists(a))
    src.attitude = attitude_file(a, &ix.cut);
  else
    warnings.push_back("no attitude source: tilt from the gyro relative to a level start (flag attitude_from_gyro)");
  if (!ix.cut.empty()) warnings.insert(warnings.begin(), ix.warning());
  // The live run's gyro calibration, unless one is given: the replay is that run.
  ReplayOptions o = opt;
  const std::string cal = dir + "/gyro_calibration.csv";
  if (!o.estimator.gyro_calibration.known() && file_exists(cal)) {
    const recorded::RecordedGyroCalibration c = recorded::read_gyro_calibration(cal);
    o.estimator.gyro_calibration = GyroCalibration{c.bias_rps, c.bias_sigma_rps};
  }
  RunSummary s = run_pipeline(cam, std::move(src), o, on_estimate, progress);
  s.warnings.insert(s.warnings.begin(), warnings.begin(), warnings.end());
  return s;
}

}  // namespace egoflow::runtime
